"""A short session run from the dashboard in a real browser: the token gates it, a dialog confirms the start,
the service drives the virtual robot (a scripted agent steering it) and the trials land in the results."""

from __future__ import annotations

import pytest
from web_stack import NS, needs_chromium, screenshot

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect
GOALS = [(0.5, 0.0), (0.0, 0.5)]


def fill_session_form(pg, name: str, goals=GOALS) -> None:
    form = pg.locator("#session-form")
    if pg.locator("#new-session").get_attribute("open") is None:  # the form folds away in a <details>
        pg.click("#new-session summary")
    form.locator("[name=name]").fill(name)
    form.locator("[name=world]").select_option("stage1")
    form.locator("[name=algorithm]").fill("dqn")
    form.locator("[name=model_id]").fill("scripted-agent")
    form.locator("[name=robot_namespace]").fill(NS)
    form.locator("[name=goals]").fill("\n".join(f"{x}, {y}" for x, y in goals))
    form.locator("[name=trials_per_goal]").fill("1")


def test_a_session_started_from_the_page_runs_and_its_trials_reach_the_results(zenoh_ports, tmp_path, stack, page):
    stack.robot("--speed", "2")
    stack.agent()
    service = stack.service(tmp_path / "data", "--sim", "--pose", "odom", "--trial-timeout", "20", "--robot", NS)
    page.goto(service.url)
    expect(page.locator(f'#robot-list li[data-ns="{NS}"]')).to_contain_text("agent up", timeout=20_000)

    fill_session_form(page, "short DQN run")
    page.locator("#session-form button[type=submit]").click()
    expect(page.locator("#session-form-message")).to_contain_text("API token")  # refused: no token yet
    assert service.api.get("/api/sessions").json() == []

    page.fill("#operator", "web tester")
    page.fill("#token", service.token)
    page.click("#credentials button[type=submit]")
    expect(page.locator("#token-state")).to_have_text("token set")
    assert page.evaluate("sessionStorage.getItem('arena.token')") == service.token
    page.locator("#session-form button[type=submit]").click()
    expect(page.locator("#session-form-message")).to_contain_text("Created session")
    expect(page.locator("#session-info")).to_contain_text("short DQN run")

    page.click("#start-trial")
    expect(page.locator("#confirm-dialog")).to_be_visible()
    expect(page.locator("#confirm-text")).to_contain_text("G0 at (0.50, 0.00) m")
    page.click("#confirm-cancel")
    assert service.api.get("/api/trials").json() == [], "cancelling the confirmation must not start a trial"

    page.click("#start-trial")
    page.click("#confirm-ok")
    rows = page.locator("#results-trials tbody tr")
    expect(rows).to_have_count(len(GOALS), timeout=45_000)
    expect(page.locator("#results-trials tbody .outcome")).to_have_text(["success"] * len(GOALS), timeout=10_000)

    trials = service.api.get("/api/trials").json()
    assert [(t["goal_index"], t["outcome"]) for t in trials] == [(0, "success"), (1, "success")]
    events = service.api.get("/api/events").json()
    assert any(e["kind"] == "trial_started" and e["actor"] == "web tester" for e in events)

    table = page.locator('#table1 tr[data-world="stage1"]')
    expect(table).to_contain_text("100.0")
    assert table.locator("td").nth(5).inner_text() == "2", "n: both trials counted for DQN"
    expect(page.locator('#trajectory-maps figure[data-algorithm="dqn"]')).to_contain_text("2 trials")
    expect(page.locator("#session-trials tbody tr")).to_have_count(len(GOALS))
    expect(page.locator("#now-outcome")).to_have_text("success")

    for t in trials:
        row = page.locator(f'#results-trials tr[data-trial-id="{t["id"]}"]')
        links = {a.inner_text(): a.get_attribute("href") for a in row.locator("a").all()}
        assert links == {"CSV": f"/api/trials/{t['id']}/trajectory.csv", "JSON": f"/api/trials/{t['id']}/export.json",
                         "MCAP": f"/api/trials/{t['id']}/export.mcap"}
        csv_text = service.api.get(links["CSV"]).text
        assert csv_text.startswith("trial_id,t,x,y,yaw,source\n") and csv_text.count("\n") > 10
        assert service.api.get(links["JSON"]).json()["trial"]["id"] == t["id"]
        assert service.api.get(links["MCAP"]).content[:8] == b"\x89MCAP0\r\n"

    screenshot(page, "#trial", "trial-done")

    # an operator corrects the first trial; the reason is required and shown beside the automatic outcome
    first_id = trials[0]["id"]
    first = page.locator(f'#session-trials tr[data-trial-id="{first_id}"]')
    first.locator("button", has_text="Override").click()
    dialog = page.locator("#override-dialog")
    dialog.locator("select[name=outcome]").select_option("collision")
    dialog.locator("button[value=ok]").click()
    expect(dialog).to_be_visible()  # no reason given: the form does not submit
    dialog.locator("textarea[name=reason]").fill("touched the wall <b>lightly</b>")
    dialog.locator("button[value=ok]").click()
    expect(first.locator(".outcome")).to_have_text("collision")
    expect(first.locator(".note")).to_have_text(" (was success: touched the wall <b>lightly</b>)")
    corrected = service.api.get(f"/api/trials/{first_id}").json()
    assert (corrected["outcome"], corrected["auto_outcome"]) == ("collision", "success")
    expect(table.locator("td").nth(3)).to_have_text("1", timeout=10_000)  # Table I counts the collision

    # a trial towards a far goal is aborted at once (no dialog stands between the operator and a stop)
    fill_session_form(page, "abort me", goals=[(-1.5, 1.5)])
    page.locator("#session-form button[type=submit]").click()
    expect(page.locator("#session-info")).to_contain_text("abort me")
    page.click("#start-trial")
    page.click("#confirm-ok")
    expect(page.locator("#now-outcome")).to_have_text("running", timeout=10_000)
    expect(page.locator("#now-distance")).to_contain_text(" m")  # live distance to the goal
    screenshot(page, "#trial", "trial")
    page.click("#abort-trial")
    expect(page.locator("#now-outcome")).to_have_text("aborted", timeout=10_000)
    aborted = service.api.get("/api/trials", params={"outcome": "aborted"}).json()
    assert len(aborted) == 1 and aborted[0]["goal"] == {"x": -1.5, "y": 1.5}
