// The form that creates a session: name, world, algorithm, model (or several models and their order), robot,
// goals x trials per goal.

import { credentials, post, worldGeometry } from "./api.js";
import { $, el, replaceChildren, say } from "./dom.js";

/** "x, y" per line -> [{x, y}]; throws naming the bad line. */
export function parseGoals(text) {
  const lines = text.split("\n").map((l) => l.trim()).filter(Boolean);
  return lines.map((line, i) => {
    const parts = line.split(/[\s,;]+/).filter(Boolean).map(Number);
    if (parts.length !== 2 || !parts.every(Number.isFinite)) {
      throw new Error(`goals, line ${i + 1}: expected "x, y" in metres, got "${line}"`);
    }
    return { x: parts[0], y: parts[1] };
  });
}

/** "algorithm model [hash]" per line -> [{algorithm, model_id, model_hash}]; throws naming the bad line. */
export function parseModels(text) {
  const lines = text.split("\n").map((l) => l.trim()).filter(Boolean);
  const models = lines.map((line, i) => {
    const parts = line.split(/\s+/);
    if (parts.length < 2 || parts.length > 3) {
      throw new Error(`models, line ${i + 1}: expected "algorithm model [hash]", got "${line}"`);
    }
    return { algorithm: parts[0], model_id: parts[1], model_hash: parts[2] ?? "" };
  });
  if (models.length === 1) throw new Error("models: give two or more (one model: use Algorithm and Model)");
  return models;
}

export class SessionForm {
  constructor({ onCreated }) {
    this.form = $("#session-form");
    this.message = $("#session-form-message");
    this.onCreated = onCreated;
    this.form.elements.world.addEventListener("change", () => this.fillGoals());
    this.form.addEventListener("submit", (event) => { event.preventDefault(); this.submit(); });
  }

  setWorlds(worlds) {
    const select = this.form.elements.world;
    const keep = select.value;
    replaceChildren(select, worlds.map((w) => el("option", { value: w, text: w })));
    if (worlds.includes(keep)) select.value = keep;
    if (!this.form.elements.goals.value.trim()) this.fillGoals();
  }

  async fillGoals() {
    const name = this.form.elements.world.value;
    if (!name) return;
    try {
      const world = await worldGeometry(name);
      this.form.elements.goals.value = world.evaluation_goals.map(([x, y]) => `${x}, ${y}`).join("\n");
    } catch (err) {
      say(this.message, err.message, "error");
    }
  }

  async submit() {
    const f = this.form.elements;
    let goals;
    let models;
    try {
      goals = parseGoals(f.goals.value);
      models = parseModels(f.models.value);
    } catch (err) {
      return say(this.message, err.message, "error");
    }
    const spec = {
      name: f.name.value.trim(), world: f.world.value, algorithm: f.algorithm.value.trim(),
      model_id: f.model_id.value.trim(), robot_namespace: f.robot_namespace.value.trim(),
      operator: credentials.operator, notes: f.notes.value, trials_per_goal: Number(f.trials_per_goal.value),
      goals: goals.length ? goals : null,
    };
    if (models.length) { // the session's own algorithm and model follow from its models
      Object.assign(spec, { algorithm: null, model_id: "", models, order: f.order.value });
      if (f.order.value === "random" && f.order_seed.value.trim()) spec.order_seed = Number(f.order_seed.value);
    }
    try {
      const session = await post("/api/sessions", spec);
      say(this.message, `Created session #${session.id}: ${session.trials_planned} trials planned`, "ok");
      await this.onCreated(session);
    } catch (err) {
      say(this.message, `Could not create the session: ${err.message}`, "error");
    }
  }
}
