"""The dashboard's live arena in a real browser: it draws the virtual robot where it really is, follows it
as it drives, and shows it LOST (not frozen as if fine) when the tracker loses it or its poses stop. The page
is loaded through the machine's network address where it has one, as a tablet in the lab would: there even
reading needs the token, and the live stream carries it."""

from __future__ import annotations

import json
import threading
import time

import pytest
from web_stack import NS, lan_address, needs_chromium, screenshot

from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import subscribe

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect


def drawn(pg) -> dict:
    """The pose the page last drew (world metres) and where (CSS pixels on the canvas)."""
    data = pg.eval_on_selector(f'#robot-list li[data-ns="{NS}"]', "e => ({...e.dataset})")
    return {k: float(v) if k in ("px", "py", "x", "y", "yaw") else v for k, v in data.items()}


def test_live_map_follows_the_driven_robot_and_shows_it_lost_when_it_goes(zenoh_ports, tmp_path, stack, page):
    robot = stack.robot()
    lan = lan_address()
    service = stack.service(tmp_path / "data", "--sim", "--pose", "odom", "--robot", NS, host=lan or "127.0.0.1")
    session = open_session()
    latest = {}
    lock = threading.Lock()

    def on_odom(_key, odom):
        with lock:
            latest["x"], latest["y"] = odom.x, odom.y

    sub = subscribe(session, keys.odom(NS), codecs.decode_odom, on_odom)
    cmd = session.declare_publisher(keys.cmd_vel(NS))
    try:
        page.goto(service.url)
        item = page.locator(f'#robot-list li[data-ns="{NS}"]')
        if lan:
            expect(page.locator("#trial-message")).to_contain_text("API token")
            expect(page.locator("#robot-list li")).to_have_count(0)
            page.fill("#token", service.token)
            page.click("#credentials button[type=submit]")
        expect(item).to_have_attribute("data-state", "ok", timeout=20_000)
        expect(page.locator("#arena-canvas")).to_have_attribute("data-world", "stage1")
        start = drawn(page)
        assert start["x"] == pytest.approx(0.0, abs=0.02) and start["y"] == pytest.approx(0.0, abs=0.02)

        columns = []
        until = time.monotonic() + 2.5
        while time.monotonic() < until:  # forward along +x (the spawn heading), sampling the drawing meanwhile
            cmd.put(codecs.encode_twist(0.15, 0.0))
            columns.append(drawn(page)["px"])
            time.sleep(0.05)
        screenshot(page, "#live", "live")
        time.sleep(1.0)  # the robot halts 0.5 s after the last command; the page catches up
        end = drawn(page)
        with lock:
            truth = dict(latest)
        assert end["state"] == "ok"
        assert end["x"] == pytest.approx(truth["x"], abs=0.03) and end["y"] == pytest.approx(truth["y"], abs=0.03)
        assert truth["x"] > 0.2, f"the robot should have driven ~0.35 m along +x, odom says {truth}"
        assert end["px"] - start["px"] > 20, "x grows to the right on the map"
        assert abs(end["py"] - start["py"]) < 3, "driving along x must not move the drawing up or down"
        assert all(b >= a - 0.5 for a, b in zip(columns, columns[1:])), f"the drawing jumped back: {columns}"
        assert len(set(columns)) > 5, "the drawn position should move smoothly, not in one jump"

        tracker = session.declare_publisher(keys.tracker_status(NS))
        tracker.put(json.dumps({"state": "lost"}))  # poses keep coming, but the tracker says it lost the robot
        expect(item).to_have_attribute("data-state", "lost", timeout=10_000)
        expect(item).to_contain_text("the tracker lost it")
        tracker.put(json.dumps({"state": "tracking"}))
        expect(item).to_have_attribute("data-state", "ok", timeout=10_000)

        robot.stop()  # no more poses at all
        expect(item).to_have_attribute("data-state", "lost", timeout=10_000)
        expect(item).to_contain_text("no pose")
        expect(item).to_contain_text("LOST")
        screenshot(page, "#live", "live-lost")
    finally:
        sub.undeclare()
        session.close()
