// Small DOM helpers. Every piece of text goes in through textContent (or an attribute), never innerHTML,
// so session names, notes and operator names from users can never inject markup.

export function el(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(props)) {
    if (value === undefined || value === null || value === false) continue;
    if (key === "class") node.className = value;
    else if (key === "text") node.textContent = value;
    else if (key === "dataset") Object.assign(node.dataset, value);
    else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
    else node.setAttribute(key, value === true ? "" : String(value));
  }
  node.append(...children.flat(Infinity).filter((c) => c !== null && c !== undefined && c !== false));
  return node;
}

export function $(selector, root = document) {
  const node = root.querySelector(selector);
  if (!node) throw new Error(`dashboard: missing element ${selector}`);
  return node;
}

export function replaceChildren(node, ...children) {
  node.replaceChildren(...children.flat(Infinity).filter((c) => c !== null && c !== undefined && c !== false));
}

export function num(value, digits = 2) {
  return value === null || value === undefined || Number.isNaN(value) ? "–" : Number(value).toFixed(digits);
}

/** A trial's outcome as a coloured badge ("running" while it runs). */
export function outcomeBadge(trial) {
  const outcome = trial.outcome ?? "running";
  return el("span", { class: "outcome", dataset: { outcome }, text: outcome });
}

export function sessionLabel(s) {
  return `#${s.id} ${s.name} (${s.algorithm.toUpperCase()}, ${s.world})`;
}

export function duration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "–";
  const s = Math.max(0, seconds);
  const m = Math.floor(s / 60);
  return `${String(m).padStart(2, "0")}:${(s - 60 * m).toFixed(1).padStart(4, "0")}`;
}

/** A trial's episode time (its pauses left out), with the paused time beside it when it paused. */
export function trialTime(trial) {
  const paused = trial.paused_time > 0 ? ` (+${num(trial.paused_time, 1)} s paused)` : "";
  return duration(trial.episode_time) + paused;
}

/** A time of today as hh:mm:ss, an older one with its date. */
export function localTime(iso) {
  if (!iso) return "–";
  const t = new Date(iso);
  const time = t.toLocaleTimeString([], { hour12: false });
  return t.toDateString() === new Date().toDateString() ? time : `${t.toLocaleDateString()} ${time}`;
}

/** Put a message in a status line (role=status/alert elements announce it to screen readers). */
export function say(node, text, kind = "info") {
  node.textContent = text;
  node.dataset.kind = kind;
}
