// Plotly charts: success rate per world with its Wilson interval (error bars), and training curves
// (the paper's Fig. 4: reward and success per episode) from agent run directories.

import { el, replaceChildren } from "./dom.js";
import { algorithmOrder } from "./table1.js";

export const ALGORITHM_COLOURS = { dqn: "#005a9c", ddqn: "#b33c00" };
const OTHER_COLOURS = ["#00734d", "#7a3d8f", "#8a6100", "#006b85"];
const FONT = { family: "system-ui, sans-serif", size: 16, color: "#1a1a1a" };
const CONFIG = { responsive: true, displaylogo: false };

/** Show a message instead of a chart (purging the chart first: Plotly keeps state on its div). */
function message(P, container, text) {
  P.purge(container);
  replaceChildren(container, el("p", { class: "empty", text }));
}

/** Drop a message left from before; never clear a live plot's DOM (Plotly would then draw nothing). */
function prepare(container) {
  for (const p of container.querySelectorAll(":scope > p")) p.remove();
}

function plotly(container) {
  if (window.Plotly) return window.Plotly;
  const text = "Charts need /vendor/plotly.min.js (the plotly Python package).";
  replaceChildren(container, el("p", { class: "error", text }));
  return null;
}

export function colourOf(algorithm, index = 0) {
  return ALGORITHM_COLOURS[algorithm] || OTHER_COLOURS[index % OTHER_COLOURS.length];
}

function layout(extra) {
  return { font: FONT, paper_bgcolor: "#ffffff", plot_bgcolor: "#ffffff", margin: { l: 70, r: 20, t: 30, b: 60 },
    legend: { orientation: "h", y: 1.12 }, ...extra };
}

export function renderSuccessChart(container, stats) {
  const P = plotly(container);
  if (!P) return;
  if (!stats.rows.length) return message(P, container, "No finished trials in this scope yet.");
  const traces = algorithmOrder(stats.rows).map((algorithm, i) => {
    const rows = stats.rows.filter((r) => r.algorithm === algorithm && r.success_rate !== null);
    return {
      type: "bar", name: algorithm.toUpperCase(), x: rows.map((r) => r.world), y: rows.map((r) => 100 * r.success_rate),
      marker: { color: colourOf(algorithm, i) },
      error_y: { type: "data", symmetric: false, color: "#1a1a1a", thickness: 2, width: 8,
        array: rows.map((r) => 100 * (r.success_ci95[1] - r.success_rate)),
        arrayminus: rows.map((r) => 100 * (r.success_rate - r.success_ci95[0])) },
      customdata: rows.map((r) => [r.successes, r.trials]),
      hovertemplate: `%{x}: %{y:.1f} % (%{customdata[0]} of %{customdata[1]})<extra>${algorithm.toUpperCase()}</extra>`,
    };
  });
  prepare(container);
  P.react(container, traces, layout({ barmode: "group", yaxis: { title: { text: "success rate (%)" }, range: [0, 105] },
    xaxis: { title: { text: "world" } } }), CONFIG);
}

const OUTCOME_SYMBOLS = { success: "circle", collision: "x", timeout: "triangle-up" };

/** Episode time of each counted trial against the battery voltage it started at (marker: outcome), and per
 * algorithm the success rate of each 0.2 V bin (right axis). */
export function renderBatteryChart(container, data) {
  const P = plotly(container);
  if (!P) return;
  if (!data.points.length) {
    const none = data.without_battery ? ` (${data.without_battery} without a battery reading)` : "";
    return message(P, container, `No finished trial with a battery reading in this scope yet${none}.`);
  }
  const algorithms = [...new Set(data.points.map((p) => p.algorithm))].sort();
  const traces = algorithms.flatMap((algorithm, i) => {
    const colour = colourOf(algorithm, i);
    const points = data.points.filter((p) => p.algorithm === algorithm);
    const bins = data.bins.filter((b) => b.algorithm === algorithm);
    return [
      { type: "scatter", mode: "markers", name: `${algorithm.toUpperCase()} trials`, x: points.map((p) => p.battery_start),
        y: points.map((p) => p.episode_time), marker: { color: colour, size: 10,
          symbol: points.map((p) => OUTCOME_SYMBOLS[p.outcome] || "circle") },
        customdata: points.map((p) => [p.trial_id, p.outcome]),
        hovertemplate: "trial #%{customdata[0]} (%{customdata[1]}): %{x:.2f} V, %{y:.1f} s<extra></extra>" },
      { type: "scatter", mode: "lines+markers", name: `${algorithm.toUpperCase()} success rate`, yaxis: "y2",
        x: bins.map((b) => (b.low + b.high) / 2), y: bins.map((b) => 100 * b.success_rate),
        line: { color: colour, width: 3, dash: "dot" }, customdata: bins.map((b) => [b.successes, b.trials, b.low, b.high]),
        hovertemplate: "%{customdata[2]:.1f}-%{customdata[3]:.1f} V: %{y:.0f} % (%{customdata[0]} of %{customdata[1]})<extra></extra>" },
    ];
  });
  prepare(container);
  P.react(container, traces, layout({
    xaxis: { title: { text: "battery at the start (V)" } },
    yaxis: { title: { text: "episode time (s)" }, rangemode: "tozero" },
    yaxis2: { title: { text: "success rate (%)" }, overlaying: "y", side: "right", range: [0, 105] },
    margin: { l: 70, r: 70, t: 30, b: 60 },
  }), CONFIG);
}

/** Mean over the last ``window`` values at each point (shorter at the start). */
export function rollingMean(values, span) {
  const out = [];
  let sum = 0;
  values.forEach((v, i) => {
    sum += v;
    if (i >= span) sum -= values[i - span];
    out.push(sum / Math.min(i + 1, span));
  });
  return out;
}

const DASHES = ["solid", "dot", "dash", "dashdot"];

export function renderTrainingChart(container, runs, span = 100) {
  const P = plotly(container);
  if (!P) return;
  if (!runs.length) return message(P, container, "Pick one or more training runs.");
  const perAlgorithm = new Map(); // runs of one algorithm share its colour and differ in dash
  const traces = runs.flatMap((data, i) => {
    const colour = colourOf(data.run.algorithm, i);
    const k = perAlgorithm.get(data.run.algorithm) || 0;
    perAlgorithm.set(data.run.algorithm, k + 1);
    const line = { color: colour, width: 3, dash: DASHES[k % DASHES.length] };
    const name = data.run.name;
    const success = data.outcome.map((o) => (o === "success" ? 100 : 0));
    return [
      { x: data.episode, y: data.reward, name: `${name} reward`, mode: "lines", line: { color: colour, width: 1 },
        opacity: 0.15, showlegend: false, hoverinfo: "skip" },
      { x: data.episode, y: rollingMean(data.reward, span), name, mode: "lines", line, legendgroup: name },
      { x: data.episode, y: rollingMean(success, span), name: `${name} success`, mode: "lines", line,
        xaxis: "x2", yaxis: "y2", legendgroup: name, showlegend: false },
    ];
  });
  prepare(container);
  P.react(container, traces, layout({
    grid: { rows: 2, columns: 1, pattern: "independent", roworder: "top to bottom" },
    yaxis: { title: { text: "reward" } },
    yaxis2: { title: { text: "success %" }, range: [0, 100] },
    xaxis2: { title: { text: "episode" }, matches: "x" }, height: 560,
  }), CONFIG);
}
