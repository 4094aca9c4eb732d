"""The tracker on recordings: the same rendered frames as an image folder, a rosbag2 MCAP recording
(``sensor_msgs/CompressedImage``, JPEG) and a rosbag2 SQLite recording (``sensor_msgs/Image`` rgb8), written
with rosbags' own Writer, each replayed through the tracking pipeline (the reference set-up of
sim/camera_scenes.py at 1280 x 720, a TurtleBot3 Burger at its limits).

Per recording: how many poses are bit-identical to the image folder's, the largest differences, and how
fast the source alone reads and decodes frames (single thread). The MCAP's stamps are the folder's times
(index / fps); the SQLite recording's are epoch seconds, whose float64 steps (0.24 us) shift the filter's
frame intervals slightly.

    .venv/bin/python bench/recordings.py [--frames 300]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402

from sim import camera_scenes  # noqa: E402
from tracker.config import TrackerConfig  # noqa: E402
from tracker.filter import wrap  # noqa: E402
from tracker.pipeline import TrackerPipeline  # noqa: E402
from tracker.replay import replay  # noqa: E402
from tracker.sources import open_source  # noqa: E402
from wire.codecs import COMPRESSED_IMAGE, IMAGE, encode, encode_compressed_image, header, typestore  # noqa: E402

FPS = 50  # 20 ms: stamps index / FPS are whole nanoseconds
EPOCH = 1_765_000_000


def _raw_rgb8(image: np.ndarray, t: float) -> bytes:
    h, w = image.shape[:2]
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    msg = typestore().types[IMAGE](header=header(t, "camera"), height=h, width=w, encoding="rgb8", is_bigendian=0,
                                   step=3 * w, data=rgb.ravel())
    return encode(msg, IMAGE)


def _write(path: Path, storage: StoragePlugin, topic: str, msgtype: str, messages) -> None:
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=typestore())
        for log_ns, data in messages:
            writer.write(connection, log_ns, data)


def _read_rate(spec: str, fps: float) -> float:
    with open_source(spec, fps=fps) as source:
        start = time.perf_counter()
        n = sum(1 for _ in source)
        return n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames rendered (default 300)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    r = camera_scenes.renderer(1280, 720)
    traj = camera_scenes.burger_trajectory(args.frames, 1 / FPS, (3.3, -3.2, 2.0), seed=7)
    jpegs = [cv2.imencode(".jpg", f.image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
             for f in camera_scenes.render_frames(r, {0: traj})]
    config = TrackerConfig(**camera_scenes.tracker_fields(r))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "frames").mkdir()
        for i, data in enumerate(jpegs):
            (root / "frames" / f"frame{i}.jpg").write_bytes(data)
        ns = [i * 10**9 // FPS for i in range(len(jpegs))]
        _write(root / "mcap", StoragePlugin.MCAP, "/camera/image_raw/compressed", COMPRESSED_IMAGE,
               [(n, encode_compressed_image(d, n * 1e-9)) for n, d in zip(ns, jpegs)])
        _write(root / "sqlite", StoragePlugin.SQLITE3, "/camera/image_raw", IMAGE,
               [(EPOCH * 10**9 + n + 13_000_000, _raw_rgb8(cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_COLOR),
                                                           EPOCH + n * 1e-9)) for n, d in zip(ns, jpegs)])
        sources = {"image folder (JPEG)": str(root / "frames"), "rosbag2 MCAP (CompressedImage)": str(root / "mcap"),
                   "rosbag2 SQLite (Image rgb8)": str(root / "sqlite")}
        poses = {}
        for name, spec in sources.items():
            with open_source(spec, fps=FPS) as source:
                poses[name] = replay(source, TrackerPipeline(config))
        folder = poses["image folder (JPEG)"]
        print(f"{len(jpegs)} frames at 1280 x 720, {FPS} fps; poses against the image folder's:")
        for name, spec in sources.items():
            got = poses[name]
            same = sum((a.x, a.y, a.yaw, a.valid) == (b.x, b.y, b.yaw, b.valid) for (_, a), (_, b) in zip(got, folder))
            dxy = max((math.hypot(a.x - b.x, a.y - b.y) for (_, a), (_, b) in zip(got, folder) if a.valid), default=0.0)
            dyaw = max((abs(wrap(a.yaw - b.yaw)) for (_, a), (_, b) in zip(got, folder) if a.valid), default=0.0)
            print(f"  {name:32s} {same}/{len(folder)} identical, max diff {dxy * 1e3:.2g} mm / "
                  f"{math.degrees(dyaw):.2g} deg, source reads {_read_rate(spec, FPS):.0f} frames/s")


if __name__ == "__main__":
    main()
