"""``arena track`` (offline replay) and ``arena tracker calibrate-camera | calibrate-arena | run``.

``arena track`` and ``arena tracker run`` are declared next to their handlers (:mod:`tracker.replay`,
:mod:`tracker.node`); the calibration handlers import their modules only when they run.
"""

from __future__ import annotations

import argparse
import itertools
import sys


def _squares(text: str) -> tuple[int, int]:
    across, sep, down = text.lower().partition("x")
    if not (sep and across.isdigit() and down.isdigit()):
        raise argparse.ArgumentTypeError(f"expected COLUMNSxROWS of squares, e.g. 7x5, got {text!r}")
    return int(across), int(down)


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def register(subparsers) -> None:
    from tracker.node import add_run_command
    from tracker.replay import add_track_command

    add_track_command(subparsers)
    parser = subparsers.add_parser("tracker", help="overhead-camera tracker: calibration and the live node",
                                   description="Calibrate the overhead camera and the floor, or run the live tracker.")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)
    sub = parser.add_subparsers(dest="tracker_command", metavar="COMMAND")
    _add_calibrate_camera(sub)
    _add_calibrate_arena(sub)
    add_run_command(sub)


def _add_calibrate_camera(sub) -> None:
    p = sub.add_parser("calibrate-camera", help="camera intrinsics from ChArUco board images or video",
                       description="Detect a ChArUco board in every image (or every N-th video frame) and write "
                                   "the camera model as a ROS camera_info YAML with its reprojection RMS.")
    p.add_argument("source", help="board images: a folder, a glob such as 'calib/*.png', a video file, a rosbag2 "
                                  "recording or MCAP file, or a camera")
    p.add_argument("--topic", metavar="TOPIC", help="image topic of a recording (default: its only image topic)")
    p.add_argument("-o", "--out", required=True, help="camera_info YAML to write")
    p.add_argument("--squares", type=_squares, default=(7, 5), metavar="CxR", help="squares across x down (default 7x5)")
    p.add_argument("--square-size", type=_positive, default=0.04, metavar="M", help="square side, metres (default 0.04)")
    p.add_argument("--marker-size", type=_positive, default=0.03, metavar="M", help="marker side, metres (default 0.03)")
    p.add_argument("--dictionary", default="DICT_5X5_100", help="ArUco dictionary of the board (default DICT_5X5_100)")
    p.add_argument("--every", type=int, default=1, metavar="N", help="use every N-th frame of a video (default 1)")
    p.add_argument("--max-frames", type=int, default=2000, metavar="N", help="read at most N frames (default 2000)")
    p.add_argument("--min-views", type=int, default=6, metavar="N", help="views with the board needed (default 6)")
    p.add_argument("--max-views", type=int, default=40, metavar="N", help="views used at most, spread evenly (default 40)")
    p.add_argument("--k3", action="store_true", help="also estimate k3 (wide-angle lenses); default k3 = 0")
    p.add_argument("--name", default="camera", help="camera_name in the file (default camera)")
    p.set_defaults(func=_calibrate_camera)


def _add_calibrate_arena(sub) -> None:
    p = sub.add_parser("calibrate-arena", help="floor homography from the world's floor markers",
                       description="Detect the world file's floor reference markers in an image (or the first "
                                   "frames of a source), undistort them with the camera model and write the "
                                   "homography from undistorted pixels to floor metres, with its residual.")
    p.add_argument("source", help="an image, an image folder or glob, a video, a rosbag2 recording or MCAP file, a "
                                  "camera, a stream URL or 'zenoh[:camera]'")
    p.add_argument("--topic", metavar="TOPIC", help="image topic of a recording (default: its only image topic)")
    p.add_argument("--camera", required=True, metavar="YAML", help="camera_info YAML of this camera")
    p.add_argument("--world", required=True, help="shipped world name (e.g. stage2) or world YAML path")
    p.add_argument("-o", "--out", required=True, help="floor calibration YAML to write")
    p.add_argument("--frames", type=int, default=5, metavar="N", help="median corners over the first N frames (default 5)")
    p.add_argument("--max-residual-mm", type=_positive, default=10.0, metavar="MM",
                   help="refuse when the residual RMS exceeds this (default 10)")
    from wire.options import add_zenoh_args

    add_zenoh_args(p)
    p.set_defaults(func=_calibrate_arena)


def _frames(source, every: int = 1, limit: int | None = None):
    """The images of ``source``, every ``every``-th, at most ``limit`` read."""
    images = (frame.image for frame in source)
    return itertools.islice(images, 0, limit, max(1, every))


def _print_faults(source) -> None:
    status = source.status()
    if status.faults:
        print(f"source faults: {status.faults} (last: {status.last_fault})", file=sys.stderr)


def _calibrate_camera(args: argparse.Namespace) -> int:
    from tracker.charuco import CharucoBoardSpec, calibrate_camera, write_camera_info
    from tracker.sources import open_source

    spec = CharucoBoardSpec(squares=args.squares, square_size=args.square_size, marker_size=args.marker_size,
                            dictionary=args.dictionary)
    with open_source(args.source, topic=args.topic) as source:
        if source.live:
            raise ValueError(f"{args.source}: record the board views first (images or a video), then calibrate")
        result = calibrate_camera(_frames(source, args.every, args.max_frames), spec, min_views=args.min_views,
                                  max_views=args.max_views, fix_k3=not args.k3, name=args.name)
        _print_faults(source)
    write_camera_info(result, args.out)
    K, D = result.camera.K, result.camera.D
    print(f"{args.out}: {result.camera.width}x{result.camera.height}, {result.views} views "
          f"({result.skipped} without a usable board), reprojection RMS {result.rms_px:.3f} px")
    print(f"  fx {K[0, 0]:.1f}  fy {K[1, 1]:.1f}  cx {K[0, 2]:.1f}  cy {K[1, 2]:.1f}  D {[round(float(v), 5) for v in D]}")
    return 0


def _calibrate_arena(args: argparse.Namespace) -> int:
    from domain.camera import CameraInfo
    from domain.world import load_world
    from tracker.calibration import calibrate_floor
    from tracker.sources import open_source
    from wire.options import zenoh_options

    camera = CameraInfo.load(args.camera)
    world = load_world(args.world)
    with open_source(args.source, size=(camera.width, camera.height), zenoh_options=zenoh_options(args),
                     topic=args.topic) as source:
        frames = _first_frames(source, args.frames)
        _print_faults(source)
    result = calibrate_floor(frames, world, camera, max_residual_mm=args.max_residual_mm)
    result.save(args.out)
    print(f"{args.out}: world {world.name}, markers {list(result.markers)} in {result.frames} frame(s), "
          f"residual RMS {result.residual_rms_mm:.1f} mm (max {result.residual_max_mm:.1f} mm)")
    return 0


def _first_frames(source, count: int, timeout_s: float = 10.0) -> list:
    """Up to ``count`` frames; a live source that delivers none within ``timeout_s`` is an error."""
    frames = []
    while len(frames) < max(1, count) and not source.ended:
        frame = source.read(timeout=timeout_s)
        if frame is None:
            break
        frames.append(frame.image)
    if not frames:
        status = source.status()
        detail = f" ({status.last_fault})" if status.last_fault else ""
        raise ValueError(f"{source.spec}: no usable frame{detail}")
    return frames
