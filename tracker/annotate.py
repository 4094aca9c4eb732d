"""A video of the tracker's view: each robot's marker outline, id and state, and its recent trail.

What is drawn comes from the poses the pipeline output (projected back into the frame), so the video
shows what was published, not what the detector happened to see.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from tracker.filter import COASTING, TRACKING
from tracker.pipeline import RobotPose, TrackerPipeline

COLOURS = {TRACKING: (60, 200, 60), COASTING: (0, 200, 255)}  # BGR
LOST_COLOUR = (60, 60, 230)


class Annotator:
    """Writes annotated frames to ``path`` (MP4, opened at the first frame's size)."""

    def __init__(self, path: str | Path, pipeline: TrackerPipeline, fps: float = 30.0, trail: int = 120) -> None:
        self.path = Path(path)
        self.pipeline = pipeline
        self.fps = fps
        self._trails: dict[str, deque] = {}
        self._trail = trail
        self._writer: cv2.VideoWriter | None = None

    def _open(self, width: int, height: int) -> cv2.VideoWriter:
        writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (width, height))
        if not writer.isOpened():
            raise ValueError(f"{self.path}: cannot write an MP4 video there")
        return writer

    def draw(self, image: np.ndarray, poses: list[RobotPose]) -> np.ndarray:
        """Draw ``poses`` on a copy of ``image``, append it to the video and return it."""
        canvas = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
        floor = self.pipeline.floor
        lost = []
        for p in poses:
            trail = self._trails.setdefault(p.namespace, deque(maxlen=self._trail))
            if not p.valid:
                lost.append(p.namespace)
                trail.append(None)
                continue
            trail.append(floor.plane_to_image([[p.x, p.y]], 0.0)[0])
            colour = COLOURS.get(p.state, LOST_COLOUR)
            corners = self.pipeline.measurer.marker_corners(p.x, p.y, p.yaw)
            cv2.polylines(canvas, [np.round(corners).astype(np.int32)], True, colour, 2, cv2.LINE_AA)
            tip = self.pipeline.measurer.marker_corners(p.x + 0.1 * math.cos(p.yaw), p.y + 0.1 * math.sin(p.yaw), p.yaw)
            centre, ahead = corners.mean(axis=0), tip.mean(axis=0)
            cv2.arrowedLine(canvas, tuple(np.round(centre).astype(int)), tuple(np.round(ahead).astype(int)), colour, 2,
                            cv2.LINE_AA, tipLength=0.3)
            label = f"{p.namespace} #{p.marker_id} {p.state} {p.confidence:.2f}"
            at = (int(corners[:, 0].max()) + 6, int(corners[:, 1].mean()) + 4)  # right of the marker
            cv2.putText(canvas, label, at, cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
        for points in self._trails.values():
            run = []
            for pt in [*points, None]:  # a lost stretch breaks the trail
                if pt is not None:
                    run.append(pt)
                    continue
                if len(run) > 1:
                    cv2.polylines(canvas, [np.round(run).astype(np.int32)], False, (255, 160, 0), 1, cv2.LINE_AA)
                run = []
        if lost:
            cv2.putText(canvas, "lost: " + ", ".join(lost), (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, LOST_COLOUR, 2,
                        cv2.LINE_AA)
        if self._writer is None:
            self._writer = self._open(canvas.shape[1], canvas.shape[0])
        self._writer.write(canvas)
        return canvas

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
