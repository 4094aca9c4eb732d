"""Table I from trial outcomes: the one definition `arena evaluate`, `arena reproduce`, `arena demo` and the
evaluation service's statistics share, and its one text rendering.

Definitions:

- Trials counted: outcome success, collision or timeout; any other outcome (the service's aborted and
  interrupted trials) is counted as ``excluded`` and nowhere else.
- Success rate over the counted trials, with a Wilson score 95 % interval
  (``scipy.stats.binomtest(...).proportion_ci``).
- Episode time: mean and *sample* standard deviation (ddof=1) over successful trials, as in the paper's
  Table I; the std is None with fewer than two successful trials, the mean with none.
- Episode time over all counted trials (``episode_time_all_mean`` / ``_std``, sample std): the paper's
  released code logged a time for every episode, collisions and timeouts included; both columns are named
  so a table says which definition it shows.
- Path length: mean over successful trials.
- SPL (Anderson et al. 2018, "On evaluation of embodied navigation agents"): mean over counted trials of
  S_i * l_i / max(p_i, l_i), l_i the trial's shortest path, p_i its driven path length; None when a
  successful trial lacks either.

Pure (numpy, and scipy for the interval, imported when first needed): no torch, no database, so every part
can import it. :class:`TableRow`'s field names are the JSON names the service's ``/api/stats`` and
``arena evaluate --json`` emit.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from domain.json_safe import finite
from domain.task import Outcome

COUNTED = (Outcome.success, Outcome.collision, Outcome.timeout)  # outcomes of a valid trial


@dataclass(frozen=True)
class TrialResult:
    """One finished trial as Table I sees it: its :class:`domain.task.Outcome` (or the same word), times in
    seconds, lengths in metres, None where unknown; ``shortest_path`` is SPL's l_i (None: no SPL)."""

    outcome: str
    episode_time: float | None = None
    path_length: float | None = None
    shortest_path: float | None = None


def mean_std(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Mean and sample standard deviation (ddof=1): ``(None, None)`` for no values, ``(mean, None)`` for one."""
    if len(values) == 0:
        return None, None
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else None


def wilson_interval(successes: int, trials: int) -> tuple[float, float] | None:
    """The Wilson score 95 % interval of a success rate; None without trials."""
    if trials == 0:
        return None
    from scipy.stats import binomtest

    ci = binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def spl(trials: Sequence[TrialResult]) -> float | None:
    """Success weighted by path length over counted trials; None without trials, or when a successful one
    has no path length or no shortest path."""
    terms = []
    for t in trials:
        if t.outcome != Outcome.success:
            terms.append(0.0)
            continue
        if t.path_length is None or t.shortest_path is None:
            return None
        best = t.shortest_path
        terms.append(best / max(t.path_length, best) if best > 0 else 1.0)
    return float(np.mean(terms)) if terms else None


@dataclass(frozen=True)
class TableRow:
    """One Table-I row. Counts and the figures over successful trials are stored; the success rate and
    its interval follow from the counts. A new figure (e.g. times over all trials) is a new field here and
    a line in :meth:`from_trials`."""

    trials: int = 0  # counted: success, collision, timeout
    successes: int = 0
    collisions: int = 0
    timeouts: int = 0
    excluded: int = 0  # finished trials with any other outcome (aborted, interrupted)
    episode_time_mean: float | None = None  # s, over successful trials
    episode_time_std: float | None = None  # s, sample std (ddof=1) over successful trials
    episode_time_all_mean: float | None = None  # s, over every counted trial (collisions, timeouts included)
    episode_time_all_std: float | None = None  # s, sample std over every counted trial
    path_length_mean: float | None = None  # m, over successful trials
    spl: float | None = None

    @classmethod
    def from_trials(cls, trials: Iterable[TrialResult]) -> TableRow:
        every = list(trials)
        counted = [t for t in every if t.outcome in COUNTED]
        ok = [t for t in counted if t.outcome == Outcome.success]
        time_mean, time_std = mean_std([t.episode_time for t in ok if t.episode_time is not None])
        all_mean, all_std = mean_std([t.episode_time for t in counted if t.episode_time is not None])
        path_mean, _ = mean_std([t.path_length for t in ok if t.path_length is not None])
        return cls(trials=len(counted), successes=len(ok), collisions=sum(t.outcome == Outcome.collision for t in counted),
                   timeouts=sum(t.outcome == Outcome.timeout for t in counted), excluded=len(every) - len(counted),
                   episode_time_mean=time_mean, episode_time_std=time_std, episode_time_all_mean=all_mean,
                   episode_time_all_std=all_std, path_length_mean=path_mean,
                   spl=spl(counted))

    @classmethod
    def from_dict(cls, data: Mapping) -> TableRow:
        """A row back from its JSON (``to_dict``, ``/api/stats``, ``arena evaluate --json``); other keys are
        ignored, missing ones take their defaults."""
        return cls(**{f.name: data[f.name] for f in fields(cls) if data.get(f.name) is not None})

    @property
    def success_rate(self) -> float | None:
        return self.successes / self.trials if self.trials else None

    @property
    def success_ci95(self) -> tuple[float, float] | None:
        return wilson_interval(self.successes, self.trials)

    def to_dict(self) -> dict:
        """Every figure under its JSON name (``success_ci95`` as ``[low, high]``); non-finite numbers as None."""
        ci = self.success_ci95
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        return finite({**data, "success_rate": self.success_rate, "success_ci95": list(ci) if ci else None})


# --- the text rendering -------------------------------------------------------------------------------
_HEAD = (f"{'success':>9s} {'rate':>6s} {'95 % CI':>10s} {'time (s)':>15s} {'time, all (s)':>15s} {'path (m)':>8s} "
         f"{'collisions':>10s} {'timeouts':>8s}")


def _time(mean: float | None, std: float | None) -> str:
    return "-" if mean is None else f"{mean:.2f}" + ("" if std is None else f" +- {std:.2f}")


def _cells(row: TableRow) -> str:
    rate, ci = row.success_rate, row.success_ci95
    time = _time(row.episode_time_mean, row.episode_time_std)
    time_all = _time(row.episode_time_all_mean, row.episode_time_all_std)
    path = "-" if row.path_length_mean is None else f"{row.path_length_mean:.2f}"
    return (f"{f'{row.successes}/{row.trials}':>9s} {'-' if rate is None else f'{100 * rate:.1f}%':>6s} "
            f"{'-' if ci is None else f'[{100 * ci[0]:.0f}-{100 * ci[1]:.0f}%]':>10s} {time:>15s} {time_all:>15s} "
            f"{path:>8s} {row.collisions:>10d} {row.timeouts:>8d}")


def format_row(label: str, row: TableRow, width: int = 18, spl: bool = False) -> str:
    """One Table-I line: label, successes/counted trials, success rate with its Wilson 95 % interval,
    episode time mean +- sample std over successes and over every counted trial ("time, all"), mean path
    length, collisions, timeouts (and SPL with ``spl``)."""
    line = f"{label:{width}s} {_cells(row)}"
    if spl:
        line += f" {'-' if row.spl is None else f'{row.spl:.2f}':>5s}"
    return line


def format_header(label: str = "", width: int = 18, spl: bool = False) -> str:
    """The column heads above :func:`format_row` lines of the same ``width`` and ``spl``."""
    return f"{label:{width}s} {_HEAD}" + (f" {'SPL':>5s}" if spl else "")


TIME_NOTE = ("time: mean +- sample std over successful trials; time, all: over every counted trial "
             "(collisions and timeouts included)")


def format_table(rows: Sequence[tuple[str, TableRow]], title: str = "", label: str = "") -> str:
    """``title`` (if any), the column heads, one line per ``(label, row)`` and the episode-time definitions;
    the SPL column only where some row has an SPL."""
    width = max([18, *(len(name) for name, _ in rows)])
    with_spl = any(r.spl is not None for _, r in rows)
    lines = [title] if title else []
    lines.append(format_header(label, width, with_spl))
    lines += [format_row(name, r, width, with_spl) for name, r in rows]
    lines.append(TIME_NOTE)
    return "\n".join(lines)
