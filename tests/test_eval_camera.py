"""Camera video in every trial: the runner records the overhead camera's frames thinned to a rate, as received,
bounded per trial; they reach the MCAP export as sensor_msgs/CompressedImage and the trial's frame routes.
Real Zenoh on loopback, a scripted robot playing the camera too, a real SQLite store."""

from __future__ import annotations

import argparse
import io
from datetime import UTC, datetime

import cv2
import numpy as np
import pytest
import test_eval_runner
from fastapi.testclient import TestClient
from mcap.reader import make_reader
from test_eval_runner import finished, new_session, reason_of, start

from evaluation.app import app_factory
from evaluation.camera import CAP_EVENT, TOPIC, CameraRecorder, image_of
from evaluation.runner_options import add_runner_args, runner_config
from evaluation.schemas import Message, Plan, Point, Pose, SessionCreate, Slot
from evaluation.settings import Settings
from evaluation.trial_writer import TrialWriter
from wire import codecs
from wire.codecs import DecodeError

make_runner, robots = test_eval_runner.make_runner, test_eval_runner.robots  # the runner tests' fixtures


def jpeg(value: int, size=(48, 64)) -> bytes:
    image = np.full((*size, 3), value, np.uint8)
    return cv2.imencode(".jpg", image)[1].tobytes()


def camera_frames(store, trial_id: int) -> list[Message]:
    return [m for m in store.messages(trial_id) if m.topic == TOPIC]


def test_a_trial_records_the_camera_thinned_as_received_and_exports_it_to_mcap(store, make_runner, robots, token,
                                                                                tmp_path):
    runner = make_runner(sim=True)
    robot = robots("tb3_1", "drive", velocity=1.0, speed=1.0, camera=True)  # 50 frames per robot second
    session = new_session(store, "tb3_1")
    trial = finished(store, start(runner, session).id)
    assert trial.outcome == "success", reason_of(store, trial.id)

    frames = camera_frames(store, trial.id)
    stamps = [m.t for m in frames]
    t0 = store.trajectory(trial.id)[0].t
    assert all(t0 <= t <= t0 + trial.episode_time + 0.05 for t in stamps), "only frames captured during the trial"
    assert min(np.diff(stamps)) == pytest.approx(0.1, abs=1e-3), "thinned to 10 frames a second (of 50)"
    assert len(frames) == pytest.approx(10 * trial.episode_time, abs=2)
    for m in frames:
        assert m.msgtype == codecs.COMPRESSED_IMAGE and m.data == robot.frames[m.t], "stored as received"

    app = app_factory(Settings(data_dir=tmp_path, token=token, static_dir=None), store=store)
    with TestClient(app, client=("127.0.0.1", 1)) as c:
        mcap = c.get(f"/api/trials/{trial.id}/export.mcap").content
        listing = c.get(f"/api/trials/{trial.id}/camera").json()
        middle = stamps[len(stamps) // 2]
        frame = c.get(f"/api/trials/{trial.id}/camera/frame", params={"t": middle + 0.02})
    video = [(s.name, m) for s, ch, m in make_reader(io.BytesIO(mcap)).iter_messages()
             if ch.topic == "/tb3_1/camera/image_raw/compressed"]
    assert [m.log_time for _, m in video] == [round(t * 1e9) for t in stamps]
    assert {name for name, _ in video} == {codecs.COMPRESSED_IMAGE}
    data, t, fmt = codecs.decode_compressed_image(video[0][1].data)
    assert fmt == "jpeg" and data[:3] == b"\xff\xd8\xff" and t == pytest.approx(stamps[0])

    assert listing["frames"] == len(frames) and listing["times"] == stamps and listing["topic"] == TOPIC
    assert listing["bytes"] == sum(len(m.data) for m in frames)
    # the bound README states for a trial's MCAP: its frames + 5 % + 1 MB a minute for everything else
    assert len(mcap) <= 1.05 * listing["bytes"] + 1e6 * trial.episode_time / 60
    assert frame.status_code == 200 and frame.headers["content-type"] == "image/jpeg"
    assert frame.content == image_of(robot.frames[middle])[0], "the frame nearest the time asked"
    assert float(frame.headers["x-capture-time"]) == pytest.approx(middle)


def test_recording_off_stores_no_frame_while_the_live_view_still_sees_the_camera(store, make_runner, robots):
    runner = make_runner(sim=True, record_camera=None)
    robots("tb3_1", "drive", velocity=1.0, speed=1.0, camera=True)
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)
    assert camera_frames(store, trial.id) == []
    assert runner.hub.state()["camera"]["frames"] > 10, "the live view still sees the camera"


def test_the_per_trial_cap_stops_recording_with_an_event(store, make_runner, robots):
    runner = make_runner(sim=True, camera_cap_mb=0.008)  # 8 kB: a few of the robot's ~1 kB frames
    robot = robots("tb3_1", "drive", velocity=1.0, speed=1.0, camera=True)
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)
    frames = camera_frames(store, trial.id)
    size = sum(len(m.data) for m in frames)
    assert len(frames) >= 3 and size <= 8000 < size + min(len(f) for f in robot.frames.values())
    [event] = [e for e in store.events(trial_id=trial.id) if e.kind == CAP_EVENT]
    assert event.detail["frames"] == len(frames) and event.detail["cap_bytes"] == 8000
    assert event.detail["bytes"] == sum(len(m.data) for m in frames)


def test_thinning_keeps_every_third_frame_of_30_fps_and_never_more_than_the_rate(store):
    session = store.create_session(SessionCreate(name="s", world="stage1", algorithm="dqn", robot_namespace="tb3_1"),
                                   Plan(goals=[Point(x=1.0, y=0.0)], trials_per_goal=2))
    a = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    writer = TrialWriter(store, flush_interval=0.01)
    recorder = CameraRecorder(writer, rate=10.0)
    raw30 = [(k / 30, codecs.encode_compressed_image(jpeg(k), 100 + k / 30)) for k in range(90)]
    for t, raw in raw30:
        recorder.offer({a.id: 100.0}, raw, 100 + t)
    garbage = codecs.encode_compressed_image(b"not an image", 104.0)
    recorder.offer({a.id: 100.0}, garbage, 104.0)
    writer.close()
    kept = [round(m.t - 100, 6) for m in camera_frames(store, a.id)]
    assert kept == [round(k / 10, 6) for k in range(30)], "exactly every third frame"
    assert recorder.malformed == 1, "a frame holding no JPEG is counted, not stored"

    store.finish_trial(a.id, "success")
    b = store.create_trial(session.id, Slot(goal_index=0, repetition=1), Pose(x=0, y=0))
    writer = TrialWriter(store, flush_interval=0.01)
    recorder = CameraRecorder(writer, rate=10.0)
    for k in range(100):  # 25 fps with jitter of +-5 ms
        t = 200 + k / 25 + (0.005 if k % 2 else -0.005)
        recorder.offer({b.id: 200.0}, codecs.encode_compressed_image(jpeg(k), t), t)
    writer.close()
    stamps = [m.t for m in camera_frames(store, b.id)]
    assert len(stamps) <= 10 * (stamps[-1] - stamps[0]) + 1 and len(stamps) >= 35


def test_frame_routes_refuse_bad_input_and_say_what_is_missing(store, token, tmp_path):
    session = store.create_session(SessionCreate(name="s", world="stage1", algorithm="dqn", robot_namespace="tb3_1"),
                                   Plan(goals=[Point(x=1.0, y=0.0)], trials_per_goal=2))
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0),
                               started_at=datetime.fromtimestamp(1000.0, UTC))
    store.append_messages(trial.id, [Message(1000.0 + k / 10, TOPIC, codecs.COMPRESSED_IMAGE,
                                             codecs.encode_compressed_image(jpeg(10 * k), 1000.0 + k / 10))
                                     for k in range(5)])
    store.finish_trial(trial.id, "success")
    empty = store.create_trial(session.id, Slot(goal_index=0, repetition=1), Pose(x=0, y=0))
    app = app_factory(Settings(data_dir=tmp_path, token=token, static_dir=None), store=store)
    with TestClient(app, client=("127.0.0.1", 1)) as c:
        first = c.get(f"/api/trials/{trial.id}/camera/frame", params={"t": 0})
        assert first.status_code == 200 and float(first.headers["x-capture-time"]) == pytest.approx(1000.0)
        last = c.get(f"/api/trials/{trial.id}/camera/frame", params={"t": 1e12})
        assert float(last.headers["x-capture-time"]) == pytest.approx(1000.4)
        tie = c.get(f"/api/trials/{trial.id}/camera/frame", params={"t": 1000.15})
        assert float(tie.headers["x-capture-time"]) == pytest.approx(1000.1, abs=1e-6) or \
            float(tie.headers["x-capture-time"]) == pytest.approx(1000.2, abs=1e-6)
        for params in ({}, {"t": "nan"}, {"t": "inf"}, {"t": "soon"}, {"t": 1, "size": 2}):
            r = c.get(f"/api/trials/{trial.id}/camera/frame", params=params)
            assert r.status_code == 422, (params, r.text)
        r = c.get(f"/api/trials/{empty.id}/camera/frame", params={"t": 1000})
        assert r.status_code == 404 and "no camera frames" in r.json()["detail"]
        assert c.get(f"/api/trials/{empty.id}/camera").json() == {"topic": TOPIC, "frames": 0, "bytes": 0, "times": []}
        assert c.get("/api/trials/999/camera").status_code == 404
        assert c.get(f"/api/trials/{trial.id}/camera", params={"x": 1}).status_code == 422
        assert c.get("/api/live/camera").status_code == 503  # no runner, no live camera


def test_image_of_refuses_what_is_no_jpeg_or_png():
    ok = codecs.encode_compressed_image(jpeg(50), 1.0)
    assert image_of(ok)[1] == "image/jpeg"
    png = cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes()
    assert image_of(codecs.encode_compressed_image(png, 1.0, fmt="png"))[1] == "image/png"
    with pytest.raises(DecodeError, match="neither a JPEG nor a PNG"):
        image_of(codecs.encode_compressed_image(b"GIF89a....", 1.0, fmt="gif"))
    with pytest.raises(DecodeError):
        image_of(ok[:-40])


def test_serve_options_name_the_camera_and_the_rate_or_refuse_with_the_reason(capsys):
    parser = argparse.ArgumentParser()
    add_runner_args(parser)
    config = runner_config(parser.parse_args([]))
    assert (config.camera, config.record_camera, config.camera_cap_mb) == ("", 10.0, 200.0)
    config = runner_config(parser.parse_args(["--camera", "arena_a", "--record-camera", "off", "--camera-cap-mb", "50"]))
    assert (config.camera, config.record_camera, config.camera_cap_mb) == ("arena_a", None, 50.0)
    assert runner_config(parser.parse_args(["--record-camera", "2.5"])).record_camera == 2.5
    for bad in ("0", "61", "fast", "nan"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--record-camera", bad])
        assert "expected off or" in capsys.readouterr().err
    with pytest.raises(ValueError, match="invalid robot namespace"):
        runner_config(parser.parse_args(["--camera", "two words"]))
