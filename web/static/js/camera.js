// The overhead camera beside the live map: the newest frame with the tracker's detections drawn over it
// (each robot's marker outline, its id and heading, from the tracker's status: ``corners`` are pixels of the
// frame). The stream says when a new frame came (at most 10 a second); the page then fetches it, never more
// than one at a time, so a slow tablet gets fewer frames, never a queue. No frame for SILENT_MS: it says so.

import { credentials } from "./api.js";

const SILENT_MS = 2000;
const MATCH_S = 0.5; // a detection is drawn on frames captured within this of its stamp
const COLOURS = ["#00e5ff", "#ffb000", "#7dff5a", "#ff5ad2"];

function ago(ms) {
  return ms < 60_000 ? `${Math.round(ms / 1000)} s` : `${Math.round(ms / 60_000)} min`;
}

export class CameraView {
  constructor(figure, canvas, caption) {
    this.figure = figure;
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.caption = caption;
    this.key = null;
    this.image = null; // the newest frame drawn: ImageBitmap
    this.t = null; // its capture time
    this.received = null; // performance.now() when the newest frame arrived
    this.pending = false; // a fetch is in flight
    this.wanted = false; // a newer frame came meanwhile
    this.fetched = 0;
    this.detections = new Map(); // namespace -> tracker status
    this.order = [];
    setInterval(() => this.showState(), 500);
  }

  /** A ``camera`` event of the live stream: {key, t, frames, recording}. */
  status(data) {
    this.key = data.key;
    this.recording = data.recording;
    if (data.t === null || data.t === undefined) {
      this.showState();
      return;
    }
    this.wanted = true;
    this.fetchNewest();
  }

  tracker(ns, status) {
    if (!this.order.includes(ns)) this.order.push(ns);
    this.detections.set(ns, status);
    this.draw();
  }

  async fetchNewest() {
    if (this.pending || !this.wanted) return;
    this.pending = true;
    this.wanted = false;
    try {
      const headers = { Accept: "image/*" };
      if (credentials.token) headers.Authorization = `Bearer ${credentials.token}`;
      const response = await fetch("/api/live/camera", { headers, cache: "no-store" });
      if (response.ok) {
        const t = Number(response.headers.get("X-Capture-Time"));
        const image = await createImageBitmap(await response.blob());
        this.image?.close();
        this.image = image;
        this.t = t;
        this.received = performance.now();
        this.fetched += 1;
        this.draw();
      }
    } catch {
      // the stream's own state line says when the service is unreachable; the next event tries again
    } finally {
      this.pending = false;
    }
    if (this.wanted) this.fetchNewest();
  }

  draw() {
    const { image, canvas, ctx } = this;
    if (!image) return;
    if (canvas.width !== image.width || canvas.height !== image.height) {
      canvas.width = image.width;
      canvas.height = image.height;
    }
    ctx.drawImage(image, 0, 0);
    const scale = image.width / Math.max(1, canvas.clientWidth); // image pixels per CSS pixel
    const drawn = [];
    for (const ns of this.order) {
      const s = this.detections.get(ns);
      if (!s || !s.valid || !Array.isArray(s.corners) || s.corners.length !== 4) continue;
      if (typeof s.stamp === "number" && Math.abs(s.stamp - this.t) > MATCH_S) continue;
      this.drawMarker(ns, s, COLOURS[this.order.indexOf(ns) % COLOURS.length], scale);
      drawn.push(`${ns}:${s.marker_id}:${s.corners.flat().map((v) => v.toFixed(1)).join(",")}`);
    }
    Object.assign(canvas.dataset, { t: String(this.t), fetched: String(this.fetched), width: String(image.width),
      detections: drawn.join(" ") });
    this.showState();
  }

  drawMarker(ns, s, colour, scale) {
    const { ctx } = this;
    const c = s.corners;
    ctx.lineWidth = 2.5 * scale;
    ctx.strokeStyle = colour;
    ctx.setLineDash(s.state === "coasting" ? [6 * scale, 4 * scale] : []);
    ctx.beginPath();
    c.forEach(([u, v], i) => (i ? ctx.lineTo(u, v) : ctx.moveTo(u, v)));
    ctx.closePath();
    ctx.stroke();
    ctx.setLineDash([]);
    // heading: the marker's x axis, corner 0 -> corner 1, drawn from the centre one side long
    const cu = (c[0][0] + c[1][0] + c[2][0] + c[3][0]) / 4;
    const cv = (c[0][1] + c[1][1] + c[2][1] + c[3][1]) / 4;
    const du = c[1][0] - c[0][0];
    const dv = c[1][1] - c[0][1];
    const a = Math.atan2(dv, du);
    const tipU = cu + du;
    const tipV = cv + dv;
    ctx.beginPath();
    ctx.moveTo(cu, cv);
    ctx.lineTo(tipU, tipV);
    const head = 8 * scale;
    ctx.moveTo(tipU, tipV);
    ctx.lineTo(tipU - head * Math.cos(a - 0.5), tipV - head * Math.sin(a - 0.5));
    ctx.moveTo(tipU, tipV);
    ctx.lineTo(tipU - head * Math.cos(a + 0.5), tipV - head * Math.sin(a + 0.5));
    ctx.stroke();
    const text = `${ns || "/"} #${s.marker_id}`;
    ctx.font = `700 ${Math.round(14 * scale)}px system-ui, sans-serif`;
    const w = ctx.measureText(text).width + 8 * scale;
    const top = Math.min(...c.map((p) => p[1])) - 22 * scale;
    ctx.fillStyle = "rgba(0, 0, 0, 0.7)";
    ctx.fillRect(cu - w / 2, top, w, 18 * scale);
    ctx.fillStyle = colour;
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.fillText(text, cu, top + 2 * scale);
  }

  /** The caption: live (frame age, recording), silent (since when), or waiting for a first frame. */
  showState() {
    const key = this.key ?? "the camera";
    let state;
    let text;
    if (this.received === null) {
      state = "waiting";
      text = this.key === null ? "Camera: waiting for the live stream" : `Camera: no frame from ${key} yet`;
    } else {
      const age = performance.now() - this.received;
      state = age > SILENT_MS ? "silent" : "live";
      const recording = this.recording ? `trials record ${this.recording} fps` : "trials record no video";
      text = state === "silent" ? `Camera silent: no frame from ${key} for ${ago(age)}`
        : `Camera ${key} · live · ${recording}`;
    }
    this.figure.dataset.state = state;
    if (this.caption.textContent !== text) this.caption.textContent = text;
  }
}
