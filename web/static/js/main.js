// Wires the dashboard together: credentials, the live arena fed by the service's event stream, the trial
// panel with the session form, and the results.

import { credentials, get, worldGeometry } from "./api.js";
import { CameraView } from "./camera.js";
import { $, el, replaceChildren, say } from "./dom.js";
import { setupEmergencyStop } from "./estop.js";
import { LiveArena } from "./live.js";
import { ResultsView } from "./results.js";
import { SessionForm } from "./sessionform.js";
import { openStream } from "./sse.js";
import { TrialPanel } from "./trial.js";

const SYNC_MS = 10_000; // how often the session list is compared with the service's

/** The operator and token fields; ``onToken`` runs when a new token is saved. */
function setupCredentials(onToken) {
  const form = $("#credentials");
  const state = $("#token-state");
  const show = () => { state.textContent = credentials.token ? "token set" : "no token"; };
  form.elements.operator.value = credentials.operator;
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    credentials.operator = form.elements.operator.value.trim();
    const token = form.elements.token.value.trim();
    form.elements.token.value = "";
    if (token) credentials.token = token;
    show();
    if (token) onToken();
  });
  $("#forget-token").addEventListener("click", () => { credentials.token = ""; show(); });
  show();
}

class Dashboard {
  constructor() {
    this.arena = new LiveArena($("#arena-canvas"), $("#robot-list"));
    this.camera = new CameraView($("#camera"), $("#camera-canvas"), $("#camera-status"));
    this.worldSelect = $("#live-world");
    this.pinnedWorld = null; // a world the operator picked by hand
    this.worldSelect.addEventListener("change", () => {
      this.pinnedWorld = this.worldSelect.value;
      this.showWorld(this.pinnedWorld);
    });
    $("#show-rays").addEventListener("change", (e) => { this.arena.showRays = e.target.checked; });
    this.arena.showRays = $("#show-rays").checked;
    $("#clear-trails").addEventListener("click", () => this.arena.clearTrails());
    this.results = new ResultsView();
    this.trials = new TrialPanel({ onSession: (s) => this.onSession(s), onChange: () => this.refreshResults() });
    this.sessionForm = new SessionForm({ onCreated: (s) => this.onCreated(s) });
    this.trialIds = new Map(); // namespace -> trial id its trail belongs to
  }

  async start() {
    await this.load();
    setInterval(() => this.trials.syncSessions().then((s) => this.results.setSessions(s))
      .catch(() => {}), SYNC_MS); // an outage shows in the connection line; the next tick retries
    this.stream = openStream("/api/live/stream?scan=true&camera=true", {
      onEvent: (type, data) => this.onLive(type, data),
      onState: (state, why) => {
        const node = $("#connection");
        node.dataset.state = state;
        node.textContent = state === "closed" ? `Live stream: reconnecting (${why})` : `Live stream: ${state}`;
      },
    });
  }

  /** Everything read at start; again once a token is entered (reads from another machine need one). */
  async load() {
    const message = $("#trial-message");
    try {
      const worlds = await get("/api/worlds");
      say(message, "");
      const keep = this.worldSelect.value;
      replaceChildren(this.worldSelect, worlds.map((w) => el("option", { value: w, text: w })));
      if (worlds.includes(keep)) this.worldSelect.value = keep;
      this.sessionForm.setWorlds(worlds);
      if (this.worldSelect.value) await this.showWorld(this.worldSelect.value);
      await this.trials.loadSessions();
    } catch (err) {
      say(message, `Cannot load the dashboard: ${err.message}`, "error");
      return;
    }
    this.results.setSessions(this.trials.sessions);
    this.results.refresh();
    this.results.loadRuns();
  }

  async showWorld(name) {
    try {
      this.arena.setWorld(await worldGeometry(name));
      this.worldSelect.value = name;
    } catch (err) {
      say($("#trial-message"), `Cannot draw world ${name}: ${err.message}`, "error");
    }
  }

  onSession(session) {
    if (session && !this.pinnedWorld && session.world !== this.arena.view.world?.name) this.showWorld(session.world);
  }

  async onCreated(session) {
    await this.trials.loadSessions(session.id);
    this.results.setSessions(this.trials.sessions);
  }

  async refreshResults() {
    try {
      this.results.setSessions(await get("/api/sessions"));
    } catch (err) {
      say($("#results-message"), `Could not load the sessions: ${err.message}`, "error");
    }
    await this.results.refresh();
  }

  onLive(type, data) {
    const ns = data.ns;
    if (type === "pose") {
      this.arena.pose(ns, { x: data.x, y: data.y, yaw: data.yaw });
      this.trials.live(data);
    } else if (type === "trail") {
      this.arena.trail(ns, data.points.map(([, x, y]) => [x, y]), data.complete);
      this.trialIds.set(ns, data.trial_id);
    } else if (type === "trial") {
      if (data.trial_id !== this.trialIds.get(ns)) {
        this.arena.trail(ns, [], true);
        this.trialIds.set(ns, data.trial_id);
      }
      this.arena.goal(ns, data.goal ? { x: data.goal[0], y: data.goal[1], done: data.state !== "running" } : null);
      this.trials.live(data);
      const elsewhere = data.session_id !== this.trials.session?.id; // the trial panel follows its own session
      if (data.state === "finished" && elsewhere) setTimeout(() => this.refreshResults(), 500);
    } else if (type === "scan") {
      this.arena.scan(ns, data);
    } else if (type === "tracker") {
      this.arena.lost(ns, data.status?.state === "lost" ? "the tracker lost it" : null);
      this.camera.tracker(ns, data.status || {});
    } else if (type === "camera") {
      this.camera.status(data);
    } else if (type === "agent") {
      this.arena.agent(ns, data);
    } else if (type === "battery") {
      this.arena.battery(ns, data);
    } else if (type === "return") {
      this.trials.returning(data);
    }
  }
}

const dashboard = new Dashboard();
setupEmergencyStop(() => dashboard.trials.loadSessions().catch(() => {}));
setupCredentials(() => {
  dashboard.load();
  dashboard.stream?.reconnect();
});
dashboard.start();
