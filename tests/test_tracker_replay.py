"""Offline replay (`arena track`) on a rendered recording, and the live node giving the same poses over Zenoh."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import queue
import time

import cv2
import numpy as np
import pytest

from arena.cli import main
from domain.markers import aruco_dictionary
from sim import camera_scenes
from tracker.config import parse_whitelist
from tracker.node import TrackerNode
from tracker.options import add_model_args, load_config
from tracker.pipeline import TrackerPipeline
from tracker.pose_files import PoseWriter, TruthWriter, read_poses, read_truth
from tracker.replay import replay
from tracker.sources import open_source
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import subscribe

FPS = 60
FRAMES = 30
ROBOTS = ["--robot", "0=tb3_1", "--robot", "1=tb3_2"]  # tb3_2 is never in view


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A folder of 1280 x 720 rendered frames (JPEG, as a camera stream delivers them), their ground truth
    and the camera model."""
    r = camera_scenes.renderer(1280, 720)
    root = tmp_path_factory.mktemp("recording")
    (root / "frames").mkdir()
    traj = camera_scenes.burger_trajectory(FRAMES, 1 / FPS, (3.3, -3.2, 2.0), seed=7)
    with TruthWriter(root / "truth.csv") as truth:
        for f in camera_scenes.render_frames(r, {0: traj}):
            cv2.imwrite(str(root / "frames" / f"frame{f.index}.jpg"), f.image, [cv2.IMWRITE_JPEG_QUALITY, 90])
            for _, x, y, yaw, visible in f.truth:
                truth.write(f.index, f.t, "tb3_1", x, y, yaw, visible)
    r.camera.save(root / "camera.yaml")
    return root


def scene_args(root, *extra: str) -> list[str]:
    return ["--world", "stage3", "--camera", str(root / "camera.yaml"), *ROBOTS, *extra]


def test_arena_track_writes_poses_report_and_annotated_video(recording, tmp_path, capsys):
    out, video = tmp_path / "poses.csv", tmp_path / "annotated.mp4"
    code = main(["track", "--source", str(recording / "frames"), *scene_args(recording), "--out", str(out),
                 "--truth", str(recording / "truth.csv"), "--annotate", str(video), "--fps", str(FPS)])
    assert code == 0
    printed = capsys.readouterr().out
    assert f"tracked {FRAMES} frames" in printed and "position error" in printed and "wrong-id poses: 0" in printed
    rows = read_poses(out)
    assert [(f, p.namespace) for f, p in rows] == [(i, ns) for i in range(FRAMES) for ns in ("tb3_1", "tb3_2")]
    truth = {row.frame: row for row in read_truth(recording / "truth.csv")}
    for frame, pose in rows:
        assert pose.t == pytest.approx(frame / FPS, abs=1e-6)
        if pose.namespace == "tb3_2":
            assert not pose.valid and pose.state == "lost" and math.isnan(pose.x)
        else:  # the floor was calibrated from the first frame's floor markers, not from ground truth
            assert pose.valid and math.hypot(pose.x - truth[frame].x, pose.y - truth[frame].y) < 0.015
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == FRAMES
    ok, image = capture.read()
    assert ok and image.shape == (720, 1280, 3)


def test_arena_track_refuses_a_camera_model_of_another_size(recording, tmp_path, capsys):
    from domain.camera import CameraInfo

    cam = CameraInfo.load(recording / "camera.yaml")
    CameraInfo(640, 480, cam.K, cam.D).save(tmp_path / "small.yaml")
    code = main(["track", "--source", str(recording / "frames"), "--world", "stage3", "--camera",
                 str(tmp_path / "small.yaml"), "--out", str(tmp_path / "p.csv")])
    assert code == 2 and "640x480" in capsys.readouterr().err


def _config(root):
    parser = argparse.ArgumentParser()
    add_model_args(parser)
    first = cv2.imread(str(root / "frames" / "frame0.jpg"))
    return load_config(parser.parse_args(scene_args(root)), first)


def test_live_node_publishes_exactly_the_replayed_poses(recording, tmp_path, zenoh_ports):
    config = _config(recording)
    with open_source(str(recording / "frames"), fps=FPS) as source, PoseWriter(tmp_path / "p.csv") as writer:
        offline = replay(source, TrackerPipeline(config), writer)

    node_session, listener = open_session(), open_session()
    try:
        poses: queue.Queue = queue.Queue()
        statuses: queue.Queue = queue.Queue()
        subscribe(listener, "*/tracked_pose", codecs.decode_pose_stamped, lambda k, v: poses.put((k, v)))
        subscribe(listener, "arena/*/tracker/status", lambda b: json.loads(bytes(b)), lambda k, v: statuses.put((k, v)))
        node = TrackerNode(node_session, config.whitelist.values(), TrackerPipeline(config), status_period=0.0)
        probe = node_session.declare_publisher("arena/_/probe")
        heard: queue.Queue = queue.Queue()
        subscribe(listener, "arena/_/probe", bytes, lambda k, v: heard.put(v))
        deadline = time.monotonic() + 15
        while heard.empty() and time.monotonic() < deadline:  # wait for the two sessions to mesh
            probe.put(b"?")
            time.sleep(0.1)
        assert not heard.empty(), "sessions never met"
        with open_source(str(recording / "frames"), fps=FPS) as source:
            for frame in source:
                node.handle(frame.image, frame.t)
        live = [poses.get(timeout=5) for _ in range(FRAMES)]
        time.sleep(0.3)
        assert poses.empty(), "only tb3_1 may publish poses: tb3_2 is lost"
        status = {}
        while not statuses.empty():
            key, value = statuses.get()
            status.setdefault(key, []).append(value)
    finally:
        node_session.close()
        listener.close()

    expected = [p for _, p in offline if p.namespace == "tb3_1"]
    assert all(key == keys.tracked_pose("tb3_1") for key, _ in live)
    for (_, got), want in zip(live, expected):
        assert (got.x, got.y, got.t, got.frame_id) == (want.x, want.y, pytest.approx(want.t, abs=1e-9), "map")
        assert got.yaw == pytest.approx(want.yaw, abs=1e-12)
    lost = status[keys.tracker_status("tb3_2")]
    assert all(s["state"] == "lost" and s["valid"] is False and s["x"] is None for s in lost)
    tracked = status[keys.tracker_status("tb3_1")][-1]
    assert tracked["state"] == "tracking" and tracked["valid"] and tracked["confidence"] > 0.5
    assert {"fps", "latency_ms", "faults"} <= tracked.keys() and tracked["fps"] == pytest.approx(FPS, rel=0.01)
    assert np.isfinite(tracked["latency_ms"]) and tracked["latency_ms"] > 0
    # the marker's outline for viewers: where the marker is in the last frame (found here by OpenCV alone)
    last = cv2.imread(str(recording / "frames" / f"frame{FRAMES - 1}.jpg"))
    corners, ids, _ = cv2.aruco.ArucoDetector(aruco_dictionary(config.dictionary)).detectMarkers(last)
    [marker] = [c.reshape(4, 2) for c, i in zip(corners, ids.ravel()) if i == 0]
    assert np.abs(np.array(tracked["corners"]) - marker).max() < 2.0
    assert all(s["corners"] is None for s in lost)
    # every frame accounted for: tb3_1 measured in each (a pose each), tb3_2 never seen (no pose)
    assert tracked["frames_by_state"] == {"tracking": FRAMES} and lost[-1]["frames_by_state"] == {"lost": FRAMES}


def test_gray_frames_track_as_accurately_as_colour_frames(recording):
    """The live tracker decodes Zenoh frames straight to gray (ZenohSource(gray=True)): the JPEG's luma, not
    BGR converted to gray, so pixels differ by a level or two; the poses must stay as close to the truth."""
    config = _config(recording)
    truth = {row.frame: row for row in read_truth(recording / "truth.csv")}
    errors = {}
    for mode in (cv2.IMREAD_COLOR, cv2.IMREAD_GRAYSCALE):
        pipeline, errors[mode] = TrackerPipeline(config), []
        for i in range(FRAMES):
            pose = pipeline.process(cv2.imread(str(recording / "frames" / f"frame{i}.jpg"), mode), i / FPS)[0]
            assert pose.state == "tracking"
            yaw = (pose.yaw - truth[i].yaw + math.pi) % (2 * math.pi) - math.pi
            errors[mode].append((math.hypot(pose.x - truth[i].x, pose.y - truth[i].y), abs(yaw)))
    colour, gray = np.array(errors[cv2.IMREAD_COLOR]), np.array(errors[cv2.IMREAD_GRAYSCALE])
    assert gray[:, 0].mean() < colour[:, 0].mean() * 1.05 and gray[:, 0].max() < colour[:, 0].max() * 1.05  # 1.4 mm
    assert gray[:, 1].mean() < colour[:, 1].mean() * 1.1 and gray[:, 1].max() < colour[:, 1].max() * 1.2  # 0.14 deg


def test_bad_scene_input_is_refused_with_the_reason(recording, tmp_path, capsys):
    with pytest.raises(ValueError, match="MARKER_ID=NAMESPACE"):
        parse_whitelist(["tb3_1"])
    config = _config(recording)
    with pytest.raises(ValueError, match="same robot"):
        dataclasses.replace(config, whitelist={0: "tb3_1", 1: "tb3_1"})
    with pytest.raises(ValueError, match="unknown ArUco dictionary"):
        dataclasses.replace(config, dictionary="DICT_4X4_NOPE")
    (tmp_path / "truth.csv").write_text("frame,t,robot,x,y\n0,0.0,tb3_1,1.0,-1.0\n")
    code = main(["track", "--source", str(recording / "frames"), *scene_args(recording), "--out",
                 str(tmp_path / "p.csv"), "--truth", str(tmp_path / "truth.csv")])
    assert code == 2 and "missing column(s) yaw" in capsys.readouterr().err
