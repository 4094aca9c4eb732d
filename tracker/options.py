"""Command-line options that describe the tracked scene, shared by ``arena track`` and ``arena tracker run``."""

from __future__ import annotations

import argparse

import numpy as np

from tracker.config import TrackerConfig, parse_whitelist


def add_model_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scene", "the camera, the arena and the robots' markers")
    g.add_argument("--world", required=True, help="shipped world name (stage1..stage4) or a world YAML file")
    g.add_argument("--camera", required=True, metavar="CAMERA_INFO.yaml", help="camera model (ROS camera_info YAML)")
    g.add_argument("--floor", metavar="FLOOR.yaml",
                   help="floor homography from 'arena tracker calibrate-arena' (default: fitted to the world's "
                        "floor markers in the first frame)")
    g.add_argument("--robot", action="append", metavar="ID=NAMESPACE",
                   help="a tracked robot: its marker id and namespace (repeatable; default 0=tb3_1)")
    g.add_argument("--dictionary", default="DICT_4X4_50", help="robot marker dictionary (default %(default)s)")
    g.add_argument("--marker-size", type=float, default=0.12,
                   help="robot marker black-square side, m (default %(default)s)")
    g.add_argument("--marker-height", type=float, default=0.20,
                   help="robot marker height above the floor, m (default %(default)s)")
    g.add_argument("--marker-offset", default="0,0", metavar="X,Y",
                   help="marker centre in the robot frame (x ahead, y left), m (default %(default)s)")


def _pair(text: str, flag: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected two numbers X,Y") from None
    return x, y


def load_config(args: argparse.Namespace, first_image: np.ndarray | None = None) -> TrackerConfig:
    """The pipeline configuration the scene options describe (``first_image`` calibrates the floor when no
    ``--floor`` file is given)."""
    from domain.camera import CameraInfo
    from domain.world import load_world

    world = load_world(args.world)
    cam = CameraInfo.load(args.camera)
    if first_image is not None and (first_image.shape[1], first_image.shape[0]) != (cam.width, cam.height):
        raise ValueError(f"frames are {first_image.shape[1]}x{first_image.shape[0]} but {args.camera} describes a "
                         f"{cam.width}x{cam.height} camera")
    H = floor_homography(args.floor, world, cam, first_image)
    b = world.bounds
    return TrackerConfig(cam.K, cam.D, H, whitelist=parse_whitelist(args.robot), dictionary=args.dictionary,
                         marker_size=args.marker_size, marker_height=args.marker_height,
                         marker_offset=_pair(args.marker_offset, "--marker-offset"),
                         bounds=(b.xmin, b.xmax, b.ymin, b.ymax))


def floor_homography(path, world, cam, image: np.ndarray | None) -> np.ndarray:
    """Normalised-image -> floor homography: read from a calibrate-arena file, or fitted to ``image``."""
    from tracker import calibration

    if path:
        return calibration.load_floor(path).normalised_homography(cam)
    if image is None:
        raise ValueError("no --floor file and no frame to calibrate the floor from")
    return calibration.calibrate_floor(image, world, cam).normalised_homography(cam)
