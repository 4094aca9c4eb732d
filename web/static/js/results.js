// The results view: Table I, the success-rate chart, trajectories on the map and training curves, for
// one session or across sessions, plus each trial's downloads (CSV, JSON, MCAP).

import { credentials, download, get, query } from "./api.js";
import { renderBatteryChart, renderSuccessChart, renderTrainingChart } from "./charts.js";
import { $, el, num, outcomeBadge, replaceChildren, say, sessionLabel, trialTime } from "./dom.js";
import { renderTable1 } from "./table1.js";
import { renderTrajectories } from "./trajectories.js";

/** A link that works as a plain link and, when a token is set, downloads with it (for remote tablets). */
function downloadLink(href, filename, text) {
  return el("a", { href, download: filename, class: "download", text, onclick: (event) => {
    if (!credentials.token) return;
    event.preventDefault();
    download(href, filename).catch((err) => say($("#results-message"), err.message, "error"));
  } });
}

export class ResultsView {
  constructor() {
    this.scope = $("#results-scope");
    this.message = $("#results-message");
    this.runs = $("#training-runs");
    this.scope.addEventListener("change", () => this.refresh());
    $("#refresh-results").addEventListener("click", () => this.refresh());
    this.runs.addEventListener("change", () => this.renderTraining());
  }

  setSessions(sessions) {
    this.sessions = new Map(sessions.map((s) => [s.id, s]));
    const signature = sessions.map((s) => `${s.id} ${s.name}`).join("\n");
    if (signature === this.signature) return; // rebuilding would close an open dropdown
    this.signature = signature;
    const keep = this.scope.value;
    replaceChildren(this.scope, el("option", { value: "", text: "All sessions" }),
      sessions.map((s) => el("option", { value: s.id, text: sessionLabel(s) })));
    this.scope.value = [...this.scope.options].some((o) => o.value === keep) ? keep : "";
  }

  /** Reload everything in scope; calls that come while one runs are folded into one more run after it. */
  async refresh() {
    if (this.busy) {
      this.again = true;
      return this.busy;
    }
    this.busy = this.load();
    try {
      await this.busy;
    } finally {
      this.busy = null;
    }
    if (this.again) {
      this.again = false;
      await this.refresh();
    }
  }

  async load() {
    const sessionId = this.scope.value;
    const q = query({ session_id: sessionId });
    try {
      const [stats, trials, battery] = await Promise.all([get(`/api/stats${q}`), get(`/api/trials${q}`),
        get(`/api/stats/battery${q}`)]);
      renderTable1($("#table1-container"), stats, (p1, p2) => get(`/api/stats/plan${query({ p1, p2 })}`));
      renderSuccessChart($("#success-chart"), stats);
      renderBatteryChart($("#battery-chart"), battery);
      this.renderExports(q);
      this.renderTrials(trials);
      await renderTrajectories($("#trajectory-maps"), trials);
      say(this.message, `Updated ${new Date().toLocaleTimeString()}`, "ok");
    } catch (err) {
      say(this.message, `Could not load results: ${err.message}`, "error");
    }
  }

  renderExports(q) {
    replaceChildren($("#table-exports"), "Table I as ",
      downloadLink(`/api/stats/table.csv${q}`, "table1.csv", "CSV"), ", ",
      downloadLink(`/api/stats/table.tex${q}`, "table1.tex", "LaTeX"), ", ",
      downloadLink(`/api/stats/table.html${q}`, "table1.html", "HTML"), "; all trials as ",
      downloadLink(`/api/export/trials.csv${q}`, "trials.csv", "CSV"), ", ",
      downloadLink(`/api/export/trials.json${q}`, "trials.json", "JSON"), ".");
  }

  renderTrials(trials) {
    const body = $("#results-trials tbody");
    replaceChildren(body, trials.slice().reverse().map((t) => {
      const session = this.sessions?.get(t.session_id);
      return el("tr", { dataset: { trialId: t.id } },
        el("td", { text: `#${t.id}` }), el("td", { text: session ? session.name : `#${t.session_id}` }),
        el("td", { text: t.algorithm.toUpperCase() }), el("td", { text: `G${t.goal_index} · ${t.repetition + 1}` }),
        el("td", {}, outcomeBadge(t)),
        el("td", { text: trialTime(t) }), el("td", { text: num(t.path_length) }),
        el("td", { class: "downloads" },
          downloadLink(`/api/trials/${t.id}/trajectory.csv`, `trial-${t.id}.csv`, "CSV"),
          downloadLink(`/api/trials/${t.id}/export.json`, `trial-${t.id}.json`, "JSON"),
          downloadLink(`/api/trials/${t.id}/export.mcap`, `trial-${t.id}.mcap`, "MCAP")));
    }));
  }

  async loadRuns() {
    try {
      const runs = await get("/api/runs");
      const none = "No training runs found (the service reads ARENA_RUNS_DIR, default ./runs).";
      replaceChildren(this.runs, runs.length ? [] : el("p", { class: "empty", text: none }),
        runs.map((r, i) => el("label", { class: "check" },
          el("input", { type: "checkbox", value: r.name, checked: i < 4 }),
          ` ${r.name} (${(r.algorithm || "?").toUpperCase()}, ${r.world || "?"}, ${r.episodes_done} episodes)`)));
      await this.renderTraining();
    } catch (err) {
      say(this.message, `Could not list training runs: ${err.message}`, "error");
    }
  }

  async renderTraining() {
    const names = [...this.runs.querySelectorAll("input:checked")].map((i) => i.value);
    try {
      const url = (name) => `/api/runs/${name.split("/").map(encodeURIComponent).join("/")}/episodes`;
      const runs = await Promise.all(names.map((n) => get(url(n))));
      renderTrainingChart($("#training-chart"), runs);
    } catch (err) {
      say(this.message, `Could not load training curves: ${err.message}`, "error");
    }
  }
}
