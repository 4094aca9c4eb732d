// The trial panel: pick a session, see its next goal and the running trial (timer, live outcome), start,
// abort and override trials. Starting asks for confirmation (the robot will drive); aborting does not
// (stopping a robot must never wait on a dialog).

import { credentials, get, post } from "./api.js";
import { askOverride, confirmAction } from "./dialogs.js";
import { $, duration, el, localTime, num, outcomeBadge, replaceChildren, say, sessionLabel, trialTime } from "./dom.js";
import { TrialReplay } from "./replay.js";

const POLL_MS = 2000;
const ORDERS = { abba: "ABBA blocks across goals", random: "seeded random" };

/** "dqn_general (DQN)": a trial's model, or a session's models entry. */
function modelLabel(m) {
  return m.model_id ? `${m.model_id} (${m.algorithm.toUpperCase()})` : m.algorithm.toUpperCase();
}

/** The model the plan assigns a slot (null in a session of one model). */
function plannedModel(session, slot) {
  const plan = session.plan;
  return plan.models?.length ? plan.models[plan.assignment[slot.goal_index][slot.repetition]] : null;
}

function sessionModels(s) {
  if (!s.plan.models?.length) return s.model_id || "–";
  const order = s.plan.order === "random" ? `${ORDERS.random}, seed ${s.plan.order_seed}` : ORDERS[s.plan.order];
  return `${s.plan.models.map(modelLabel).join(", ")} · order: ${order}`;
}

const PAUSE_REASONS = { emergency_stop: "after an emergency stop", battery_low: "because the robot's battery is low" };

export class TrialPanel {
  constructor({ onSession, onChange }) {
    this.onSession = onSession;
    this.onChange = onChange; // results may have changed: a trial finished, or an outcome was overridden
    this.finished = null; // ids of the session's finished trials, as last seen
    this.sessions = [];
    this.session = null;
    this.trials = [];
    this.liveTrial = null; // the latest live status of the running trial: {trial_id, elapsed, goal_distance, ...}
    this.select = $("#session-select");
    this.message = $("#trial-message");
    this.replay = new TrialReplay();
    this.select.addEventListener("change", () => this.choose(Number(this.select.value) || null));
    $("#start-trial").addEventListener("click", () => this.start());
    $("#abort-trial").addEventListener("click", () => this.abort());
    $("#confirm-start").addEventListener("click", () => this.confirmAtStart());
    $("#resume-session").addEventListener("click", () => this.resume());
    $("#drive-back").addEventListener("click", () => this.driveBack());
    setInterval(() => this.tick(), 100);
    setInterval(() => { if (this.running()) this.refresh(); }, POLL_MS);
  }

  /** A trial status or a pose from the live stream (both carry trial_id and elapsed while a trial runs). */
  live(data) {
    if (data.trial_id === null || data.trial_id === undefined) return;
    this.liveTrial = { ...(this.liveTrial?.trial_id === data.trial_id ? this.liveTrial : {}), ...data };
    const known = this.trials.find((t) => t.id === data.trial_id);
    const changed = data.state && (!known || known.state !== data.state);
    // the live stream runs ahead of the database by a flush (~0.1 s); the poll covers a longer lag
    if (changed && data.session_id === this.session?.id) setTimeout(() => this.refresh(), 300);
  }

  running() {
    return this.trials.find((t) => t.state === "running") || null;
  }

  /** The robot's drive back to the start (the live stream's ``return`` event) for the session's robot. */
  returning(data) {
    if (this.session && data.ns !== this.session.robot_namespace) return;
    const node = $("#now-return");
    node.dataset.state = data.state;
    if (data.state === "driving") {
      node.textContent = `driving back: ${num(data.distance)} m, ${num(data.heading_error_deg, 0)}° from the start`;
    } else if (data.state === "arrived") {
      node.textContent = `back at the start (${num(data.distance, 3)} m, ${num(data.heading_error_deg, 0)}°)`;
    } else {
      node.textContent = `stopped: ${data.why}. Place the robot at the start and press "Robot is at start" (or ` +
        `"Drive back to start" once the cause is gone), then start the next trial.`;
    }
  }

  /** Reload the session list; ``selectId`` picks one (default: keep the current one, else the newest). */
  async loadSessions(selectId = null) {
    const keep = selectId ?? this.session?.id ?? null;
    this.showSessions(await get("/api/sessions"));
    const pick = keep ?? this.sessions.at(-1)?.id ?? null;
    if (pick !== null) this.select.value = String(pick);
    if (pick !== this.session?.id || selectId !== null) await this.choose(pick);
  }

  /** Sessions another operator created appear without a reload; the choice stays as it is. */
  async syncSessions() {
    const sessions = await get("/api/sessions");
    const names = (list) => list.map((s) => `${s.id} ${s.name}`).join("\n");
    if (names(sessions) !== names(this.sessions)) {
      const keep = this.select.value;
      this.showSessions(sessions);
      this.select.value = keep;
    }
    return sessions;
  }

  showSessions(sessions) {
    this.sessions = sessions;
    replaceChildren(this.select, sessions.length ? [] : el("option", { value: "", text: "no sessions yet" }),
      sessions.map((s) => el("option", { value: s.id, text: sessionLabel(s) })));
  }

  async choose(sessionId) {
    this.session = this.sessions.find((s) => s.id === sessionId) || null;
    this.trials = [];
    this.finished = null;
    await this.refresh();
  }

  async refresh() {
    if (!this.session) return this.render();
    try {
      const [session, trials] = await Promise.all([get(`/api/sessions/${this.session.id}`),
        get(`/api/sessions/${this.session.id}/trials`)]);
      this.session = session;
      this.trials = trials;
      const finished = new Set(trials.filter((t) => t.state === "finished").map((t) => t.id));
      if (this.finished && [...finished].some((id) => !this.finished.has(id))) this.onChange();
      this.finished = finished;
    } catch (err) {
      say(this.message, err.message, "error");
    }
    this.render();
    this.onSession(this.session, this.running());
  }

  render() {
    const s = this.session;
    const info = $("#session-info");
    if (!s) {
      replaceChildren(info, el("p", { text: "Create a session below, or pick one." }));
    } else {
      const row = (k, v) => [el("dt", { text: k }), el("dd", { text: v })];
      replaceChildren(info, row("Name", s.name), row("World", s.world), row("Algorithm", s.algorithm.toUpperCase()),
        row(s.plan.models?.length ? "Models" : "Model", sessionModels(s)), row("Robot", s.robot_namespace || "/"), row("Operator", s.operator || "–"),
        row("Progress", `${s.trials_done} of ${s.trials_planned} trials`), s.notes ? row("Notes", s.notes) : null);
    }
    const trial = this.running() || this.trials.at(-1) || null;
    const next = !this.running() && s?.next_slot;
    const slot = next || trial;
    const goal = slot && s ? s.plan.goals[slot.goal_index] : null;
    $("#now-goal-label").textContent = next ? "Next goal" : "Goal";
    $("#now-goal").textContent = goal ? `G${slot.goal_index} (${num(goal.x)}, ${num(goal.y)}) m` : "–";
    $("#now-repetition").textContent = slot && s ? `${slot.repetition + 1} of ${s.plan.trials_per_goal}` : "–";
    // the model of the running (or last) trial as stored, or the one the plan assigns the next slot
    const model = next ? (plannedModel(s, next) ?? s) : trial;
    $("#now-model-label").textContent = next ? "Next model" : "Model";
    $("#now-model").textContent = model ? modelLabel(model) : "–";
    const outcome = $("#now-outcome");
    outcome.textContent = trial ? (trial.outcome ?? "running") : "–";
    outcome.dataset.outcome = trial ? (trial.outcome ?? "running") : "";
    $("#now-trial").textContent = trial ? `#${trial.id}` : "–";
    const paused = s?.paused || null;
    $("#session-paused").hidden = !paused;
    if (paused) {
      const why = PAUSE_REASONS[paused.reason] || paused.reason;
      $("#session-paused-text").textContent = `Paused ${why} (by ${paused.by || "?"}, ${localTime(paused.at)}). ` +
        "No trial starts until you resume the session.";
    }
    $("#start-trial").disabled = !s || !s.next_slot || Boolean(this.running()) || Boolean(paused);
    $("#abort-trial").disabled = !this.running();
    $("#confirm-start").disabled = !s;
    $("#drive-back").disabled = !s || Boolean(this.running());
    this.renderTrials();
    this.tick();
  }

  tick() {
    const trial = this.running() || this.trials.at(-1);
    const timer = $("#now-timer");
    const live = trial && this.liveTrial?.trial_id === trial.id ? this.liveTrial : null;
    $("#now-distance").textContent = live && trial.state === "running" && live.goal_distance != null
      ? `${num(live.goal_distance)} m` : "–";
    if (!trial) timer.textContent = "–";
    else if (trial.state !== "running") timer.textContent = trialTime(trial);
    else if (live && live.elapsed != null) { // robot time (sim --speed), standing still while paused
      timer.textContent = duration(live.elapsed) + (live.paused ? " · paused: robot unseen, holding" : "");
    }
    else timer.textContent = duration((Date.now() - Date.parse(trial.started_at)) / 1000);
  }

  renderTrials() {
    const body = $("#session-trials tbody");
    replaceChildren(body, this.trials.slice().reverse().map((t) => el("tr", { dataset: { trialId: t.id } },
      el("td", { text: `#${t.id}` }), el("td", { text: `G${t.goal_index} · ${t.repetition + 1}` }),
      el("td", { class: "model", text: modelLabel(t) }),
      el("td", {}, outcomeBadge(t), t.override_reason
        ? el("span", { class: "note", text: ` (was ${t.auto_outcome}: ${t.override_reason})` }) : null),
      el("td", { text: trialTime(t), title: `started ${localTime(t.started_at)}` }),
      el("td", {}, t.state === "finished" ? [el("button", { type: "button", class: "small", text: "Override…",
        onclick: () => this.override(t) }), " ", el("button", { type: "button", class: "small secondary", text: "Replay",
        onclick: () => this.replay.open(t) })] : null))));
  }

  async act(what, fn) {
    try {
      say(this.message, `${what}…`);
      await fn();
      say(this.message, `${what}: done`, "ok");
    } catch (err) {
      say(this.message, `${what}: ${err.message}`, "error");
    }
    await this.refresh();
  }

  async start() {
    const s = this.session;
    if (!s?.next_slot) return;
    const goal = s.plan.goals[s.next_slot.goal_index];
    const ok = await confirmAction("Start a trial? The robot will drive.",
      `Session "${s.name}": goal G${s.next_slot.goal_index} at (${num(goal.x)}, ${num(goal.y)}) m, repetition ` +
      `${s.next_slot.repetition + 1} of ${s.plan.trials_per_goal}, model ${modelLabel(plannedModel(s, s.next_slot) ?? s)}. ` +
      "Make sure the arena is clear.", "Start trial");
    if (!ok) return;
    await this.act("Start trial", () => post(`/api/sessions/${s.id}/trials`, { operator: credentials.operator }));
  }

  async abort() {
    const trial = this.running();
    if (trial) await this.act("Abort", () => post(`/api/trials/${trial.id}/abort`,
      { operator: credentials.operator, reason: "aborted from the dashboard" }));
  }

  async resume() {
    const s = this.session;
    if (!s?.paused) return;
    await this.act("Resume session", () => post(`/api/sessions/${s.id}/resume`, { operator: credentials.operator }));
  }

  async confirmAtStart() {
    const s = this.session;
    if (!s) return;
    await this.act("Robot at start", () => post(`/api/sessions/${s.id}/confirm-start`,
      { operator: credentials.operator }));
  }

  async driveBack() {
    const s = this.session;
    if (!s) return;
    await this.act("Drive back to start", () => post(`/api/sessions/${s.id}/return`,
      { operator: credentials.operator }));
  }

  async override(trial) {
    const change = await askOverride(trial);
    if (!change) return;
    await this.act(`Override trial #${trial.id}`, () => post(`/api/trials/${trial.id}/outcome`,
      { ...change, operator: credentials.operator }));
    this.onChange();
  }
}
