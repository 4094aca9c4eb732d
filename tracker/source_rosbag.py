"""Recorded ROS 2 topics: rosbag2 recordings (MCAP or SQLite storage) and bare MCAP files, read with rosbags.

A recording is a rosbag2 directory (one holding ``metadata.yaml``), or one storage file: ``.mcap`` (what
``ros2 bag record -s mcap`` writes, and the evaluation service's trial exports, ``GET
/api/trials/{id}/export.mcap``: plain MCAP files of profile ``ros2`` with CDR messages, which rosbags reads
without a ``metadata.yaml``) or ``.db3`` (a rosbag2 SQLite file). :class:`Recording` opens one and resolves
topic names; :class:`RosbagSource` hands out the frames of one image topic (``sensor_msgs/Image`` or
``sensor_msgs/CompressedImage``, see :mod:`tracker.ros_images`), every frame in recorded order.

Topic names: ``/camera/image_raw/compressed`` names that topic; a relative name (no leading ``/``) that is not
a top-level topic names the one topic it ends, so ``camera/image_raw/compressed`` finds a trial export's
``/tb3_1/camera/image_raw/compressed``. With no topic given, the recording's only image topic is read.

``Frame.t`` is the message's header stamp: the capture time the camera driver stamped, which is what the
tracker's filter and the live node (stamping ``tracked_pose``) use. The log time is when the recorder got
the message, after transport and compression delays that jitter by milliseconds (and, for a bag recorded
on another machine, on that machine's clock), so it is used only for a message whose stamp is zero
(a driver that never stamps).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

from tracker.ros_images import UnsupportedEncoding, compressed_to_bgr, raw_to_bgr, supported
from tracker.sources import CORRUPT, MALFORMED, TRUNCATED, Frame, FrameSource, SourceError
from wire.codecs import COMPRESSED_IMAGE, IMAGE, DecodeError, decode_compressed_image, decode_image

IMAGE_TYPES = (COMPRESSED_IMAGE, IMAGE)
STORAGE_SUFFIXES = (".mcap", ".db3")
MCAP_MAGIC = b"\x89MCAP0\r\n"
DEFAULT_FPS = 30.0  # frame rate when a topic has one message (the rate is only the annotated video's)
RATE_SAMPLE = 16  # messages read ahead to measure a topic's frame rate
REPAIR = ("an MCAP a crash left unclosed is repaired by `mcap recover FILE -o fixed.mcap`, a rosbag2 "
          "directory without metadata.yaml by `ros2 bag reindex DIR`")


def is_recording(path: Path) -> bool:
    """Whether ``path`` names a rosbag2 directory, an MCAP file or a rosbag2 SQLite file."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    if not path.is_file():
        return False
    if path.suffix.lower() in STORAGE_SUFFIXES:
        return True
    with path.open("rb") as f:
        return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC


def storage_without_metadata(path: Path) -> list[str]:
    """The rosbag2 storage files of a directory that has no metadata.yaml (for a clearer error)."""
    if not path.is_dir() or (path / "metadata.yaml").exists():
        return []
    return sorted(p.name for p in path.iterdir() if p.suffix.lower() in STORAGE_SUFFIXES)


class Recording:
    """An open rosbag2 recording or MCAP file: its topics and their messages; use as a context manager."""

    def __init__(self, spec: str) -> None:
        from rosbags.rosbag2 import Reader

        self.spec = spec
        path = Path(spec).expanduser()
        if path.is_file() and path.suffix.lower() not in STORAGE_SUFFIXES:
            raise SourceError(f"{spec}: an MCAP file without the .mcap suffix: rename it to {path.name}.mcap")
        try:
            self._reader = Reader(path)
            self._reader.open()
        except Exception as exc:  # rosbags raises ReaderError, but also asserts and struct errors on damage
            raise SourceError(f"{spec}: cannot read the recording ({type(exc).__name__}: {exc}); if a crash cut "
                              f"it short (truncated or damaged?), {REPAIR}") from None
        self.connections = list(self._reader.connections)

    def types(self) -> dict[str, str]:
        """Topic -> message type (topics of several types list them joined by '|')."""
        out: dict[str, list[str]] = {}
        for c in self.connections:
            types = out.setdefault(c.topic, [])
            if c.msgtype not in types:
                types.append(c.msgtype)
        return {topic: "|".join(types) for topic, types in sorted(out.items())}

    def count(self, topic: str) -> int:
        return sum(c.msgcount for c in self.connections if c.topic == topic)

    def describe(self, details: dict[str, str] | None = None) -> str:
        """One line naming every topic with its type, message count and ``details`` (e.g. an encoding)."""
        if not self.connections:
            return "no topics at all"
        parts = []
        for topic, msgtype in self.types().items():
            extra = f", {details[topic]}" if details and topic in details else ""
            parts.append(f"{topic} ({msgtype}, {self.count(topic)} messages{extra})")
        return "topics " + ", ".join(parts)

    def resolve(self, name: str | None, types: tuple[str, ...], what: str, flag: str) -> str:
        """The topic ``name`` means (see the module docstring), which must carry one of ``types``."""
        candidates = [t for t, m in self.types().items() if set(m.split("|")) & set(types)]
        if name is None:
            if len(candidates) == 1:
                return candidates[0]
            many = f"{len(candidates)} {what} topics: choose one with {flag}" if candidates else f"no {what} topic"
            raise SourceError(f"{self.spec}: {many}; the recording holds {self.describe(self.details())}")
        full = name if name.startswith("/") else "/" + name
        found = full if full in self.types() else name if name in self.types() else None
        if found is None and not name.startswith("/"):
            ending = [t for t in self.types() if t.endswith("/" + name)]
            found = ending[0] if len(ending) == 1 else None
        if found is None:
            raise SourceError(f"{self.spec}: no topic {name}; the recording holds {self.describe(self.details())}")
        if found not in candidates:
            raise SourceError(f"{self.spec}: topic {found} carries {self.types()[found]}, not "
                              f"{' or '.join(types)}; the recording holds {self.describe(self.details())}")
        return found

    def messages(self, topic: str, types: tuple[str, ...]) -> Iterator[tuple[str, int, bytes]]:
        """(message type, log time ns, CDR payload) of ``topic``'s messages of ``types``, in recorded order."""
        connections = [c for c in self.connections if c.topic == topic and c.msgtype in types]
        if not connections:  # rosbags reads every topic when given none
            return
        for connection, log_ns, data in self._reader.messages(connections):
            yield connection.msgtype, log_ns, data

    def details(self) -> dict[str, str]:
        """The encoding (raw) or format (compressed) of each image topic's first message."""
        out = {}
        for topic, msgtype in self.types().items():
            if not set(msgtype.split("|")) & set(IMAGE_TYPES):
                continue
            try:
                first = next(self.messages(topic, IMAGE_TYPES), None)
                if first is not None:
                    out[topic] = _encoding(first[0], first[2])
            except Exception:  # noqa: BLE001 - a listing for an error message; a bad message is not the error
                out[topic] = "undecodable"
        return out

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _encoding(msgtype: str, payload: bytes) -> str:
    if msgtype == IMAGE:
        return f"encoding {decode_image(payload).encoding}"
    return f"format {decode_compressed_image(payload)[2] or '(empty)'}"


class RosbagSource(FrameSource):
    """Every frame of one image topic of a recording; ``t`` = header stamp (log time where that is zero).

    Malformed messages count as ``malformed message``, undecodable images as ``corrupt frame``, a recording
    that ends in damage as ``truncated``; an unsupported encoding is refused at the first frame."""

    kind = "rosbag"

    def __init__(self, spec: str, topic: str | None = None, size=None, fps: float | None = None) -> None:
        super().__init__(spec, size)
        self._closed = False
        self._recording = Recording(spec)
        try:
            self.topic = self._recording.resolve(topic, IMAGE_TYPES, "image", "--topic")
            self.frame_count = self._recording.count(self.topic)
            if self.frame_count == 0:
                raise SourceError(f"{spec}: topic {self.topic} holds no messages")
            self._index = 0
            self._done = False
            messages = self._guarded(self._recording.messages(self.topic, IMAGE_TYPES))
            ahead = list(itertools.islice(messages, RATE_SAMPLE))  # the topic's own rate, from its log times
            span = (ahead[-1][1] - ahead[0][1]) * 1e-9 if ahead else 0.0
            rate = (len(ahead) - 1) / span if span > 0 else DEFAULT_FPS
            self.fps = float(fps or rate)
            self._messages = itertools.chain(ahead, messages)
            self._pending = self._next_frame(first=True)
        except BaseException:
            self._recording.close()
            raise

    @property
    def ended(self) -> bool:
        return self._done and self._pending is None

    def read(self, timeout: float | None = None) -> Frame | None:
        frame, self._pending = self._pending, None
        if frame is None and not self._done:
            frame = self._next_frame()
        if frame is None:
            self.close()
            return None
        self.health.delivered()
        return frame

    def _next_frame(self, first: bool = False) -> Frame | None:
        while not self._done:
            item = next(self._messages, None)
            if item is None:
                self._done = True
                break
            msgtype, log_ns, payload = item
            index = self._index
            self._index += 1
            where = f"{self.spec}: {self.topic} frame {index}"
            try:
                image, stamp = self._decode(msgtype, payload)
            except DecodeError as exc:
                self.health.fault(MALFORMED, f"{where}: {exc}")
                continue
            except UnsupportedEncoding as exc:
                if first:
                    raise SourceError(f"{self.spec}: {exc} on {self.topic} is not supported (supported: "
                                      f"{supported()}); the recording holds "
                                      f"{self._recording.describe(self._recording.details())}") from None
                self.health.fault(CORRUPT, f"{where}: {exc} is not supported")
                continue
            if self.accept(image, where):
                return Frame(image, stamp if stamp > 0 else log_ns * 1e-9, index)
        return None

    def _guarded(self, messages: Iterator) -> Iterator:
        """``messages`` until the recording ends, or ends in damage (counted; what was read is kept)."""
        read = 0
        try:
            for item in messages:
                read += 1
                yield item
        except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors on a damaged file
            self.health.fault(TRUNCATED, f"{self.spec}: {self.topic} ends in damage after {read} of "
                                         f"{self.frame_count} messages ({type(exc).__name__}: {exc})")

    @staticmethod
    def _decode(msgtype: str, payload: bytes):
        if msgtype == IMAGE:
            raw = decode_image(payload)
            return raw_to_bgr(raw), raw.t
        data, stamp, fmt = decode_compressed_image(payload)
        return compressed_to_bgr(data, fmt), stamp

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._done = True
            self._pending = None
            self._recording.close()
