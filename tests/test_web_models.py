"""A session of two models made and run from the dashboard in a real browser: the form names both and a
seeded random order, the trial panel and the robot list show which model drives the running trial (as the
agent's own status says), each trial's row names its model and Table I heads each algorithm with its model."""

from __future__ import annotations

import pytest
from web_stack import NS, needs_chromium, screenshot

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect
MODELS = ("dqn_general", "ddqn_general")
LABELS = {"dqn_general": "dqn_general (DQN)", "ddqn_general": "ddqn_general (DDQN)"}


def test_the_dashboard_runs_a_two_model_session_and_shows_the_model_of_the_current_trial(zenoh_ports, tmp_path,
                                                                                        stack, page):
    stack.robot()
    stack.agent(*MODELS)
    service = stack.service(tmp_path / "data", "--sim", "--pose", "odom", "--trial-timeout", "30", "--robot", NS)
    page.goto(service.url)
    page.fill("#operator", "web tester")
    page.fill("#token", service.token)
    page.click("#credentials button[type=submit]")
    robot = page.locator(f'#robot-list li[data-ns="{NS}"]')
    expect(robot).to_contain_text("agent up (dqn_general)", timeout=20_000)  # the agent's first model

    page.click("#new-session summary")
    form = page.locator("#session-form")
    form.locator("[name=name]").fill("both models")
    form.locator("[name=world]").select_option("stage1")
    form.locator("[name=robot_namespace]").fill(NS)
    form.locator("[name=goals]").fill("1.0, 0.0")
    form.locator("[name=trials_per_goal]").fill("2")
    form.locator("[name=models]").fill("dqn dqn_general\nddqn ddqn_general")
    form.locator("[name=order]").select_option("random")
    form.locator("[name=order_seed]").fill("5")
    form.locator("button[type=submit]").click()
    expect(page.locator("#session-form-message")).to_contain_text("Created session")
    session = service.api.get("/api/sessions").json()[0]
    plan = session["plan"]
    assert (plan["order"], plan["order_seed"], session["algorithm"]) == ("random", 5, "dqn+ddqn")
    order = [plan["models"][m]["model_id"] for m in plan["assignment"][0]]
    assert sorted(order) == sorted(MODELS)
    expect(page.locator("#session-info")).to_contain_text("dqn_general (DQN), ddqn_general (DDQN) · order: "
                                                          "seeded random, seed 5")
    expect(page.locator("#now-model-label")).to_have_text("Next model")
    expect(page.locator("#now-model")).to_have_text(LABELS[order[0]])

    page.click("#start-trial")
    expect(page.locator("#confirm-text")).to_contain_text(f"model {LABELS[order[0]]}")
    page.click("#confirm-ok")
    for trial_id, model in enumerate(order, start=1):  # the service runs the second trial by itself
        expect(page.locator("#now-trial")).to_have_text(f"#{trial_id}", timeout=30_000)
        expect(page.locator("#now-model-label")).to_have_text("Model")
        expect(page.locator("#now-model")).to_have_text(LABELS[model])
        expect(robot).to_contain_text(f"agent up ({model})")  # what the agent says drives, beside it
        assert service.api.get(f"/api/trials/{trial_id}").json()["model_id"] == model
        screenshot(page, "#trial", f"two-models-trial-{trial_id}")

    rows = page.locator("#session-trials tbody tr")
    expect(rows).to_have_count(2, timeout=10_000)
    expect(rows.locator("td.model")).to_have_text([LABELS[m] for m in reversed(order)])  # newest first
    trials = service.api.get("/api/trials").json()
    assert [(t["model_id"], t["model_hash"]) for t in trials] == [(m, f"sha256:{m}") for m in order]
    page.click('a[href="#results"]')
    page.click("#refresh-results")
    headers = page.locator("#table1 thead th.group")
    expect(headers).to_have_text(["DQN · dqn_general", "DDQN · ddqn_general"], timeout=15_000)
