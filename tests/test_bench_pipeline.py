"""bench/pipeline.py's count of the frames that gave no pose, by cause, from the tracker's own counters."""

from __future__ import annotations

import sys

import pytest
from helpers import REPO

if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bench.pipeline_probe import count_frames  # noqa: E402


def status(stamp: float, tracking: int, coasting: int, lost: int, dropped: int, corrupt: int = 0) -> dict:
    """A tracker status as tracker/node.py publishes it, after the frame captured at ``stamp``."""
    return {"stamp": stamp, "frames_by_state": {"tracking": tracking, "coasting": coasting, "lost": lost},
            "source": {"dropped": dropped, "faults": {"corrupt frame": corrupt} if corrupt else {}}}


def test_every_frame_of_the_window_is_accounted_for_between_the_statuses_about_its_ends():
    frames = [i / 10 for i in range(20)]  # 2 s at 10 Hz
    # frames 5..15 after the status about frame 4: 2 dropped (7, 8), 1 lost (9: no pose), 1 coasting (10)
    poses = [t for i, t in enumerate(frames) if i not in (7, 8, 9)]
    statuses = [status(0.2, 3, 0, 0, 0), status(0.4, 5, 0, 0, 0), status(1.1, 8, 1, 1, 2),
                status(1.5, 12, 1, 1, 2), status(1.9, 16, 1, 1, 2)]
    count = count_frames(statuses, frames, poses, start=0.5, end=1.5)
    assert (count.published, count.posed, count.without_pose) == (11, 8, 3)  # frames 5..15
    assert (count.dropped, count.lost, count.unreadable, count.coasting, count.processed) == (2, 1, 0, 1, 9)
    assert count.unexplained == 0 and count.seconds == pytest.approx(1.1)
    assert "3 without a pose: 2 dropped" in count.describe()


def test_a_frame_nobody_counted_is_unexplained_and_a_window_without_statuses_is_refused():
    frames = [i / 10 for i in range(10)]
    statuses = [status(0.1, 2, 0, 0, 0), status(0.9, 9, 0, 0, 0)]
    count = count_frames(statuses, frames, [t for t in frames if t != 0.5], start=0.2, end=0.9)
    assert (count.published, count.without_pose, count.unexplained) == (8, 1, 1)
    with pytest.raises(RuntimeError, match="no tracker status before"):
        count_frames(statuses, frames, frames, start=0.05, end=0.9)
