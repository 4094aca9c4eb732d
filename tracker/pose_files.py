"""CSV files of tracked poses and of ground truth, one row per frame and robot.

* poses (``arena track --out``): ``frame, t, robot, x, y, yaw, valid, state, confidence``; a lost robot's
  row has empty x, y, yaw and valid = 0.
* ground truth (written by the simulator's renderer via :class:`TruthWriter`, read by ``--truth``):
  ``frame, t, robot, x, y, yaw[, visible]``; ``visible`` (default 1) is 0 for a frame where the robot's
  marker cannot be seen (occluded, out of view), so detection rates count only frames where it could be.

Lengths in metres, yaw in radians, t in seconds.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from tracker.pipeline import RobotPose

POSE_FIELDS = ["frame", "t", "robot", "x", "y", "yaw", "valid", "state", "confidence"]
TRUTH_FIELDS = ["frame", "t", "robot", "x", "y", "yaw", "visible"]


@dataclass(frozen=True)
class TruthRow:
    frame: int
    t: float
    robot: str
    x: float
    y: float
    yaw: float
    visible: bool = True


class _Writer:
    fields: list[str]

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: IO[str] = self.path.open("w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(self.fields)

    def close(self) -> None:
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _num(value: float, digits: int = 6) -> str:
    return "" if not math.isfinite(value) else f"{value:.{digits}f}"


class PoseWriter(_Writer):
    fields = POSE_FIELDS

    def write(self, frame: int, poses: list[RobotPose]) -> None:
        for p in poses:
            self._csv.writerow([frame, f"{p.t:.6f}", p.namespace, _num(p.x), _num(p.y), _num(p.yaw),
                                int(p.valid), p.state, f"{p.confidence:.3f}"])


class TruthWriter(_Writer):
    """The renderer's ground truth: call ``write`` once per frame and robot."""

    fields = TRUTH_FIELDS

    def write(self, frame: int, t: float, robot: str, x: float, y: float, yaw: float, visible: bool = True) -> None:
        self._csv.writerow([frame, f"{t:.6f}", robot, _num(x), _num(y), _num(yaw), int(visible)])


def _rows(path: Path, required: list[str]):
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in required if c not in (reader.fieldnames or [])]
            if missing:
                raise ValueError(f"{path}: missing column(s) {', '.join(missing)} (expected {', '.join(required)})")
            yield from enumerate(reader, start=2)
    except OSError as exc:
        raise FileNotFoundError(f"{path}: cannot read: {exc.strerror}") from None


def read_truth(path: str | Path) -> list[TruthRow]:
    path = Path(path)
    out = []
    for line, row in _rows(path, TRUTH_FIELDS[:6]):
        try:
            out.append(TruthRow(int(row["frame"]), float(row["t"]), row["robot"], float(row["x"]), float(row["y"]),
                                float(row["yaw"]), row.get("visible", "1") not in ("0", "false", "False")))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}:{line}: bad ground-truth row {dict(row)}: {exc}") from None
    return out


def read_poses(path: str | Path) -> list[tuple[int, RobotPose]]:
    """(frame, pose) rows of a poses CSV (marker ids are not stored: -1)."""
    path = Path(path)
    out = []
    for line, row in _rows(path, POSE_FIELDS[:7]):
        try:
            xyz = [float(row[k]) if row[k] else math.nan for k in ("x", "y", "yaw")]
            out.append((int(row["frame"]), RobotPose(row["robot"], -1, float(row["t"]), *xyz, row["valid"] == "1",
                                                     row.get("state") or "", float(row.get("confidence") or 0.0))))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}:{line}: bad pose row {dict(row)}: {exc}") from None
    return out
