"""Offline replay: run the tracking pipeline over a recording, write the poses, score them against truth.

``arena track`` is this module's command; :func:`replay` is the same loop for tests and benchmarks. The
live node (``tracker/node.py``) feeds the very same :class:`~tracker.pipeline.TrackerPipeline`, so a
recording replayed here gives the poses the node published when it saw those frames.
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from tracker.pipeline import RobotPose, TrackerPipeline


def _unpack(item) -> tuple[np.ndarray, float, int]:
    """A ``tracker.sources.Frame`` or an ``(image, t, index)`` tuple."""
    if hasattr(item, "image"):
        return item.image, float(item.t), int(item.index)
    image, t, index = item
    return image, float(t), int(index)


def replay(frames: Iterable, pipeline: TrackerPipeline, writer=None, annotator=None) -> list[tuple[int, RobotPose]]:
    """Track every frame in order; returns (frame index, pose) for each frame and whitelisted robot.

    ``writer``: a :class:`tracker.pose_files.PoseWriter` (rows are written as they come, so a long
    recording's poses survive an interruption); ``annotator``: a :class:`tracker.annotate.Annotator`.
    """
    out: list[tuple[int, RobotPose]] = []
    for item in frames:
        image, t, index = _unpack(item)
        poses = pipeline.process(image, t)
        if writer is not None:
            writer.write(index, poses)
        if annotator is not None:
            annotator.draw(image, poses)
        out.extend((index, p) for p in poses)
    return out


SOURCE_HELP = """\
SOURCE is one of:
  run.mp4                   a video file (t: the video's timestamps)
  frames/, 'frames/*.png'   an image folder or glob, natural order (t: index / --fps)
  bag/                      a rosbag2 recording: a directory with metadata.yaml, MCAP or SQLite storage
  run.mcap, run.db3         one rosbag2 storage file, or an MCAP file such as an arena trial export
                            (GET /api/trials/ID/export.mcap), which re-tracks a stored trial
Recordings: --topic picks the image topic (sensor_msgs/CompressedImage jpeg/png, or sensor_msgs/Image
rgb8, bgr8, rgba8, bgra8, mono8, mono16, bayer_*8), default the recording's only image topic; a relative
name such as camera/image_raw/compressed also finds /tb3_1/camera/image_raw/compressed. t is each message's
header stamp (the capture time). --truth-topic scores against a nav_msgs/Odometry or
geometry_msgs/PoseStamped topic of the same recording, interpolated at each frame's stamp.
"""


def add_track_command(subparsers) -> argparse.ArgumentParser:
    """``arena track``: called by ``tracker/cli.py`` with the top-level subparsers."""
    from tracker.options import add_model_args

    p = subparsers.add_parser(
        "track", help="track robots in a recording (video, image folder, rosbag2 or MCAP) and write their poses",
        description="Offline replay of the overhead tracker: one CSV row per frame and robot; with --truth or\n"
                    "--truth-topic an accuracy report, with --annotate a video with the detections drawn on.",
        epilog=SOURCE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", required=True, metavar="SOURCE",
                   help="a video file, an image folder or glob, a rosbag2 recording or an MCAP/.db3 file (below)")
    p.add_argument("--topic", metavar="TOPIC", help="image topic of a recording (default: its only image topic)")
    add_model_args(p)
    p.add_argument("--out", required=True, metavar="POSES.csv", help="where to write the poses")
    truth = p.add_mutually_exclusive_group()
    truth.add_argument("--truth", metavar="TRUTH.csv",
                       help="ground truth (frame, t, robot, x, y, yaw[, visible]) to score against")
    truth.add_argument("--truth-topic", action="append", metavar="[NS=]TOPIC",
                       help="a recording's Odometry or PoseStamped topic to score against (repeatable, one per "
                            "robot; NS= names the robot when the topic's namespace does not)")
    p.add_argument("--annotate", metavar="OUT.mp4", help="write a video with detections, ids and trails drawn on")
    p.add_argument("--fps", type=float, help="frame rate of an image sequence (default 30) or a video without one")
    p.set_defaults(func=run_track)
    return p


def _truth_tracks(args: argparse.Namespace) -> list:
    """The ``--truth-topic`` tracks, read before tracking so a bad topic fails at once."""
    from tracker import truth_topic
    from tracker.config import parse_whitelist
    from tracker.source_rosbag import is_recording

    if not args.truth_topic:
        return []
    if not is_recording(Path(args.source).expanduser()):
        raise ValueError(f"--truth-topic needs a rosbag2 recording or MCAP file as --source, not {args.source}")
    robots = list(parse_whitelist(args.robot).values())
    return [truth_topic.read_track(args.source, robot, topic) for robot, topic in truth_topic.parse(args.truth_topic, robots)]


def _score_against_topics(poses: list[tuple[int, RobotPose]], tracks: list):
    """The accuracy report over the frames each robot's truth topic covers, and a line per topic."""
    from tracker.accuracy import compare

    frames = {index: pose.t for index, pose in poses}
    rows, lines = [], []
    for track in tracks:
        mine = track.rows(frames)
        rows += mine
        lines.append(f"truth {track.robot}: {track.topic} ({track.msgtype}, {len(track.t)} poses"
                     f"{f', {track.malformed} malformed' if track.malformed else ''}): {len(mine)} of {len(frames)} "
                     f"frames scored")
    keys = {(row.frame, row.robot) for row in rows}
    return compare([(f, p) for f, p in poses if (f, p.namespace) in keys], rows), lines


def run_track(args: argparse.Namespace) -> int:
    from tracker.accuracy import compare
    from tracker.annotate import Annotator
    from tracker.options import load_config
    from tracker.pose_files import PoseWriter, read_truth
    from tracker.sources import open_source

    truth = read_truth(args.truth) if args.truth else None  # fail on bad truth before tracking
    tracks = _truth_tracks(args)
    with open_source(args.source, fps=args.fps, topic=args.topic) as source:
        frames = iter(source)
        first = next(frames, None)
        if first is None:
            raise ValueError(f"{args.source}: no readable frames")
        config = load_config(args, first.image)
        pipeline = TrackerPipeline(config)
        fps = getattr(source, "fps", None) or args.fps or 30.0  # recordings know their rate
        annotator = Annotator(args.annotate, pipeline, fps=fps) if args.annotate else None
        try:
            with PoseWriter(args.out) as writer:
                poses = replay(itertools.chain([first], frames), pipeline, writer, annotator)
        finally:
            if annotator is not None:
                annotator.close()
        faults = source.status().faults
    frames_seen = len({index for index, _ in poses})
    print(f"tracked {frames_seen} frames -> {Path(args.out)}")
    status = pipeline.status()
    print(f"found by: {status['found_by']}; faults: {status['faults'] or 'none'}"
          + (f"; source faults: {faults}" if faults else ""))
    if truth is not None:
        print(compare(poses, truth).text())
    if tracks:
        report, lines = _score_against_topics(poses, tracks)
        print("\n".join([*lines, report.text()]))
    return 0
