"""Statistics beyond Table I (Wilson, SPL, Fisher) and the table renderings."""

from __future__ import annotations

import csv
import io
import math
from datetime import UTC, datetime

import pytest

from domain.stats import wilson_interval
from evaluation import stats, table_export
from evaluation.models import Outcome
from evaluation.schemas import Point, Pose, TrialOut

T0 = datetime(2025, 5, 1, tzinfo=UTC)


def trial(outcome: str | None, world: str = "stage2", algorithm: str = "dqn", time: float | None = 30.0,
          path: float | None = 5.0, goal=(3.0, 4.0), shortest: float | None = None, i: int = 1) -> TrialOut:
    return TrialOut(id=i, session_id=1, world=world, algorithm=algorithm, goal_index=0, goal=Point(x=goal[0], y=goal[1]),
                    repetition=0, start=Pose(x=0.0, y=0.0), started_at=T0, ended_at=T0,
                    outcome=Outcome(outcome) if outcome else None, auto_outcome=None, override_reason=None,
                    episode_time=time, path_length=path, min_clearance=None, n_commands=None, shortest_path=shortest)


def wilson_closed_form(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


@pytest.mark.parametrize("k,n", [(0, 4), (3, 4), (4, 4), (12, 16), (1, 1)])
def test_wilson_interval_matches_the_closed_form(k, n):
    assert wilson_interval(k, n) == pytest.approx(wilson_closed_form(k, n), abs=1e-9)


def test_table_one_row_counts_valid_trials_and_uses_sample_std():
    trials = [trial("success", time=t) for t in (30.0, 32.0, 34.0, 36.0)]
    trials += [trial("collision"), trial("timeout"), trial("aborted"), trial("interrupted"), trial(None)]
    (row,) = stats.compute(trials).rows
    assert (row.trials, row.successes, row.collisions, row.timeouts, row.excluded) == (6, 4, 1, 1, 2)
    assert row.success_rate == pytest.approx(4 / 6)
    assert row.episode_time_mean == pytest.approx(33.0)
    assert row.episode_time_std == pytest.approx(math.sqrt(20 / 3))  # ddof=1; ddof=0 would give sqrt(5)


def test_spl_weights_successes_by_path_efficiency():
    # straight line (0,0)->(3,4) = 5 m; paths 5, 10, 6.25, 4 (shorter than straight: capped at 1) + 2 failures
    trials = [trial("success", path=p) for p in (5.0, 10.0, 6.25, 4.0)] + [trial("collision"), trial("timeout")]
    assert stats.compute(trials).rows[0].spl == pytest.approx((1 + 0.5 + 0.8 + 1) / 6)
    given = [trial("success", path=10.0, shortest=8.0)]  # a planner's shortest path replaces the straight line
    assert stats.compute(given).rows[0].spl == pytest.approx(0.8)
    assert stats.compute([trial("success", path=None)]).rows[0].spl is None


def test_fisher_compares_dqn_and_ddqn_within_a_world():
    trials = [trial("success", algorithm="dqn")] * 3 + [trial("collision", algorithm="dqn")]
    trials += [trial("success", algorithm="ddqn")] + [trial("timeout", algorithm="ddqn")] * 3
    trials += [trial("success", world="stage3", algorithm="dqn")]  # no DDQN in stage3: no comparison
    result = stats.compute(trials)
    assert [(r.world, r.algorithm) for r in result.rows] == [("stage2", "ddqn"), ("stage2", "dqn"), ("stage3", "dqn")]
    (cmp,) = result.comparisons
    assert (cmp.world, cmp.a, cmp.b) == ("stage2", "dqn", "ddqn")
    assert (cmp.a_successes, cmp.a_failures, cmp.b_successes, cmp.b_failures) == (3, 1, 1, 3)
    assert cmp.p_value == pytest.approx(0.4857, abs=1e-4)  # Fisher's tea-tasting table
    assert cmp.odds_ratio == pytest.approx(9.0)


def test_rows_without_successes_have_no_time_and_undefined_odds_are_null():
    result = stats.compute([trial("collision", algorithm="dqn"), trial("collision", algorithm="ddqn")])
    assert result.rows[0].episode_time_mean is None and result.rows[0].episode_time_std is None
    assert result.comparisons[0].odds_ratio is None and result.comparisons[0].p_value == 1.0


def test_csv_table_carries_the_raw_numbers():
    result = stats.compute([trial("success", time=30.0), trial("success", time=34.0), trial("collision")])
    (row,) = list(csv.DictReader(io.StringIO(table_export.to_csv(result))))
    assert row["world"] == "stage2" and int(row["trials"]) == 3 and int(row["successes"]) == 2
    assert float(row["episode_time_mean"]) == pytest.approx(32.0)
    assert float(row["episode_time_all_mean"]) == pytest.approx((30.0 + 34.0 + trial("collision").episode_time) / 3)
    assert float(row["success_ci95_low"]) == pytest.approx(wilson_closed_form(2, 3)[0])
    assert row["spl"] != "" and row["path_length_mean"] == "5.0"


def test_latex_table_is_booktabs_and_escapes_user_text():
    result = stats.compute([trial("success", world="lab_arena#1", algorithm="dqn&co"),
                            trial("success", world="lab_arena#1", algorithm="dqn&co", time=34.0)])
    tex = table_export.to_latex(result, protocol="protocol: 4 trials per model & world")
    assert all(rule in tex for rule in (r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}{llrrrrrrrrr}"))
    assert r"lab\_arena\#1 & DQN\&CO & 2 & 2 & 100.0 (34.2--100.0) & 32.0 $\pm$ 2.8 & 32.0 $\pm$ 2.8" in tex
    assert r"\caption{protocol: 4 trials per model \& world. Navigation trials" in tex
    assert "lab_arena#1" not in tex and "±" not in tex


def test_html_table_escapes_user_text():
    result = stats.compute([trial("success", world="<script>alert(1)</script>")])
    page = table_export.to_html(result)
    assert "<script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert page.count("<tr>") == 2  # header + one row
