"""The overhead camera in the evaluation service: which frames each trial records, and a frame as an image.

Which camera: the service listens to one camera, ``[CAMERA/]camera/image_raw/compressed`` (``arena serve
--camera NAME``; default none, the key ``arena sim robot --camera``, ``arena sim camera`` and ``arena tracker
run --source zenoh`` use). One overhead camera sees the whole arena and the tracker tells its robots apart by
their markers, so every robot this service follows records that camera: each running trial stores the frames
captured while it runs (stamped at or after its start), under topic ``camera/image_raw/compressed`` (in the
MCAP export ``/NS/camera/image_raw/compressed``, beside the robot's other topics). Two arenas with a camera
each run a service each.

Recording (:class:`CameraRecorder`): per trial, frames thinned to ``rate`` per second of capture time (from the
trial's first frame, one slot a period; a frame up to a tenth of a period early for its slot is kept, so 30 fps
becomes exactly every third frame, and the long-run rate never exceeds ``rate``), stored as received (the CDR of
``sensor_msgs/CompressedImage``, the JPEG inside untouched) up to ``cap_bytes`` per trial; the first frame that
would pass the cap logs a ``camera_cap_reached`` event on the trial, and no further frame of that trial is
stored. A frame that does not decode as a JPEG or PNG CompressedImage is counted (``malformed``), never stored.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping
from dataclasses import dataclass

from evaluation.schemas import Message
from wire import codecs
from wire.codecs import DecodeError

log = logging.getLogger(__name__)

TOPIC = "camera/image_raw/compressed"  # the trial message topic (no namespace), as in the MCAP
CAP_EVENT = "camera_cap_reached"
DEFAULT_RATE = 10.0  # frames per second a trial records unless --record-camera says otherwise
DEFAULT_CAP_MB = 200.0  # MB (10^6 bytes) of camera frames one trial may store
_SLACK = 0.1  # of a period: how early a frame may come for its slot
_MAGIC = {b"\xff\xd8\xff": "image/jpeg", b"\x89PNG\r\n\x1a\n": "image/png"}


def image_of(raw: bytes) -> tuple[bytes, str, float]:
    """The image inside a CompressedImage: (bytes, media type, capture time); DecodeError unless it is a JPEG or
    PNG (judged by its first bytes: the ``format`` field is free text)."""
    data, t, fmt = codecs.decode_compressed_image(raw)
    for magic, media in _MAGIC.items():
        if data.startswith(magic):
            return data, media, t
    raise DecodeError(f"a CompressedImage of format {fmt[:32]!r} holding neither a JPEG nor a PNG")


@dataclass
class _Recording:
    due: float | None = None  # capture time of this trial's next slot (None: its first frame is due)
    frames: int = 0
    bytes: int = 0
    capped: bool = False


class CameraRecorder:
    """Hands each running trial its thinned share of the camera's frames, through the trial writer."""

    def __init__(self, writer, rate: float | None = DEFAULT_RATE, cap_bytes: int = int(DEFAULT_CAP_MB * 1e6)) -> None:
        if rate is not None and not rate > 0:
            raise ValueError(f"camera recording rate must be > 0 frames/s (or off), got {rate}")
        self.writer, self.rate, self.cap_bytes = writer, rate, cap_bytes
        self.period = 1.0 / rate if rate else 0.0
        self.malformed = 0
        self._lock = threading.Lock()
        self._trials: dict[int, _Recording] = {}

    def offer(self, running: Mapping[int, float], raw: bytes, t: float) -> None:
        """A frame captured at ``t``, for the running trials (``{trial id: start time}``)."""
        if self.rate is None:
            return
        slack = _SLACK * self.period
        with self._lock:
            for gone in self._trials.keys() - running.keys():
                del self._trials[gone]
            takers = []
            for trial_id, t0 in running.items():
                rec = self._trials.setdefault(trial_id, _Recording())
                if t < t0 or rec.capped or (rec.due is not None and t + slack < rec.due):
                    continue
                rec.due = t + self.period if rec.due is None else max(rec.due + self.period, t + self.period - slack)
                takers.append((trial_id, rec))
        if not takers:
            return
        try:
            image_of(raw)  # decoded once for every trial taking it, outside any lock
        except DecodeError as exc:
            self.malformed += 1
            if self.malformed == 1:
                log.warning("a camera frame was not stored: %s (further ones are counted silently)", exc)
            return
        with self._lock:
            stored, capped = [], []
            for trial_id, rec in takers:
                if rec.bytes + len(raw) > self.cap_bytes:
                    rec.capped = True
                    capped.append((trial_id, {"frames": rec.frames, "bytes": rec.bytes, "cap_bytes": self.cap_bytes,
                                              "t": t}))
                else:
                    rec.frames += 1
                    rec.bytes += len(raw)
                    stored.append(trial_id)
        for trial_id in stored:
            self.writer.message(trial_id, Message(t, TOPIC, codecs.COMPRESSED_IMAGE, raw))
        for trial_id, detail in capped:
            log.warning("trial %d: its camera recording reached the cap of %.0f MB after %d frames; later frames are "
                        "not stored", trial_id, self.cap_bytes / 1e6, detail["frames"])
            self.writer.event(trial_id, CAP_EVENT, detail)
