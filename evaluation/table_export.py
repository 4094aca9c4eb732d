"""Table I of the service's statistics (per world x algorithm, :mod:`evaluation.stats`) exported as CSV, HTML
and LaTeX (booktabs), ready to paste into a paper.

CSV carries the raw numbers; HTML and LaTeX carry formatted cells and a caption stating the definitions.
User text (world and algorithm names) is escaped for HTML and LaTeX, and made inert for spreadsheets in CSV
(:func:`evaluation.exports.inert`).
"""

from __future__ import annotations

import csv
import html
import io

from evaluation.exports import inert
from evaluation.stats import Stats, StatsRow

CSV_COLUMNS = ["world", "algorithm", "trials", "successes", "success_rate", "success_ci95_low", "success_ci95_high",
               "episode_time_mean", "episode_time_std", "spl", "path_length_mean", "collisions", "timeouts", "excluded",
               "episode_time_all_mean", "episode_time_all_std", "models"]  # new columns go last: readers index the old ones
HEADERS = ["World", "Algorithm", "Trials", "Successes", "Success rate % (95 % CI)", "Episode time (s)",
           "Episode time, all (s)", "SPL", "Path length (m)", "Collisions", "Timeouts"]
CAPTION = ("Navigation trials per world and algorithm. Success rate with Wilson 95 % interval; episode time: mean "
           "± sample standard deviation (ddof = 1) over successful trials, and (all) over every counted trial, "
           "collisions and timeouts included; SPL: success weighted by path length "
           "(shortest path = straight line start-goal unless given); path length: mean over successful trials; "
           "aborted and interrupted trials excluded.")
_LATEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
          "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "<": r"\textless{}", ">": r"\textgreater{}"}


def latex_escape(text: str) -> str:
    return "".join(_LATEX.get(c, c) for c in text)


def to_csv(stats: Stats) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in stats.rows:
        writer.writerow(["" if v is None else inert(v) for v in (
            r.world, r.algorithm, r.trials, r.successes, r.success_rate, *(r.success_ci95 or (None, None)),
            r.episode_time_mean,
            r.episode_time_std, r.spl, r.path_length_mean, r.collisions, r.timeouts, r.excluded,
            r.episode_time_all_mean, r.episode_time_all_std, " ".join(r.models))])
    return out.getvalue()


def _num(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _cells(r: StatsRow) -> list[str]:
    """Formatted cells with ± and – (LaTeX output converts them)."""
    rate = ("–" if r.success_rate is None
            else f"{100 * r.success_rate:.1f} ({100 * r.success_ci95[0]:.1f}–{100 * r.success_ci95[1]:.1f})")
    time = _num(r.episode_time_mean, 1) + ("" if r.episode_time_std is None else f" ± {r.episode_time_std:.1f}")
    time_all = (_num(r.episode_time_all_mean, 1)
                + ("" if r.episode_time_all_std is None else f" ± {r.episode_time_all_std:.1f}"))
    return [r.world, r.algorithm.upper(), str(r.trials), str(r.successes), rate, time, time_all, _num(r.spl, 2),
            _num(r.path_length_mean, 2), str(r.collisions), str(r.timeouts)]


def _fisher_note(stats: Stats, esc, p: str) -> str:
    if not stats.comparisons:
        return ""
    first = stats.comparisons[0]
    parts = "; ".join(f"{esc(c.world)}: {p} = {c.p_value:.3g}" for c in stats.comparisons)
    return f" Fisher's exact test, {esc(first.a.upper())} vs {esc(first.b.upper())}: {parts}."


def _caption(protocol: str | None) -> str:
    """The caption, led by the evaluation protocol where the caller knows it (e.g. ``arena reproduce``)."""
    return CAPTION if not protocol else f"{protocol.rstrip('.')}. {CAPTION}"


def to_html(stats: Stats, protocol: str | None = None) -> str:
    e = html.escape
    caption = e(_caption(protocol)) + _fisher_note(stats, e, "<i>p</i>")
    lines = ['<table class="arena-table1">', f"  <caption>{caption}</caption>",
             "  <thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in HEADERS) + "</tr></thead>", "  <tbody>"]
    for r in stats.rows:
        lines.append("    <tr>" + "".join(f"<td>{e(c)}</td>" for c in _cells(r)) + "</tr>")
    lines += ["  </tbody>", "</table>"]
    return "\n".join(lines) + "\n"


def _latex_text(text: str) -> str:
    return latex_escape(text).replace("±", r"$\pm$").replace(r" \%", r"\,\%").replace("–", "--")


def to_latex(stats: Stats, protocol: str | None = None) -> str:
    caption = _latex_text(_caption(protocol)) + _fisher_note(stats, _latex_text, "$p$")
    lines = [r"% requires \usepackage{booktabs}", r"\begin{table}[t]", r"\centering", rf"\caption{{{caption}}}",
             r"\label{tab:arena-trials}", r"\begin{tabular}{ll" + "r" * (len(HEADERS) - 2) + "}", r"\toprule",
             " & ".join(_latex_text(h) for h in HEADERS) + r" \\", r"\midrule"]
    lines += [" & ".join(_latex_text(c) for c in _cells(r)) + r" \\" for r in stats.rows]
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"
