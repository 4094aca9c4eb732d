"""The camera in the dashboard, in a real browser: the live view shows the simulator's camera frame with the
real tracker's detection drawn where the marker is, thinned for the browser, and says when the camera falls
silent; a stored trial plays back its recorded frames and its path at the scrubber's time."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest
from helpers import wait_until
from web_stack import NS, needs_chromium, screenshot

from domain.markers import aruco_dictionary

pytestmark = needs_chromium
expect = pytest.importorskip("playwright.sync_api").expect


def drawn_corners(page) -> np.ndarray | None:
    """The corners (4, 2) of NS's marker as the page last drew them on the camera frame."""
    for item in (page.get_attribute("#camera-canvas", "data-detections") or "").split():
        ns, marker_id, corners = item.split(":")
        if ns == NS and marker_id == "0":
            return np.array([float(v) for v in corners.split(",")]).reshape(4, 2)
    return None


def test_live_camera_shows_the_trackers_detection_on_the_marker_and_says_when_silent(zenoh_ports, tmp_path, stack,
                                                                                     page):
    camera_info = tmp_path / "camera.yaml"
    robot = stack.robot("--camera", "--write-camera-info", str(camera_info))
    stack.tracker(camera_info)
    service = stack.service(tmp_path / "data", "--sim", "--pose", "odom", "--robot", NS)
    page.goto(service.url)
    figure = page.locator("#camera")
    expect(figure).to_have_attribute("data-state", "live", timeout=30_000)
    wait_until(lambda: drawn_corners(page) is not None, 30, "the tracker's detection drawn on the frame")
    expect(page.locator("#camera-status")).to_contain_text("camera/image_raw/compressed")
    expect(page.locator("#camera-status")).to_contain_text("trials record 10 fps")

    # the robot stands still: the outline the page draws is where the marker is in the frame, found here apart
    frame = service.api.get("/api/live/camera")
    assert frame.status_code == 200 and frame.headers["content-type"] == "image/jpeg"
    image = cv2.imdecode(np.frombuffer(frame.content, np.uint8), cv2.IMREAD_COLOR)
    assert int(page.get_attribute("#camera-canvas", "data-width")) == image.shape[1]
    corners, ids, _ = cv2.aruco.ArucoDetector(aruco_dictionary("DICT_4X4_50")).detectMarkers(image)
    found = {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners)} if ids is not None else {}
    assert 0 in found, f"marker 0 not found in the frame (ids {sorted(found)})"
    drawn = drawn_corners(page)
    assert np.abs(drawn - found[0]).max() < 3.0, f"drawn {drawn.tolist()} vs marker at {found[0].tolist()}"

    fetched = int(page.get_attribute("#camera-canvas", "data-fetched"))
    time.sleep(3.0)
    got = int(page.get_attribute("#camera-canvas", "data-fetched")) - fetched
    assert 3 <= got <= 31, f"{got} frames in 3 s: the browser gets at most 10 a second (the camera sends 30)"
    screenshot(page, "#live", "live-camera")

    robot.stop()  # the camera goes with it
    expect(figure).to_have_attribute("data-state", "silent", timeout=10_000)
    expect(page.locator("#camera-status")).to_contain_text("Camera silent")
    screenshot(page, "#live", "live-camera-silent")


def test_a_stored_trial_plays_back_its_frames_and_path_at_the_scrubbers_time(zenoh_ports, tmp_path, stack, page):
    stack.robot("--camera")
    stack.agent()
    service = stack.service(tmp_path / "data", "--sim", "--pose", "odom", "--trial-timeout", "30", "--robot", NS)
    session = service.api.post("/api/sessions", json={"name": "replay me", "world": "stage1", "algorithm": "dqn",
                                                      "robot_namespace": NS, "goals": [{"x": 0.6, "y": 0.0}],
                                                      "trials_per_goal": 1}).json()
    trial = wait_until(lambda: (r := service.api.post(f"/api/sessions/{session['id']}/trials",
                                                      json={"operator": "t"})).status_code == 201 and r.json(),
                       30, "the trial to start")
    done = wait_until(lambda: (t := service.api.get(f"/api/trials/{trial['id']}").json())["outcome"] and t, 60,
                      "the trial to finish")
    assert done["outcome"] == "success"
    camera = service.api.get(f"/api/trials/{trial['id']}/camera").json()
    times = camera["times"]
    assert len(times) == pytest.approx(10 * done["episode_time"], abs=3), "10 frames a second of the trial"

    page.goto(service.url)
    row = page.locator(f'#session-trials tr[data-trial-id="{trial["id"]}"]')
    row.locator("button", has_text="Replay").click()
    replay = page.locator("#replay")
    expect(replay).to_be_visible()
    expect(replay).to_have_attribute("data-frames", str(len(times)))
    expect(page.locator("#replay-frame")).to_have_attribute("data-index", "0")
    samples = [s for s in service.api.get(f"/api/trials/{trial['id']}/trajectory").json() if s["source"] == "odom"]
    t0 = samples[0]["t"]

    middle = (times[len(times) // 2] - t0) + 0.03
    page.eval_on_selector("#replay-time", "(e, v) => { e.value = v; e.dispatchEvent(new Event('input')); }",
                          f"{middle:.2f}")
    at = t0 + float(page.eval_on_selector("#replay-time", "e => e.value"))  # the slider snaps to its 0.05 s steps
    want = int(np.argmin(np.abs(np.array(times) - at)))
    image = page.locator("#replay-frame")
    expect(image).to_have_attribute("data-index", str(want))
    wait_until(lambda: page.eval_on_selector("#replay-frame", "e => e.complete && e.naturalWidth") == 1280, 10,
               "the frame to load")
    upto = sum(s["t"] <= at for s in samples)
    expect(page.locator("#replay-map")).to_have_attribute("data-points", str(upto))
    assert 0 < upto < len(samples), "the path only up to the scrubber's time"
    expect(page.locator("#replay-frame-info")).to_contain_text(f"frame {want + 1} of {len(times)}")
    screenshot(page, "#replay", "trial-replay")

    page.click("#replay-play")  # plays on to the end
    expect(page.locator("#replay-map")).to_have_attribute("data-points", str(len(samples)), timeout=20_000)
    expect(image).to_have_attribute("data-index", str(len(times) - 1))
