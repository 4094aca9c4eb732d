"""Where the tracker's frames come from: cameras, network streams, recordings and the simulator over Zenoh.

``open_source(spec)`` picks the source from the spec:

=========================== ==================================================================
``0``, ``/dev/video0``      a camera (V4L2 index or device path), MJPG where the camera offers it
``rtsp://...``, ``http://`` a network stream (RTSP, HTTP MJPEG, ...), reconnected when it drops
``run.mp4``                 a video file (every frame, in order)
``frames/``, ``'f/*.png'``  a folder or glob of images (natural order: 2 before 10), or one image
``zenoh``, ``zenoh:cam1``   the simulator's (or a bridged camera's) ``[NS/]camera/image_raw/compressed``
``bag/``, ``run.mcap``      a rosbag2 recording (directory with metadata.yaml; MCAP or SQLite storage), or
``run.db3``, ``trial.mcap`` one storage file, arena's trial exports included: one image topic
                            (``topic``; default: the only one), see :mod:`tracker.source_rosbag`
=========================== ==================================================================

Live sources (camera, stream, Zenoh) hand out the newest frame only: a grab thread (or the Zenoh callback)
keeps one slot and overwrites it, counting what the consumer never saw as ``dropped``, so a slow detector
never works on stale buffered frames. Recordings hand out every frame in order, so replays are
deterministic.

Capture time ``Frame.t``: the file's presentation timestamp for videos (frame index / fps where it has none),
index / fps for images, the message's header stamp for Zenoh and recordings, the wall clock when the frame was grabbed for cameras
and streams.

Bad input never stops a live source: corrupt frames, frames of the wrong size (``size``, e.g. the
camera_info's) and a camera that disappears are logged once per kind, counted in ``status().faults`` and
skipped; a lost camera or stream is reopened until it comes back. Recordings skip corrupt and wrong-size
frames the same way and also count a video that ends before the frame count in its header.
"""

from __future__ import annotations

import glob as globbing
import logging
import re
import threading
import time
from abc import ABC, abstractmethod
from collections import Counter, deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm"}
STREAM_SCHEMES = ("rtsp://", "rtsps://", "rtmp://", "http://", "https://", "udp://", "tcp://", "srt://")

# Fault kinds reported in SourceStatus.faults.
CORRUPT = "corrupt frame"
WRONG_SIZE = "wrong size"
DISCONNECTED = "disconnected"
TRUNCATED = "truncated"
MALFORMED = "malformed message"


class SourceError(ValueError):
    """A source that cannot be opened at all (no such file, not a video, empty folder, bad spec)."""


@dataclass(frozen=True, eq=False)
class Frame:
    image: np.ndarray  # BGR uint8 (H, W, 3); gray (H, W) from a Zenoh source opened with gray=True
    t: float  # capture time, seconds
    index: int  # frame number in a recording; count of frames captured so far for live sources


@dataclass(frozen=True)
class SourceStatus:
    kind: str  # camera | stream | video | images | zenoh | rosbag
    spec: str
    live: bool
    connected: bool  # camera/stream open; Zenoh: a frame arrived in the last 2 s; recordings: not exhausted
    frames: int  # frames handed to the consumer
    fps: float  # frames handed to the consumer per second, over the last few seconds
    dropped: int  # live: frames overwritten by a newer one before the consumer read them
    faults: dict[str, int] = field(default_factory=dict)
    last_fault: str | None = None

    def to_dict(self) -> dict:
        return {"kind": self.kind, "spec": self.spec, "live": self.live, "connected": self.connected,
                "frames": self.frames, "fps": round(self.fps, 2), "dropped": self.dropped,
                "faults": dict(self.faults), "last_fault": self.last_fault}


class Health:
    """Thread-safe fault counts and delivery rate of one source; each fault kind is logged once."""

    def __init__(self, name: str) -> None:
        self.name = name  # the source's kind, e.g. "camera"
        self._lock = threading.Lock()
        self.faults: Counter[str] = Counter()
        self.last_fault: str | None = None
        self.frames = 0
        self._times: deque[float] = deque(maxlen=90)

    def fault(self, kind: str, message: str) -> None:
        with self._lock:
            self.faults[kind] += 1
            self.last_fault = message
            first = self.faults[kind] == 1
        if first:
            log.warning("%s (further '%s' faults of this %s are counted in its status)", message, kind, self.name)

    def delivered(self) -> None:
        with self._lock:
            self.frames += 1
            self._times.append(time.monotonic())

    def fps(self) -> float:
        with self._lock:
            recent = [t for t in self._times if t > time.monotonic() - 5.0]
        return (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0

    def snapshot(self) -> tuple[dict[str, int], str | None, int]:
        with self._lock:
            return dict(self.faults), self.last_fault, self.frames


class FrameSource(ABC):
    """An iterable of :class:`Frame`; use as a context manager or call :meth:`close`."""

    kind = "source"
    live = False

    def __init__(self, spec: str, size: tuple[int, int] | None = None) -> None:
        self.spec = spec
        self.size = size
        self.health = Health(self.kind)

    @abstractmethod
    def read(self, timeout: float | None = None) -> Frame | None:
        """The next frame; None when none arrived within ``timeout`` (live) or the source has ended."""

    @property
    @abstractmethod
    def ended(self) -> bool:
        """True once a recording is exhausted or the source is closed."""

    def close(self) -> None:  # noqa: B027 - an optional hook: sources with nothing to release keep this no-op
        """Release the device, file or subscription (idempotent)."""

    def status(self) -> SourceStatus:
        faults, last, frames = self.health.snapshot()
        return SourceStatus(self.kind, self.spec, self.live, self._connected(), frames, self.health.fps(),
                            self._dropped(), faults, last)

    def _connected(self) -> bool:
        return not self.ended

    def _dropped(self) -> int:
        return 0

    def accept(self, image: np.ndarray | None, where: str) -> bool:
        """Whether a decoded image is usable: not None and of the expected size (else a counted fault)."""
        if image is None or image.size == 0:
            self.health.fault(CORRUPT, f"{where}: cannot be decoded")
            return False
        if self.size is not None and (image.shape[1], image.shape[0]) != tuple(self.size):
            self.health.fault(WRONG_SIZE, f"{where}: is {image.shape[1]}x{image.shape[0]}, expected "
                                          f"{self.size[0]}x{self.size[1]} (the camera model's size)")
            return False
        return True

    def __iter__(self) -> Iterator[Frame]:
        while not self.ended:
            frame = self.read(timeout=0.5)
            if frame is not None:
                yield frame

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def natural_key(path: str) -> list:
    """Sort key that orders ``frame2.png`` before ``frame10.png``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", path)]


def image_paths(spec: str) -> list[str] | None:
    """The images a folder, glob or single-image spec names, naturally sorted; None if it names none of those."""
    path = Path(spec).expanduser()
    if any(ch in spec for ch in "*?["):
        found = globbing.glob(str(path))
    elif path.is_dir():
        found = [str(p) for p in path.iterdir()]
    elif path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
        return [str(path)]
    else:
        return None
    return sorted((p for p in found if Path(p).suffix.lower() in IMAGE_SUFFIXES and Path(p).is_file()), key=natural_key)


def open_source(spec: str, *, size: tuple[int, int] | None = None, fps: float | None = None,
                zenoh_options=None, session=None, topic: str | None = None, gray: bool = False) -> FrameSource:
    """Open the source ``spec`` names (see the module docstring); raises SourceError when it can't.

    ``size`` (width, height): frames of any other size are faults (cameras are asked for this size).
    ``fps``: the rate of an image sequence (default 30), a video without one, or asked of a camera.
    ``zenoh_options`` / ``session``: how a ``zenoh`` source joins the network (a given session stays open).
    ``topic``: the image topic of a recording (default: its only image topic); refused for other sources.
    ``gray``: a ``zenoh`` source decodes its JPEG frames straight to gray (H, W), half the cost of BGR or less, for a
    consumer that works on gray only (the live tracker); the other sources hand out BGR whatever it says.
    """
    from tracker import source_files, source_live, source_rosbag

    text = str(spec).strip()
    if not text:
        raise SourceError("empty source: give a camera index, a device, a file, a folder, a URL or 'zenoh'")
    if topic is not None and not source_rosbag.is_recording(Path(text).expanduser()):
        raise SourceError(f"{text}: a topic ({topic}) only applies to a rosbag2 recording or an MCAP file")
    if text == "zenoh" or text.startswith("zenoh:"):
        return source_live.ZenohSource(text, text.partition(":")[2], size=size, options=zenoh_options, session=session,
                                       gray=gray)
    if text.lower().startswith(STREAM_SCHEMES):
        return source_live.CaptureSource(text, text, kind="stream", size=size, fps=fps)
    if text.isdigit() or text.startswith("/dev/video"):
        return source_live.CaptureSource(text, int(text) if text.isdigit() else text, kind="camera", size=size, fps=fps)
    path = Path(text).expanduser()
    if source_rosbag.is_recording(path):
        return source_rosbag.RosbagSource(text, topic, size=size, fps=fps)
    images = image_paths(text)
    if images is not None:
        stray = source_rosbag.storage_without_metadata(path)
        if not images and stray:
            raise SourceError(f"{text}: holds {', '.join(stray)} but no metadata.yaml: give the storage file itself "
                              f"({path / stray[0]}), or run `ros2 bag reindex {text}`")
        if not images:
            raise SourceError(f"{text}: no images ({', '.join(sorted(IMAGE_SUFFIXES))}) found there")
        return source_files.ImageSequence(text, images, size=size, fps=fps)
    if not path.exists():
        raise SourceError(f"{text}: no such file or directory (expected a camera index, /dev/videoN, a video, "
                          f"an image folder or glob, a rosbag2 recording or MCAP file, a stream URL, or "
                          f"'zenoh[:camera]')")
    return source_files.VideoFile(text, size=size, fps=fps)
