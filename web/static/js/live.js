// The live arena: robots, trails, the active goal and lidar rays on the map, redrawn every animation frame.
// Poses arrive at the stream's rate; between two poses the drawing interpolates, so motion looks smooth
// with one sample of delay. A robot with no pose for STALE_MS, or that the service reports lost, is drawn
// greyed and dashed with the label LOST, never frozen in place as if fine.

import { el, num, replaceChildren } from "./dom.js";
import { MapView } from "./mapview.js";

const STALE_MS = 1500;
const TRAIL_POINTS = 3000;
const TRAIL_STEP = 0.01; // metres between stored trail points
const TELEPORT = 0.5; // metres: a longer step between poses is a reset, not a drive; the trail restarts
const ROBOT_COLOURS = ["#005a9c", "#b33c00", "#00734d", "#7a3d8f"];

function lerpAngle(a, b, f) {
  const d = Math.atan2(Math.sin(b - a), Math.cos(b - a));
  return a + d * f;
}

class RobotTrack {
  constructor(ns, colour) {
    this.ns = ns;
    this.colour = colour;
    this.prev = null;
    this.cur = null;
    this.trail = [];
    this.scan = null;
    this.lostReason = null; // set by the service (e.g. the tracker lost the marker)
    this.agent = null;
    this.battery = null; // the latest battery_state summary: {voltage, mean, level, ...}
  }

  addPose(pose, now) {
    const jumped = this.cur && Math.hypot(pose.x - this.cur.x, pose.y - this.cur.y) > TELEPORT;
    this.prev = jumped ? null : this.cur; // after a reset, draw the new place at once: no glide across the arena
    this.cur = { ...pose, recv: now };
    if (jumped) this.trail = [];
    const last = this.trail.at(-1);
    if (!last || Math.hypot(pose.x - last[0], pose.y - last[1]) >= TRAIL_STEP) {
      this.trail.push([pose.x, pose.y]);
      if (this.trail.length > TRAIL_POINTS) this.trail.splice(0, this.trail.length - TRAIL_POINTS);
    }
  }

  /** The pose to draw now: between the previous and the latest sample. */
  drawnPose(now) {
    if (!this.cur) return null;
    if (!this.prev) return this.cur;
    const interval = Math.min(500, Math.max(10, this.cur.recv - this.prev.recv));
    const f = Math.min(1, (now - this.cur.recv) / interval);
    const { prev, cur } = this;
    return { x: prev.x + (cur.x - prev.x) * f, y: prev.y + (cur.y - prev.y) * f, yaw: lerpAngle(prev.yaw, cur.yaw, f) };
  }

  lost(now) {
    return this.lostReason !== null || !this.cur || now - this.cur.recv > STALE_MS;
  }
}

export class LiveArena {
  constructor(canvas, list) {
    this.view = new MapView(canvas, "75vh");
    this.list = list;
    this.robots = new Map();
    this.goals = new Map(); // namespace -> {x, y, done}
    this.showRays = true;
    this.items = new Map();
    requestAnimationFrame((t) => this.frame(t));
  }

  setWorld(world) {
    if (this.view.world?.name !== world.name) this.view.setWorld(world);
  }

  robot(ns) {
    if (!this.robots.has(ns)) {
      this.robots.set(ns, new RobotTrack(ns, ROBOT_COLOURS[this.robots.size % ROBOT_COLOURS.length]));
      this.renderList();
    }
    return this.robots.get(ns);
  }

  pose(ns, pose) {
    this.robot(ns).addPose(pose, performance.now());
  }

  /** A trail from the service: ``complete`` replaces the drawn one, otherwise it continues it. */
  trail(ns, points, complete = true) {
    const r = this.robot(ns);
    r.trail = (complete ? points : r.trail.concat(points)).slice(-TRAIL_POINTS);
  }

  scan(ns, scan) {
    this.robot(ns).scan = scan;
  }

  lost(ns, reason) {
    this.robot(ns).lostReason = reason || null;
  }

  agent(ns, status) {
    this.robot(ns).agent = status;
  }

  battery(ns, status) {
    this.robot(ns).battery = status;
    const item = this.items.get(ns);
    if (!item) return;
    const node = item.querySelector(".battery");
    const text = `battery ${num(status.mean)} V${status.level === "ok" ? "" : status.level === "warn" ? " (low)" : " (too low: paused)"}`;
    Object.assign(item.dataset, { battery: num(status.mean), batteryLevel: status.level });
    node.dataset.level = status.level;
    if (node.textContent !== text) node.textContent = text;
  }

  goal(ns, goal) {
    if (goal) this.goals.set(ns, goal);
    else this.goals.delete(ns);
  }

  clearTrails() {
    for (const r of this.robots.values()) r.trail = r.cur ? [[r.cur.x, r.cur.y]] : [];
  }

  renderList() {
    replaceChildren(this.list, [...this.robots.keys()].map((ns) => {
      const item = el("li", { dataset: { ns, state: "lost" } }, el("span", { class: "name", text: ns || "/" }),
        el("span", { class: "battery", text: "" }), el("span", { class: "where", text: "no pose yet" }));
      this.items.set(ns, item);
      return item;
    }));
  }

  frame(t) {
    const view = this.view;
    if (view.world) {
      view.clear();
      view.drawWorld();
      for (const g of this.goals.values()) view.drawGoal(g.x, g.y, g.done ? "#4d4d4d" : "#00734d", { done: g.done });
      for (const r of this.robots.values()) this.drawRobot(r, t);
    }
    requestAnimationFrame((next) => this.frame(next));
  }

  drawRobot(r, now) {
    const view = this.view;
    const lost = r.lost(now);
    view.drawPath(r.trail, lost ? "#8c8c8c" : r.colour, { width: 2.5, dash: lost ? [6, 5] : [] });
    const pose = lost ? r.cur : r.drawnPose(now);
    if (!pose) return;
    if (this.showRays && r.scan && !lost) view.drawRays(pose, r.scan);
    const [px, py] = view.toCss(view.drawRobot(pose, { colour: r.colour, label: r.ns || "/", lost }));
    const item = this.items.get(r.ns);
    if (!item) return;
    Object.assign(item.dataset, { state: lost ? "lost" : "ok", px: px.toFixed(1), py: py.toFixed(1),
      x: pose.x.toFixed(3), y: pose.y.toFixed(3), yaw: pose.yaw.toFixed(3) });
    const why = r.lostReason ? `LOST (${r.lostReason})` : "LOST (no pose)";
    const driving = r.agent?.alive && r.agent.status?.model_name ? ` (${r.agent.status.model_name})` : "";
    const agent = r.agent ? ` · agent ${r.agent.alive ? "up" : "down"}${driving}` : "";
    const where = `x ${num(pose.x)} m, y ${num(pose.y)} m, ${num((pose.yaw * 180) / Math.PI, 0)}°`;
    const text = (lost ? why : where) + agent;
    if (item.lastChild.textContent !== text) item.lastChild.textContent = text;
  }
}
