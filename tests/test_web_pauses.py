"""A trial that paused (its robot unseen for a while) shows its episode time without the pause and the paused
time beside it, in the trial panel and the results, in a real browser over a real service and database."""

from __future__ import annotations

import pytest
from web_stack import needs_chromium

from evaluation.schemas import Pose, Slot
from evaluation.store import Store

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect


def test_a_paused_trial_shows_its_paused_time_beside_its_episode_time(tmp_path, stack, page):
    service = stack.service(tmp_path / "data", "--no-runner")
    session = service.api.post("/api/sessions", json={"name": "hiccups", "world": "stage1", "algorithm": "ddqn",
                                                      "trials_per_goal": 1}).json()
    store = Store.open(f"sqlite:///{tmp_path / 'data' / 'arena.db'}")
    try:
        paused = store.create_trial(session["id"], Slot(goal_index=0, repetition=0), Pose(x=0.0, y=0.0))
        store.finish_trial(paused.id, "success", episode_time=12.3, paused_time=1.5)
        steady = store.create_trial(session["id"], Slot(goal_index=1, repetition=0), Pose(x=0.0, y=0.0))
        store.finish_trial(steady.id, "success", episode_time=9.0, paused_time=0.0)
    finally:
        store.close()
    assert service.api.get(f"/api/trials/{paused.id}").json()["paused_time"] == 1.5

    page.goto(service.url)
    page.select_option("#session-select", str(session["id"]))
    row = page.locator(f'#session-trials tbody tr[data-trial-id="{paused.id}"]')
    expect(row).to_contain_text("00:12.3 (+1.5 s paused)")
    expect(page.locator(f'#session-trials tbody tr[data-trial-id="{steady.id}"]')).not_to_contain_text("paused")
    expect(page.locator(f'#results-trials tbody tr[data-trial-id="{paused.id}"]')).to_contain_text(
        "00:12.3 (+1.5 s paused)")
