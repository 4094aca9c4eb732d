// A stored trial played back: a time scrubber over the trial; at each time the camera frame captured nearest
// it (the recorded video, /api/trials/{id}/camera/frame) and the map with the path up to that moment and the
// robot where it was. Play runs the scrubber at real (robot) time.

import { credentials, get, worldGeometry } from "./api.js";
import { $, num, say } from "./dom.js";
import { MapView } from "./mapview.js";

const STEP_S = 0.05;
const FRAMES_KEPT = 300; // decoded frames kept for scrubbing back and forth

/** Index of the value in the sorted ``times`` nearest ``t``. */
function nearest(times, t) {
  let lo = 0;
  let hi = times.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (times[mid] < t) lo = mid + 1;
    else hi = mid;
  }
  return lo > 0 && t - times[lo - 1] <= times[lo] - t ? lo - 1 : lo;
}

export class TrialReplay {
  constructor() {
    this.section = $("#replay");
    this.slider = $("#replay-time");
    this.clock = $("#replay-clock");
    this.image = $("#replay-frame");
    this.info = $("#replay-frame-info");
    this.message = $("#replay-message");
    this.playButton = $("#replay-play");
    this.view = new MapView($("#replay-map"), "45vh");
    this.view.onResize = () => this.drawMap();
    this.trial = null;
    this.samples = [];
    this.times = [];
    this.urls = new Map(); // frame index -> object URL
    this.shown = -1;
    this.playing = null;
    this.slider.addEventListener("input", () => this.seek(Number(this.slider.value)));
    this.playButton.addEventListener("click", () => (this.playing ? this.pause() : this.play()));
    $("#replay-close").addEventListener("click", () => this.close());
  }

  async open(trial) {
    this.pause();
    this.trial = trial;
    this.section.hidden = false;
    this.section.dataset.trialId = trial.id;
    $("#replay-heading").textContent = `Replay of trial #${trial.id} (G${trial.goal_index} · ${trial.repetition + 1}, ` +
      `${trial.outcome})`;
    say(this.message, "Loading…");
    try {
      const [samples, camera, world] = await Promise.all([get(`/api/trials/${trial.id}/trajectory`),
        get(`/api/trials/${trial.id}/camera`), worldGeometry(trial.world)]);
      if (this.trial !== trial) return; // another trial was opened meanwhile
      const sources = [...new Set(samples.map((s) => s.source))];
      const source = sources.includes("tracker") ? "tracker" : sources[0];
      this.samples = samples.filter((s) => s.source === source);
      this.times = camera.times;
      for (const url of this.urls.values()) URL.revokeObjectURL(url);
      this.urls.clear();
      this.shown = -1;
      this.t0 = this.samples.length ? this.samples[0].t : Date.parse(trial.started_at) / 1000;
      const end = Math.max(this.samples.at(-1)?.t ?? this.t0, this.times.at(-1) ?? this.t0);
      this.duration = Math.max(0, end - this.t0);
      const top = Math.ceil(this.duration / STEP_S) * STEP_S; // the slider's last step reaches the very end
      Object.assign(this.slider, { min: 0, max: top.toFixed(2), step: STEP_S, value: 0 });
      this.section.dataset.frames = String(this.times.length);
      this.view.setWorld(world);
      say(this.message, this.times.length ? `${this.times.length} camera frames, ${num(camera.bytes / 1e6, 1)} MB`
        : "No camera frames were recorded in this trial (recording off, or no camera).");
      this.image.hidden = !this.times.length;
      await this.seek(0);
    } catch (err) {
      say(this.message, `Cannot replay trial #${trial.id}: ${err.message}`, "error");
    }
  }

  close() {
    this.pause();
    this.section.hidden = true;
    this.trial = null;
  }

  play() {
    if (!this.trial) return;
    if (Number(this.slider.value) >= this.duration) this.slider.value = 0;
    const started = performance.now() - Number(this.slider.value) * 1000;
    this.playButton.textContent = "Pause";
    const tick = () => {
      const s = Math.min((performance.now() - started) / 1000, this.duration);
      this.slider.value = s;
      this.seek(s);
      if (s >= this.duration) this.pause();
      else this.playing = requestAnimationFrame(tick);
    };
    this.playing = requestAnimationFrame(tick);
  }

  pause() {
    if (this.playing) cancelAnimationFrame(this.playing);
    this.playing = null;
    this.playButton.textContent = "Play";
  }

  /** Show the trial ``s`` seconds after its start. */
  async seek(s) {
    this.at = s;
    this.clock.textContent = `${num(s, 2)} s of ${num(this.duration, 2)} s`;
    this.drawMap();
    if (!this.times.length) return;
    const index = nearest(this.times, this.t0 + s);
    if (index === this.shown) return;
    this.shown = index;
    const url = await this.frame(index);
    if (url && this.shown === index) {
      this.image.src = url;
      const t = this.times[index] - this.t0;
      this.info.textContent = `frame ${index + 1} of ${this.times.length}, captured at ${num(t, 2)} s`;
      Object.assign(this.image.dataset, { index: String(index), t: String(this.times[index]) });
    }
  }

  async frame(index) {
    if (this.urls.has(index)) return this.urls.get(index);
    const headers = { Accept: "image/*" };
    if (credentials.token) headers.Authorization = `Bearer ${credentials.token}`;
    const trial = this.trial;
    const response = await fetch(`/api/trials/${trial.id}/camera/frame?t=${this.times[index]}`, { headers });
    if (!response.ok || this.trial !== trial) return null;
    const url = URL.createObjectURL(await response.blob());
    this.urls.set(index, url);
    if (this.urls.size > FRAMES_KEPT) {
      const [oldest, old] = this.urls.entries().next().value;
      if (oldest !== this.shown) {
        URL.revokeObjectURL(old);
        this.urls.delete(oldest);
      }
    }
    return url;
  }

  drawMap() {
    const view = this.view;
    if (!view.world || !this.trial) return;
    const until = this.t0 + (this.at ?? 0);
    const upto = this.samples.filter((p) => p.t <= until);
    view.clear();
    view.drawWorld({ showGoals: false });
    view.drawGoal(this.trial.goal.x, this.trial.goal.y);
    view.drawPath(upto.map((p) => [p.x, p.y]), "#005a9c", { width: 2.5 });
    const pose = upto.at(-1) ?? this.samples[0];
    if (pose) view.drawRobot(pose, { label: `#${this.trial.id}` });
    view.canvas.dataset.points = String(upto.length);
  }
}
