"""Table I has one definition (domain.stats): `arena evaluate`, the service's /api/stats and the text they
print agree, with the sample standard deviation everywhere."""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from domain.json_safe import finite
from domain.stats import TableRow, TrialResult, format_row, format_table, mean_std
from evaluation import stats
from evaluation.models import Outcome
from evaluation.schemas import Point, Pose, TrialOut

T0 = datetime(2025, 5, 1, tzinfo=UTC)


def test_sample_std_and_none_under_two_values():
    assert mean_std([]) == (None, None)
    assert mean_std([4.0]) == (4.0, None)
    mean, std = mean_std([30.0, 32.0, 34.0, 36.0])
    assert mean == 33.0 and std == pytest.approx(math.sqrt(20 / 3))  # ddof=1, not sqrt(5)


def test_row_counts_outcomes_and_keeps_other_outcomes_out():
    trials = [TrialResult("success", 10.0, 2.0, 1.0), TrialResult("success", 14.0, 4.0, 2.0),
              TrialResult("collision", 3.0, 1.0, 1.0), TrialResult("timeout", 100.0, 9.0, 1.0), TrialResult("aborted")]
    row = TableRow.from_trials(trials)
    assert (row.trials, row.successes, row.collisions, row.timeouts, row.excluded) == (4, 2, 1, 1, 1)
    assert row.success_rate == 0.5 and row.episode_time_mean == 12.0 and row.path_length_mean == 3.0
    assert row.episode_time_std == pytest.approx(float(np.std([10.0, 14.0], ddof=1)))
    # over every counted trial, as the paper's released code logged episode times (the aborted one is out)
    assert row.episode_time_all_mean == pytest.approx(127 / 4)
    assert row.episode_time_all_std == pytest.approx(float(np.std([10.0, 14.0, 3.0, 100.0], ddof=1)))
    assert row.spl == pytest.approx((0.5 + 0.5) / 4)
    low, high = row.success_ci95
    assert low < 0.5 < high
    assert TableRow.from_trials([TrialResult("success", 1.0, 1.0)]).spl is None  # no shortest path: no SPL
    empty = TableRow.from_trials([])
    assert empty.success_rate is None and empty.success_ci95 is None and empty.episode_time_mean is None


def test_json_round_trip_keeps_the_field_names():
    row = TableRow.from_trials([TrialResult("success", 10.0, 2.0), TrialResult("collision")])
    data = row.to_dict()
    assert set(data) == {"trials", "successes", "success_rate", "success_ci95", "collisions", "timeouts", "excluded",
                         "episode_time_mean", "episode_time_std", "episode_time_all_mean", "episode_time_all_std",
                         "path_length_mean", "spl"}
    assert data["episode_time_std"] is None and len(data["success_ci95"]) == 2
    assert TableRow.from_dict({**data, "world": "stage1"}) == row


def test_arena_evaluate_and_the_service_compute_the_same_row():
    from agent.evaluate import Trial, summarise

    steps = [50, 60, 75]
    agent_trials = [Trial(0, "success", n, np.array([[0.0, 0.0], [0.0, 0.1 * n]])) for n in steps]
    agent_trials.append(Trial(0, "collision", 20, np.array([[0.0, 0.0], [1.0, 0.0]])))
    service_trials = [TrialOut(id=i, session_id=1, world="stage1", algorithm="dqn", goal_index=0, goal=Point(x=1, y=1),
                               repetition=i, start=Pose(x=0.0, y=0.0), started_at=T0, ended_at=T0,
                               outcome=Outcome(t.outcome), auto_outcome=None, override_reason=None,
                               episode_time=t.steps * 0.2, path_length=t.path_length, min_clearance=None,
                               n_commands=None, shortest_path=None) for i, t in enumerate(agent_trials)]
    ours = summarise(agent_trials, 0.2)
    theirs = stats.compute(service_trials).rows[0].model_dump()
    for name in ("trials", "successes", "success_rate", "collisions", "timeouts", "episode_time_mean",
                 "episode_time_std", "path_length_mean"):
        assert ours[name] == pytest.approx(theirs[name]), name
    assert ours["episode_time_std"] == pytest.approx(float(np.std([10.0, 12.0, 15.0], ddof=1)))


def test_text_rendering():
    row = TableRow.from_trials([TrialResult("success", 12.0, 2.0), TrialResult("success", 14.0, 2.5),
                                TrialResult("collision", 4.0)])
    line = format_row("stage1 DQN", row)
    assert line.split()[:3] == ["stage1", "DQN", "2/3"] and "66.7%" in line and "[21-94%]" in line
    assert "13.00 +- 1.41" in line and "2.25" in line
    assert "13.00 +- 1.41   10.00 +- 5.29" in line  # over successes, then over all trials (the collision's 4 s)
    single = format_row("x", TableRow.from_trials([TrialResult("success", 12.0, 2.0)]))
    assert "12.00 " in single and "+-" not in single  # one success: no std
    table = format_table([("a", row), ("b", TableRow())], title="T")
    lines = table.splitlines()
    assert lines[0] == "T" and "success" in lines[1] and "SPL" not in lines[1] and len(lines) == 5
    assert lines[-1].startswith("time: mean +- sample std over successful trials; time, all: over every")
    assert lines[3].split()[1:3] == ["0/0", "-"]
    with_spl = TableRow.from_trials([TrialResult("success", 12.0, 2.0, 1.0)])
    assert "SPL" in format_table([("a", with_spl)]).splitlines()[0]


def test_finite_makes_values_json_safe():
    value = {"a": math.nan, "b": [1.0, math.inf, (2.0, -math.inf)], "c": "nan", "d": 3}
    assert finite(value) == {"a": None, "b": [1.0, None, [2.0, None]], "c": "nan", "d": 3}
    assert finite(value, as_text=True) == {"a": "nan", "b": [1.0, "inf", [2.0, "-inf"]], "c": "nan", "d": 3}
