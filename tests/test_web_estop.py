"""The emergency stop in a real browser: the STOP button stays in view on every view of the dashboard, it and
the Escape key stop the robot (the trial aborted, the session paused, shown with a Resume button), without a
token it says loudly that it failed, and Resume lets trials start again."""

from __future__ import annotations

import pytest
from web_stack import NS, needs_chromium, screenshot

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect


def _session(service, name: str) -> dict:
    created = service.api.post("/api/sessions", json={"name": name, "world": "stage1", "algorithm": "dqn",
                                                      "robot_namespace": NS, "goals": [{"x": -1.5, "y": 1.5}],
                                                      "trials_per_goal": 2})
    assert created.status_code == 201, created.text
    return created.json()


def _running_trial(service, session_id: int) -> dict:
    started = service.api.post(f"/api/sessions/{session_id}/trials", json={})
    assert started.status_code == 201, started.text
    return started.json()


def test_stop_button_and_escape_on_every_view_abort_the_trial_and_pause_until_resumed(zenoh_ports, tmp_path, stack,
                                                                                        page):
    stack.robot()
    stack.agent()
    service = stack.service(tmp_path / "data", "--sim", "--pose", "odom", "--robot", NS)
    session = _session(service, "stop me")
    page.goto(service.url)
    expect(page.locator(f'#robot-list li[data-ns="{NS}"]')).to_contain_text("agent up", timeout=20_000)
    expect(page.locator(f'#robot-list li[data-ns="{NS}"]')).to_have_attribute("data-battery-level", "ok")

    page.click("#estop")  # no token yet: refused, and it says so where the operator looks
    expect(page.locator("#estop-state")).to_contain_text("STOP FAILED")
    expect(page.locator("#estop-state")).to_contain_text("API token")
    page.fill("#operator", "web tester")
    page.fill("#token", service.token)
    page.click("#credentials button[type=submit]")

    trial = _running_trial(service, session["id"])
    expect(page.locator("#now-outcome")).to_have_text("running", timeout=10_000)
    page.locator("#estop").click()
    expect(page.locator("#estop-state")).to_contain_text(f"STOPPED: {NS}")
    expect(page.locator("#estop-state")).to_contain_text(f"trial #{trial['id']} aborted")
    stopped = service.api.get(f"/api/trials/{trial['id']}").json()
    assert stopped["outcome"] == "aborted"
    finished = [e for e in service.api.get(f"/api/trials/{trial['id']}/events").json() if e["kind"] == "trial_finished"]
    assert finished[0]["detail"]["reason"] == "emergency_stop" and finished[0]["actor"] == "web tester"
    expect(page.locator("#session-paused")).to_be_visible()
    expect(page.locator("#session-paused-text")).to_contain_text("after an emergency stop (by web tester")
    expect(page.locator("#start-trial")).to_be_disabled()
    screenshot(page, "#trial", "trial-estop")

    page.click("#resume-session")
    expect(page.locator("#session-paused")).to_be_hidden()
    assert service.api.get(f"/api/sessions/{session['id']}").json()["paused"] is None

    for view in ("live", "trial", "results"):  # the header, and the button with it, stays on screen
        page.goto(f"{service.url}/#{view}")
        page.locator(f"#{view}").scroll_into_view_if_needed()
        page.mouse.wheel(0, 2000)
        expect(page.locator("#estop")).to_be_in_viewport()
        trial = _running_trial(service, session["id"])
        page.keyboard.press("Escape")
        expect(page.locator("#estop-state")).to_contain_text(f"trial #{trial['id']} aborted")
        assert service.api.get(f"/api/trials/{trial['id']}").json()["outcome"] == "aborted"
        events = service.api.get(f"/api/trials/{trial['id']}/events").json()
        assert any(e["kind"] == "trial_finished" and e["detail"].get("note") == "Escape key on the dashboard"
                   for e in events)
        resumed = service.api.post(f"/api/sessions/{session['id']}/resume", json={"operator": "web tester"})
        assert resumed.status_code == 200, resumed.text
