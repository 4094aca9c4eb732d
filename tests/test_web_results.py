"""The dashboard's results view in a real browser, over a real service and database: Table I with DQN and
DDQN side by side, the success-rate chart with its Wilson intervals, trajectories per goal on the map,
training curves from run directories, and user text shown as text, never as markup."""

from __future__ import annotations

import json
import math
import random

import pytest
from scipy.stats import fisher_exact
from web_stack import SCREENSHOTS, needs_chromium, screenshot

from agent.metrics import EpisodeRecord, MetricsLog
from domain.fisher_power import fisher_power
from domain.fisher_power import plan as fisher_power_plan
from domain.stats import wilson_interval
from evaluation.schemas import Pose, Sample, Slot
from evaluation.store import Store

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect
MARKUP = "<img src=x onerror=alert(1)>"
GOALS = [(-1.5, 1.5), (-1.5, -1.5), (1.5, -1.5), (1.5, 1.5)]


def record(store: Store, session_id: int, goal_index: int, repetition: int, outcome: str) -> None:
    """A trial stored as the runner would: a successful one drives straight at its goal, a failed one veers
    off half-way."""
    gx, gy = GOALS[goal_index]
    trial = store.create_trial(session_id, Slot(goal_index=goal_index, repetition=repetition), Pose(x=0.0, y=0.0))
    steps, bend = 40, 0.0 if outcome == "success" else 0.8
    path = [(0.9 * gx * f + bend * f * f * gy / 2, 0.9 * gy * f - bend * f * f * gx / 2)
            for f in (i / steps for i in range(steps + 1))]
    store.append_samples(trial.id, [Sample(1e9 + 0.2 * i, x, y, 0.0, "odom") for i, (x, y) in enumerate(path)])
    store.finish_trial(trial.id, outcome, episode_time=0.2 * steps)


def write_run(root, name: str, algo: str, episodes: int, midpoint: int) -> list[bool]:
    """A run as `arena train` leaves it (config.json, episodes.csv) whose success rises around ``midpoint``;
    returns which episodes succeeded."""
    run = root / name
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"algo": algo, "world": "stage1", "seed": 1, "preset": "fast",
                                                 "episodes": episodes}))
    rng = random.Random(name)
    successes = [rng.random() < 1 / (1 + math.exp((midpoint - e) / 30)) for e in range(episodes)]
    log = MetricsLog(run / "episodes.csv")
    for e, ok in enumerate(successes):
        reward = (200.0 if ok else -20.0) + rng.uniform(-15, 15)
        log.write(EpisodeRecord(e, reward, "success" if ok else "collision", 100, 0.1, math.nan, 100 * e, 0.1 * e))
    log.close()
    return successes


def test_results_show_table1_charts_and_trajectories_and_user_text_stays_text(tmp_path, stack, page):
    runs = tmp_path / "runs"
    dqn_ok = write_run(runs, "stage1/dqn-seed1", "dqn", 300, midpoint=170)
    ddqn_ok = write_run(runs, "stage1/ddqn-seed1", "ddqn", 300, midpoint=120)
    service = stack.service(tmp_path / "data", "--no-runner", env={"ARENA_RUNS_DIR": str(runs)})
    base = {"world": "stage1", "goals": [{"x": x, "y": y} for x, y in GOALS], "trials_per_goal": 2,
            "operator": "<b>op</b>", "notes": "<script>window.injected = 1</script>"}
    dqn = service.api.post("/api/sessions", json={**base, "name": f"DQN {MARKUP}", "algorithm": "dqn"}).json()
    ddqn = service.api.post("/api/sessions", json={**base, "name": f"DDQN {MARKUP}", "algorithm": "ddqn"}).json()
    store = Store.open(f"sqlite:///{tmp_path / 'data' / 'arena.db'}")
    try:
        for g in range(4):  # DQN: 5 of 8 reach the goal; DDQN: 7 of 8
            for r in range(2):
                record(store, dqn["id"], g, r, "success" if (g + r) % 3 else "collision")
                record(store, ddqn["id"], g, r, "timeout" if (g, r) == (2, 1) else "success")
    finally:
        store.close()

    page.goto(service.url)
    table = page.locator('#table1 tr[data-world="stage1"]')
    expect(table).to_be_visible(timeout=15_000)
    headers = page.locator("#table1 thead th.group").all_inner_texts()
    assert headers == ["DQN", "DDQN"], "DQN and DDQN side by side, in the paper's order"
    cells = table.locator("td").all_inner_texts()
    low, high = wilson_interval(5, 8)
    assert cells[0] == f"{100 * 5 / 8:.1f} ({100 * low:.1f}–{100 * high:.1f})"
    assert cells[3:6] == ["3", "0", "8"] and cells[6 + 3:6 + 6] == ["0", "1", "8"]
    # beside Table I: Fisher's p with its power at these counts, and the trials an exact test would need
    p_value = fisher_exact([[5, 3], [7, 1]])[1]
    assert cells[12] == f"{p_value:.3g} ({fisher_power(5 / 8, 7 / 8, 8):.2f})"
    plan = fisher_power_plan(0.63, 0.88)  # the observed rates, rounded as the dashboard asks
    expect(table.locator("td.plan")).to_have_text(str(plan["trials_per_algorithm"]))
    expect(page.locator("#table1-plan-note")).to_contain_text(f"power {plan['paper_power']:.2f} to tell the rates "
                                                               "observed in stage1 apart")

    bars = page.evaluate("() => document.getElementById('success-chart').data.map(t => "
                         "({name: t.name, y: t.y, plus: t.error_y.array, minus: t.error_y.arrayminus}))")
    assert [b["name"] for b in bars] == ["DQN", "DDQN"]
    assert bars[0]["y"][0] == 62.5
    assert bars[0]["plus"][0] == pytest.approx(100 * (high - 5 / 8))
    assert bars[0]["minus"][0] == pytest.approx(100 * (5 / 8 - low))

    maps = page.locator("#trajectory-maps figure")
    expect(maps).to_have_count(2)
    assert [m.get_attribute("data-algorithm") for m in maps.all()] == ["dqn", "ddqn"]
    expect(maps.first).to_contain_text("8 trials")

    page.locator("#training-runs input").first.wait_for()
    expect(page.locator("#training-runs label")).to_contain_text(["stage1/ddqn-seed1", "stage1/dqn-seed1"])
    page.wait_for_function("() => (document.getElementById('training-chart').data || []).length === 6")
    success = page.evaluate("() => document.getElementById('training-chart').data.filter(t => t.yaxis === 'y2')"
                            ".map(t => [t.name, t.y.at(-1)])")
    assert dict(success) == pytest.approx({"stage1/ddqn-seed1 success": float(sum(ddqn_ok[-100:])),
                                           "stage1/dqn-seed1 success": float(sum(dqn_ok[-100:]))})

    # user text: shown literally, nothing injected, no script ran
    page.select_option("#session-select", str(dqn["id"]))
    expect(page.locator("#session-info")).to_contain_text(f"DQN {MARKUP}")
    expect(page.locator("#session-info")).to_contain_text("<script>window.injected = 1</script>")
    expect(page.locator("#session-info")).to_contain_text("<b>op</b>")
    expect(page.locator("#results-trials tbody")).to_contain_text(f"DDQN {MARKUP}")
    assert page.locator("#session-select option", has_text=MARKUP).count() == 2
    assert page.evaluate("document.querySelectorAll('main img:not(#replay-frame), main b, main script').length") == 0
    assert page.evaluate("window.injected") is None
    screenshot(page, "#results", "results")

    for width, height in ((1024, 768), (820, 1180)):  # tablet, landscape and portrait: nothing spills sideways
        page.set_viewport_size({"width": width, "height": height})
        page.wait_for_timeout(300)
        assert page.evaluate("document.documentElement.scrollWidth") <= width
    page.screenshot(path=str(SCREENSHOTS / "tablet.png"), full_page=True)
