// Table I: per world, each algorithm's success rate (Wilson 95 % interval), episode time mean ± std,
// SPL, collisions and timeouts; DQN and DDQN side by side, then any other algorithm, each headed by the
// models its trials were driven by (a trial counts under its own model's algorithm). Beside it, Fisher's
// test DQN vs DDQN with its power at these counts, and the trials per algorithm an exact test would need
// to tell the observed rates apart (/api/stats/plan, as `arena study plan`).

import { el, num, replaceChildren } from "./dom.js";

const PREFERRED = ["dqn", "ddqn"];
const COLUMNS = ["Success % (95 % CI)", "Time (s)", "SPL", "Coll.", "T/O", "n"];
const CAPTION = "Success rate with Wilson 95 % interval; episode time over successful trials, mean ± sample std; "
  + "SPL: success weighted by path length; Coll.: collisions; T/O: timeouts; n: trials counted "
  + "(aborted and interrupted trials excluded). Fisher p (power): DQN vs DDQN, two-sided, with the test's "
  + "exact power at these trial counts were the observed rates true; trials for 80 % power: per algorithm, "
  + "for the observed rates rounded to 0.01 (arena study plan).";

export function algorithmOrder(rows) {
  const names = [...new Set(rows.map((r) => r.algorithm))];
  const rank = (a) => (PREFERRED.includes(a) ? PREFERRED.indexOf(a) : PREFERRED.length);
  return names.sort((a, b) => rank(a) - rank(b) || a.localeCompare(b));
}

/** The model ids an algorithm's rows count (a session of two models gives each its own row). */
function modelsOf(rows, algorithm) {
  const ids = [...new Set(rows.filter((r) => r.algorithm === algorithm).flatMap((r) => r.models ?? []))].sort();
  return ids.length ? el("span", { class: "models", text: ` · ${ids.join(", ")}` }) : null;
}

function cells(row) {
  if (!row) return COLUMNS.map(() => el("td", { class: "empty", text: "–" }));
  const pc = (v) => (100 * v).toFixed(1);
  const rate = row.success_rate === null ? "–"
    : `${pc(row.success_rate)} (${pc(row.success_ci95[0])}–${pc(row.success_ci95[1])})`;
  const time = row.episode_time_mean === null ? "–"
    : `${num(row.episode_time_mean, 1)}${row.episode_time_std === null ? "" : ` ± ${num(row.episode_time_std, 1)}`}`;
  return [rate, time, num(row.spl, 2), String(row.collisions), String(row.timeouts), String(row.trials)]
    .map((text) => el("td", { text }));
}

function fisherCell(c) {
  if (!c) return "–";
  return `${c.p_value.toPrecision(3)}${c.power === null ? "" : ` (${c.power.toFixed(2)})`}`;
}

/** Fill each world's "trials for 80 % power" cell from ``fetchPlan(p1, p2)``; the paper's note from the first. */
async function fillPlans(container, stats, fetchPlan) {
  let paperNote = null;
  let noteWorld = null;
  for (const c of stats.comparisons) {
    const cell = container.querySelector(`tr[data-world="${CSS.escape(c.world)}"] td.plan`);
    const rate = (s, f) => Math.round(100 * s / (s + f)) / 100;
    try {
      const plan = await fetchPlan(rate(c.a_successes, c.a_failures), rate(c.b_successes, c.b_failures));
      if (cell) cell.textContent = plan.trials_per_algorithm === null ? (plan.p1 === plan.p2 ? "equal rates" : "> 300")
        : String(plan.trials_per_algorithm);
      if (!paperNote) [paperNote, noteWorld] = [plan, c.world];
    } catch (err) {
      if (cell) cell.textContent = "?";
    }
  }
  const note = container.querySelector("#table1-plan-note");
  if (note && paperNote) {
    note.textContent = `The paper's ${paperNote.paper_trials} trials per algorithm and world would have had `
      + `power ${paperNote.paper_power.toFixed(2)} to tell the rates observed in ${noteWorld} apart.`;
  }
}

export function renderTable1(container, stats, fetchPlan = null) {
  if (!stats.rows.length) {
    replaceChildren(container, el("p", { class: "empty", text: "No finished trials in this scope yet." }));
    return;
  }
  const algorithms = algorithmOrder(stats.rows);
  const worlds = [...new Set(stats.rows.map((r) => r.world))].sort();
  const fisher = new Map(stats.comparisons.map((c) => [c.world, c]));
  const byKey = new Map(stats.rows.map((r) => [`${r.world}\u0000${r.algorithm}`, r]));
  const head = el("thead", {},
    el("tr", {}, el("th", { rowspan: 2, scope: "col", text: "World" }),
      algorithms.map((a) => el("th", { colspan: COLUMNS.length, scope: "colgroup", class: "group",
        dataset: { algorithm: a } }, a.toUpperCase(), modelsOf(stats.rows, a))),
      el("th", { rowspan: 2, scope: "col", text: "Fisher p (power), DQN vs DDQN" }),
      el("th", { rowspan: 2, scope: "col", text: "Trials for 80 % power" })),
    el("tr", {}, algorithms.map(() => COLUMNS.map((c) => el("th", { scope: "col", text: c })))));
  const body = el("tbody", {}, worlds.map((w) => el("tr", { dataset: { world: w } },
    el("th", { scope: "row", text: w }),
    algorithms.map((a) => cells(byKey.get(`${w}\u0000${a}`))),
    el("td", { class: "fisher", text: fisherCell(fisher.get(w)) }),
    el("td", { class: "plan", text: fisher.has(w) ? "…" : "–" }))));
  replaceChildren(container, el("div", { class: "table-scroll" }, el("table", { id: "table1", class: "table1" },
    el("caption", { text: CAPTION }), head, body)), el("p", { id: "table1-plan-note", class: "note" }));
  if (fetchPlan && stats.comparisons.length) fillPlans(container, stats, fetchPlan);
}
