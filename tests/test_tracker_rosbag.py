"""rosbag2 recordings and MCAP files as tracker sources: `arena track --source RECORDING [--topic] [--truth-topic]`.

The recordings are written with rosbags' own rosbag2 Writer and ROS 2 Humble typestore (not arena's writers),
in MCAP and SQLite storage, from frames the virtual camera rendered, so the poses can be checked against
the same frames read from an image folder and against the renderer's ground truth. The trial MCAP is the
evaluation service's export of a stored trial holding camera frames.
"""

from __future__ import annotations

import contextlib
import io
import math
from datetime import UTC, datetime

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from arena.cli import main
from evaluation.app import app_factory
from evaluation.schemas import Message, Plan, Point, Pose, Sample, SessionCreate, Slot
from evaluation.settings import Settings
from sim import camera_scenes
from tracker.config import TrackerConfig
from tracker.pipeline import TrackerPipeline
from tracker.pose_files import TruthWriter, read_poses
from tracker.replay import replay
from tracker.sources import MALFORMED, SourceError, open_source

FPS = 50  # 20 ms a frame: a whole number of nanoseconds, so stamps i/FPS are exact in the messages
FRAMES = 60  # 1.2 s: stamps past a whole second too
T0 = 1_765_000_000  # an epoch second, as a real recording's stamps are
TOPIC = "/camera/image_raw/compressed"
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def stamp(t: float):
    sec = math.floor(t)
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))


def header(t: float, frame_id: str = "camera"):
    return T["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame_id)


def compressed(data: bytes, t: float, fmt: str = "jpeg") -> bytes:
    msg = T["sensor_msgs/msg/CompressedImage"](header=header(t), format=fmt, data=np.frombuffer(data, np.uint8))
    return TS.serialize_cdr(msg, "sensor_msgs/msg/CompressedImage")


def raw(pixels: np.ndarray, t: float, encoding: str, step: int | None = None, bigendian: bool = False) -> bytes:
    h, w = pixels.shape[:2]
    flat = pixels.reshape(h, -1).view(np.uint8)
    step = step or flat.shape[1]
    rows = np.zeros((h, step), np.uint8)
    rows[:, :flat.shape[1]] = flat
    msg = T["sensor_msgs/msg/Image"](header=header(t), height=h, width=w, encoding=encoding,
                                     is_bigendian=int(bigendian), step=step, data=rows.ravel())
    return TS.serialize_cdr(msg, "sensor_msgs/msg/Image")


def pose_msg(kind: str, x: float, y: float, yaw: float, t: float) -> bytes:
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q)
    if kind == "geometry_msgs/msg/PoseStamped":
        return TS.serialize_cdr(T[kind](header=header(t, "map"), pose=pose), kind)
    vec = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=vec, angular=vec), covariance=np.zeros(36))
    msg = T[kind](header=header(t, "odom"), child_frame_id="base_footprint",
                  pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)), twist=twist)
    return TS.serialize_cdr(msg, kind)


def write_bag(path, storage: StoragePlugin, topics: dict[str, tuple[str, list[tuple[int, bytes]]]]) -> None:
    """A rosbag2 recording: topic -> (message type, [(log time ns, CDR payload)])."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connections = {topic: writer.add_connection(topic, msgtype, typestore=TS)
                       for topic, (msgtype, _) in topics.items()}
        stream = sorted((log, topic, data) for topic, (_, messages) in topics.items() for log, data in messages)
        for log, topic, data in stream:
            writer.write(connections[topic], log, data)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """Rendered 1280 x 720 JPEG frames (as an image folder, with their ground truth) and the camera model."""
    r = camera_scenes.renderer(1280, 720)
    root = tmp_path_factory.mktemp("scene")
    (root / "frames").mkdir()
    traj = camera_scenes.burger_trajectory(FRAMES, 1 / FPS, (3.3, -3.2, 2.0), seed=7)
    jpegs, truth = [], []
    with TruthWriter(root / "truth.csv") as writer:
        for f in camera_scenes.render_frames(r, {0: traj}):
            data = cv2.imencode(".jpg", f.image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
            (root / "frames" / f"frame{f.index}.jpg").write_bytes(data)
            jpegs.append(data)
            (_, x, y, yaw, visible), = f.truth
            truth.append((x, y, yaw))
            writer.write(f.index, f.t, "tb3_1", x, y, yaw, visible)
    r.camera.save(root / "camera.yaml")
    return root, jpegs, truth


def track(root, source: str, out, *extra: str) -> int:
    return main(["track", "--source", source, "--world", "stage3", "--camera", str(root / "camera.yaml"),
                 "--out", str(out), *extra])


@pytest.fixture(scope="module")
def folder_run(scene, tmp_path_factory):
    """`arena track` on the image folder: the poses CSV and the printed accuracy report."""
    root, _, _ = scene
    out = tmp_path_factory.mktemp("folder") / "poses.csv"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert track(root, str(root / "frames"), out, "--fps", str(FPS), "--truth", str(root / "truth.csv")) == 0
    return out, printed.getvalue()


def test_rosbag2_mcap_gives_exactly_the_image_folder_poses(scene, folder_run, tmp_path, capsys):
    """The target: the same frames as a rosbag2 MCAP recording and as an image folder give the same poses."""
    root, jpegs, truth = scene
    stamps = [i / FPS for i in range(FRAMES)]  # the folder's times; log time = stamp, so frame 0's 0 is 0 both ways
    ns = [i * 10**9 // FPS for i in range(FRAMES)]
    write_bag(tmp_path / "bag", StoragePlugin.MCAP, {
        TOPIC: ("sensor_msgs/msg/CompressedImage", [(n, compressed(d, t)) for n, d, t in zip(ns, jpegs, stamps)]),
        "/tb3_1/ground_truth": ("geometry_msgs/msg/PoseStamped",
                                [(n, pose_msg("geometry_msgs/msg/PoseStamped", *p, t)) for n, p, t in zip(ns, truth, stamps)]),
    })
    assert track(root, str(tmp_path / "bag"), tmp_path / "bag.csv", "--topic", TOPIC,
                 "--truth-topic", "/tb3_1/ground_truth") == 0
    printed = capsys.readouterr().out
    folder_csv, folder_printed = folder_run
    lines = (tmp_path / "bag.csv").read_text().splitlines()
    assert len(lines) == FRAMES + 1 and lines == folder_csv.read_text().splitlines()  # row for row, digit for digit
    report = folder_printed[folder_printed.index("position error"):]
    assert f"truth tb3_1: /tb3_1/ground_truth (geometry_msgs/msg/PoseStamped, {FRAMES} poses): {FRAMES} of " \
           f"{FRAMES} frames scored" in printed
    assert printed.endswith(report) and "wrong-id poses: 0" in report, "the truth topic scores as truth.csv does"
    # and in memory, to the last bit (a fixed floor, so only the frames and their times differ, if anything)
    config = TrackerConfig(**camera_scenes.tracker_fields(camera_scenes.renderer(1280, 720)))
    with open_source(str(tmp_path / "bag"), topic=TOPIC) as bag, open_source(str(root / "frames"), fps=FPS) as folder:
        from_bag, from_folder = replay(bag, TrackerPipeline(config)), replay(folder, TrackerPipeline(config))
    assert len(from_bag) == FRAMES and from_bag == from_folder
    # the bare .mcap inside the rosbag2 directory, no --topic (its only image topic): the same again
    (mcap,) = (tmp_path / "bag").glob("*.mcap")
    assert track(root, str(mcap), tmp_path / "bare.csv") == 0
    assert (tmp_path / "bare.csv").read_text().splitlines() == lines


def test_sqlite_recording_of_raw_images_stamps_frames_with_the_header_stamp(scene, folder_run, tmp_path, capsys):
    root, jpegs, truth = scene
    frames = [cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_COLOR) for d in jpegs]
    stamps = [T0 + i / FPS for i in range(FRAMES)]
    logs = [round((t + 0.013 + 0.004 * (i % 3)) * 1e9) for i, t in enumerate(stamps)]  # delivery latency + jitter
    odom_t = [T0 - 0.05 + k / 100 for k in range(int(FRAMES / FPS * 100) + 10)]  # odometry at 100 Hz
    odom = [tuple(np.interp(t, stamps, [p[i] for p in truth]) for i in range(3)) for t in odom_t]
    write_bag(tmp_path / "bag", StoragePlugin.SQLITE3, {
        "/camera/image_raw": ("sensor_msgs/msg/Image",
                              [(n, raw(cv2.cvtColor(f, cv2.COLOR_BGR2RGB), t, "rgb8"))
                               for n, f, t in zip(logs, frames, stamps)]),
        "/tb3_1/odom": ("nav_msgs/msg/Odometry",
                        [(round(t * 1e9), pose_msg("nav_msgs/msg/Odometry", *p, t)) for p, t in zip(odom, odom_t)]),
    })
    with open_source(str(tmp_path / "bag")) as source:  # the only image topic
        got = list(source)
        status = source.status()
    assert status.kind == "rosbag" and status.faults == {} and source.topic == "/camera/image_raw"
    assert [f.index for f in got] == list(range(FRAMES))
    assert all(np.array_equal(f.image, want) for f, want in zip(got, frames))
    assert [f.t for f in got] == pytest.approx(stamps, abs=1e-6)  # the header stamp, not the log time
    assert source.fps == pytest.approx(FPS, rel=0.1)
    # Against the folder's poses: its times are index / 50 exactly, the recording's epoch seconds in float64
    # steps of 0.24 us, so the filter sees intervals up to a few tenths of a microsecond apart, its predicted
    # corners seed the edge refinement a hair differently, and the difference wanders: over 60 frames 0.017 mm
    # and 0.03 deg, well below the tracker's own noise (bench/recordings.py: 0.12 mm, 0.09 deg over 300).
    config = TrackerConfig(**camera_scenes.tracker_fields(camera_scenes.renderer(1280, 720)))
    with open_source(str(root / "frames"), fps=FPS) as source:
        from_folder = replay(source, TrackerPipeline(config))
    from_bag = replay(got, TrackerPipeline(config))
    assert [(i, p.state, p.t) for i, p in from_bag] == [(i, "tracking", f.t) for i, f in enumerate(got)]
    assert [(i, p.state) for i, p in from_folder] == [(i, "tracking") for i in range(FRAMES)]
    dxy = max(math.hypot(p.x - q.x, p.y - q.y) for (_, p), (_, q) in zip(from_bag, from_folder))
    dyaw = max(abs(math.remainder(p.yaw - q.yaw, math.tau)) for (_, p), (_, q) in zip(from_bag, from_folder))
    # measured 1.72e-5 m / 5.49e-4 rad, the same in every run since render_frames restarts the cached
    # renderer's frame noise (before, earlier tests drawing from it changed these frames: 6.7e-5 m in CI)
    assert dxy < 3e-5 and dyaw < 1e-3, (dxy, dyaw)

    assert track(root, str(tmp_path / "bag" / "bag.db3"), tmp_path / "p.csv", "--truth-topic", "tb3_1=odom") == 0
    printed = capsys.readouterr().out
    assert f"/tb3_1/odom (nav_msgs/msg/Odometry, {len(odom_t)} poses): {FRAMES} of {FRAMES} frames scored" in printed
    rows = read_poses(tmp_path / "p.csv")
    assert [(f, round(p.t, 6)) for f, p in rows] == [(i, round(t, 6)) for i, t in enumerate(stamps)]
    mean_mm = float(printed.split("position error: mean ")[1].split(" mm")[0])  # odometry interpolated at 100 Hz
    folder_mean = float(folder_run[1].split("position error: mean ")[1].split(" mm")[0])
    assert mean_mm == pytest.approx(folder_mean, abs=0.2) and "detection rate: 100.00 %" in printed


def test_image_encodings_decode_as_cv_bridge_does(tmp_path):
    rng = np.random.default_rng(3)
    bgr = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    deep = rng.integers(0, 65536, (6, 8), dtype=np.uint16)
    flat = np.zeros((8, 10, 3), np.uint8) + np.array([40, 120, 200], np.uint8)  # B, G, R
    b, g, r = (flat[..., k] for k in range(3))

    def bayer(pattern: str) -> np.ndarray:
        """The 2 x 2 tile ``pattern`` (e.g. 'rggb': row 0 R G, row 1 G B) laid over the flat colour."""
        planes = {"r": r, "g": g, "b": b}
        out = np.zeros(flat.shape[:2], np.uint8)
        for k, ch in enumerate(pattern):
            out[k // 2::2, k % 2::2] = planes[ch][k // 2::2, k % 2::2]
        return out

    cases = {
        "bgr8": (raw(bgr, 1.0, "bgr8"), bgr),
        "rgb8": (raw(bgr[..., ::-1].copy(), 1.0, "rgb8"), bgr),
        "rgba8": (raw(np.dstack([bgr[..., ::-1], np.full((6, 8), 255, np.uint8)]), 1.0, "rgba8"), bgr),
        "bgra8": (raw(np.dstack([bgr, np.full((6, 8), 7, np.uint8)]), 1.0, "bgra8"), bgr),
        "mono8": (raw(gray, 1.0, "mono8", step=12), cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)),  # padded rows
        "mono16_le": (raw(deep, 1.0, "mono16"), cv2.cvtColor((deep >> 8).astype(np.uint8), cv2.COLOR_GRAY2BGR)),
        "mono16_be": (raw(deep.byteswap(), 1.0, "mono16", bigendian=True),
                      cv2.cvtColor((deep >> 8).astype(np.uint8), cv2.COLOR_GRAY2BGR)),
        "png": (compressed(cv2.imencode(".png", bgr)[1].tobytes(), 1.0, "bgr8; png compressed bgr8"), bgr),
    }
    for pattern in ("rggb", "bggr", "gbrg", "grbg"):
        cases[f"bayer_{pattern}8"] = (raw(bayer(pattern), 1.0, f"bayer_{pattern}8"), flat)
    topics = {f"/enc/{name}": ("sensor_msgs/msg/" + ("CompressedImage" if name == "png" else "Image"), [(10**9, data)])
              for name, (data, _) in cases.items()}
    write_bag(tmp_path / "bag", StoragePlugin.MCAP, topics)
    for name, (_, want) in cases.items():
        with open_source(str(tmp_path / "bag"), topic=f"/enc/{name}") as source:
            (frame,) = list(source)
        if name.startswith("bayer"):  # demosaicing is exact on a flat colour away from the border
            assert np.abs(frame.image[2:-2, 2:-2].astype(int) - want[2:-2, 2:-2]).max() <= 1, name
        else:
            assert np.array_equal(frame.image, want), name
        assert frame.t == 1.0


def test_bad_recordings_are_one_line_errors_naming_what_they_hold(scene, tmp_path, capsys):
    root, jpegs, _ = scene
    write_bag(tmp_path / "bag", StoragePlugin.MCAP, {
        TOPIC: ("sensor_msgs/msg/CompressedImage", [(10**9, compressed(jpegs[0], 1.0))]),
        "/depth/image_raw": ("sensor_msgs/msg/Image", [(10**9, raw(np.zeros((4, 4), np.float32), 1.0, "32FC1"))]),
        "/odom": ("nav_msgs/msg/Odometry", [(10**9, pose_msg("nav_msgs/msg/Odometry", 0, 0, 0, 1.0))]),
    })
    bag = str(tmp_path / "bag")
    holds = (f"{TOPIC} (sensor_msgs/msg/CompressedImage, 1 messages, format jpeg), /depth/image_raw "
             f"(sensor_msgs/msg/Image, 1 messages, encoding 32FC1), /odom (nav_msgs/msg/Odometry, 1 messages)")
    for topic, why in [("/camera/image_raw", "no topic /camera/image_raw"),
                       (None, "2 image topics: choose one with --topic"),
                       ("/odom", "topic /odom carries nav_msgs/msg/Odometry, not sensor_msgs/msg/CompressedImage or"),
                       ("/depth/image_raw", "Image encoding '32FC1' on /depth/image_raw is not supported")]:
        with pytest.raises(SourceError) as err:
            open_source(bag, topic=topic)
        assert why in str(err.value) and str(err.value).endswith(holds) and "\n" not in str(err.value)
    write_bag(tmp_path / "depth", StoragePlugin.MCAP, {
        "/depth/compressed": ("sensor_msgs/msg/CompressedImage", [(10**9, compressed(b"x", 1.0, "16UC1; compressedDepth"))])})
    with pytest.raises(SourceError, match=r"format '16UC1; compressedDepth' on /depth/compressed is not supported"):
        open_source(str(tmp_path / "depth"))

    # the command line: one line on stderr, exit 2
    assert track(root, bag, tmp_path / "p.csv", "--topic", "/nope") == 2
    assert capsys.readouterr().err.strip().endswith(holds)
    assert track(root, str(root / "frames"), tmp_path / "p.csv", "--topic", TOPIC) == 2
    assert "only applies to a rosbag2 recording or an MCAP file" in capsys.readouterr().err
    assert track(root, bag, tmp_path / "p.csv", "--topic", TOPIC, "--truth-topic", "/nope") == 2
    assert "no topic /nope" in capsys.readouterr().err

    # a truncated MCAP (a recorder killed mid-write) and a rosbag2 directory that lost its metadata.yaml
    (mcap,) = (tmp_path / "bag").glob("*.mcap")
    data = mcap.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:len(data) // 2])
    with pytest.raises(SourceError, match=r"cut.mcap: cannot read the recording .*\(truncated or damaged\?\), .*mcap recover"):
        open_source(str(tmp_path / "cut.mcap"))
    (tmp_path / "bag" / "metadata.yaml").unlink()
    with pytest.raises(SourceError, match=r"holds bag.mcap but no metadata.yaml: .*ros2 bag reindex"):
        open_source(bag)
    # a malformed message among good ones is counted and skipped
    write_bag(tmp_path / "mixed", StoragePlugin.SQLITE3, {
        TOPIC: ("sensor_msgs/msg/CompressedImage", [(10**9, compressed(jpegs[0], 1.0)), (2 * 10**9, b"\x00\x01garbage"),
                                                     (3 * 10**9, compressed(jpegs[1], 3.0))])})
    with open_source(str(tmp_path / "mixed")) as source:
        assert [(f.index, f.t) for f in source] == [(0, 1.0), (2, 3.0)]
        assert source.status().faults == {MALFORMED: 1}


def test_calibrate_arena_reads_a_recording(scene, tmp_path):
    root, jpegs, _ = scene
    write_bag(tmp_path / "bag", StoragePlugin.SQLITE3, {
        TOPIC: ("sensor_msgs/msg/CompressedImage", [(T0 * 10**9 + i, compressed(d, T0 + i / FPS))
                                                    for i, d in enumerate(jpegs[:3])])})
    args = ["--camera", str(root / "camera.yaml"), "--world", "stage3", "--frames", "3"]
    assert main(["tracker", "calibrate-arena", str(tmp_path / "bag"), "--topic", TOPIC, *args,
                 "-o", str(tmp_path / "bag.yaml")]) == 0
    assert main(["tracker", "calibrate-arena", str(root / "frames" / "frame[0-2].jpg"), *args,
                 "-o", str(tmp_path / "f.yaml")]) == 0
    assert (tmp_path / "bag.yaml").read_text() == (tmp_path / "f.yaml").read_text()


def test_a_stored_trial_with_camera_frames_is_re_tracked_from_its_mcap_export(scene, folder_run, store, token,
                                                                               tmp_path, capsys):
    """`arena track --source trial.mcap`: the service's export of a trial whose log holds the camera frames
    (sensor_msgs/CompressedImage on camera/image_raw/compressed, as the runner would record them)."""
    root, jpegs, truth = scene
    start = 1000.0
    session = store.create_session(SessionCreate(name="s", world="stage3", algorithm="ddqn", robot_namespace="tb3_1"),
                                   Plan(goals=[Point(x=1.5, y=-1.5)], trials_per_goal=1))
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=3.3, y=-3.2),
                               started_at=datetime.fromtimestamp(start, UTC))
    stamps = [start + i / FPS for i in range(FRAMES)]
    store.append_samples(trial.id, [Sample(t, *p, "sim") for t, p in zip(stamps, truth)])
    store.append_messages(trial.id, [Message(t + 0.01, "camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage",
                                             compressed(d, t)) for t, d in zip(stamps, jpegs)])
    store.finish_trial(trial.id, "success")
    app = app_factory(Settings(data_dir=tmp_path, token=token, static_dir=None), store=store)
    with TestClient(app, client=("127.0.0.1", 1)) as client:
        body = client.get(f"/api/trials/{trial.id}/export.mcap")
    assert body.status_code == 200
    (tmp_path / "trial.mcap").write_bytes(body.content)

    assert track(root, str(tmp_path / "trial.mcap"), tmp_path / "p.csv",
                 "--truth-topic", "/tb3_1/trajectory/sim") == 0  # its only image topic
    printed = capsys.readouterr().out
    assert f"tracked {FRAMES} frames" in printed and f"{FRAMES} of {FRAMES} frames scored" in printed
    assert printed.endswith(folder_run[1][folder_run[1].index("position error"):])
    rows, folder = read_poses(tmp_path / "p.csv"), read_poses(folder_run[0])
    for (frame, pose), (_, want) in zip(rows, folder, strict=True):
        assert pose.t == pytest.approx(stamps[frame], abs=1e-6)
        assert (pose.x, pose.y, pose.yaw) == pytest.approx((want.x, want.y, want.yaw), abs=2e-6)
    assert track(root, str(tmp_path / "trial.mcap"), tmp_path / "q.csv", "--topic", "camera/image_raw/compressed") == 0
    assert (tmp_path / "q.csv").read_text() == (tmp_path / "p.csv").read_text()  # relative to the robot namespace
