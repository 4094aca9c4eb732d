"""Live frames: cameras and network streams through a grab thread, and CompressedImage frames over Zenoh.

Both keep only the newest frame (see :class:`LatestSlot`), so the consumer always works on the most recent
image and ``dropped`` counts the ones it was too slow for.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time

import cv2
import numpy as np

from tracker.sources import DISCONNECTED, MALFORMED, Frame, FrameSource, SourceError, SourceStatus

log = logging.getLogger(__name__)

STREAM_TIMEOUT_MS = 5000  # open and read timeouts of network streams
RETRY_S = 1.0  # how often a lost camera or stream is reopened
ZENOH_STALE_S = 2.0  # a Zenoh source with no frame for this long reports connected = False


class LatestSlot:
    """A one-item mailbox: ``put`` overwrites (counting what was never taken), ``take`` waits for an item."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item = None
        self._closed = False
        self.dropped = 0

    def put(self, item) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self._cond.notify_all()

    def take(self, timeout: float | None = None):
        """The newest item, or None after ``timeout`` seconds or once closed."""
        with self._cond:
            self._cond.wait_for(lambda: self._item is not None or self._closed, timeout)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class CaptureSource(FrameSource):
    """A camera (index or device path) or a network stream, read by a grab thread; reopened when lost."""

    live = True

    def __init__(self, spec: str, target: int | str, kind: str, size=None, fps: float | None = None,
                 retry_s: float = RETRY_S) -> None:
        self.kind = kind
        super().__init__(spec, size)
        self._target, self._fps, self._retry_s = target, fps, retry_s
        self._slot = LatestSlot()
        self._stop = threading.Event()
        self._open_now = False
        self._captured = 0
        cap = self._open()
        if cap is None:
            raise SourceError(f"{spec}: cannot open the {kind}" + (" (is it plugged in and not in use?)"
                                                                     if kind == "camera" else ""))
        self._thread = threading.Thread(target=self._grab, args=(cap,), name=f"grab {spec}", daemon=True)
        self._thread.start()

    def _open(self) -> cv2.VideoCapture | None:
        if self.kind == "camera":
            cap = cv2.VideoCapture(self._target)
            # MJPG first: most USB cameras deliver full resolution at full rate only compressed.
            cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*"MJPG"))
            if self.size:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
            if self._fps:
                cap.set(cv2.CAP_PROP_FPS, self._fps)
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        else:
            cap = cv2.VideoCapture(self._target, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, STREAM_TIMEOUT_MS,
                                                                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, STREAM_TIMEOUT_MS])
        if not cap.isOpened():
            cap.release()
            return None
        self._open_now = True
        return cap

    def _grab(self, cap: cv2.VideoCapture | None) -> None:
        try:
            while not self._stop.is_set():
                if cap is None:
                    cap = self._open()
                    if cap is None:
                        self._stop.wait(self._retry_s)
                        continue
                    log.info("%s: %s reopened", self.spec, self.kind)
                ok, image = cap.read()
                if self._stop.is_set():
                    break
                if not ok:
                    self._open_now = False
                    self.health.fault(DISCONNECTED, f"{self.spec}: the {self.kind} stopped delivering frames; "
                                                    f"reopening it every {self._retry_s:g} s")
                    cap.release()
                    cap = None
                    continue
                t = time.time()
                if self.accept(image, f"{self.spec}: frame {self._captured}"):
                    self._slot.put(Frame(image, t, self._captured))
                    self._captured += 1
        finally:
            if cap is not None:
                cap.release()

    @property
    def ended(self) -> bool:
        return self._stop.is_set()

    def read(self, timeout: float | None = None) -> Frame | None:
        frame = self._slot.take(timeout)
        if frame is not None:
            self.health.delivered()
        return frame

    def _connected(self) -> bool:
        return self._open_now and not self.ended

    def _dropped(self) -> int:
        return self._slot.dropped

    def close(self) -> None:
        self._stop.set()
        self._slot.close()
        self._thread.join(timeout=STREAM_TIMEOUT_MS / 1000 + 1)


class ZenohSource(FrameSource):
    """``sensor_msgs/CompressedImage`` frames on ``[camera/]camera/image_raw/compressed``; ``t`` = header stamp.

    The Zenoh callback only stores the newest payload; JPEG decoding happens in :meth:`read`, so frames the
    consumer never takes cost nothing. Malformed messages are counted by the subscriber. ``gray``: decode straight
    to one channel (H, W): the JPEG's luma as it is, without upsampling the chroma and converting it to BGR, half
    the CPU time or less (``bench/pipeline.py`` measures both); the tracker works on gray only."""

    kind = "zenoh"
    live = True

    def __init__(self, spec: str, camera: str = "", size=None, options=None, session=None, gray: bool = False) -> None:
        from wire import keys
        from wire.codecs import decode_compressed_image
        from wire.session import open_session
        from wire.subscriber import MalformedCounter, subscribe

        super().__init__(spec, size)
        try:
            self.key = keys.camera_image(camera)
        except ValueError as exc:
            raise SourceError(f"{spec}: {exc}") from None
        self._own_session = session is None
        self._decode_as = cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR
        self._session = session or open_session(options)
        self._malformed = MalformedCounter()
        self._slot = LatestSlot()
        self._lock = threading.Lock()
        self._received = 0
        self._last_arrival = float("-inf")
        self._closed = False
        try:
            self._sub = subscribe(self._session, self.key, decode_compressed_image, self._on_message, self._malformed)
        except Exception:
            if self._own_session:
                self._session.close()
            raise

    def _on_message(self, key: str, message: tuple[bytes, float, str]) -> None:
        data, stamp, _ = message
        with self._lock:
            index = self._received
            self._received += 1
            self._last_arrival = time.monotonic()
        self._slot.put((data, stamp, index))

    @property
    def ended(self) -> bool:
        return self._closed

    def read(self, timeout: float | None = None) -> Frame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._closed:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            item = self._slot.take(left)
            if item is None:
                return None
            data, stamp, index = item
            image = cv2.imdecode(np.frombuffer(data, np.uint8), self._decode_as)
            if self.accept(image, f"{self.key}: frame {index}"):
                self.health.delivered()
                return Frame(image, stamp, index)
        return None

    def status(self) -> SourceStatus:
        status = super().status()
        malformed = self._malformed.total()
        return dataclasses.replace(status, faults={**status.faults, MALFORMED: malformed}) if malformed else status

    def _connected(self) -> bool:
        with self._lock:
            return not self._closed and time.monotonic() - self._last_arrival < ZENOH_STALE_S

    def _dropped(self) -> int:
        return self._slot.dropped

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._slot.close()
        self._sub.undeclare()
        if self._own_session:
            self._session.close()
