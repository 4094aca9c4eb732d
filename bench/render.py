"""Overhead renderer speed on one core: frames/s at 1280 x 720 and 1920 x 1080, effects off and all on.

"All on" = two moving robots (motion blur), one partly occluded, sensor noise, gain and a shadow band.
Targets, each computed from the measured rate: >= 30 frames/s at 1280 x 720 with everything on, and >= 30
frames/s at 1920 x 1080 with the effects off, as ``arena demo`` renders stage 3's 4 m arena (the virtual camera
renders without effects at its 30 Hz, 1080p for arenas of 3.9 m or more). Figures are medians of several
repeats; "on / off" is the all-on rate relative to the effects-off baseline measured in the same run.

    .venv/bin/python bench/render.py [--frames 200] [--repeats 5] [--world stage2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import table, write_section  # noqa: E402
from domain.camera import default_camera  # noqa: E402
from domain.world import load_world  # noqa: E402
from sim.render import OverheadRenderer, RenderOptions, RobotView, ShadowBand  # noqa: E402

TARGET_FPS = 30.0  # the virtual camera's rate
RESOLUTIONS = [(1280, 720), (1920, 1080)]
TARGET_EFFECTS = {(1280, 720): "on", (1920, 1080): "off"}  # which rate of each resolution must reach TARGET_FPS
EFFECTS = RenderOptions(exposure=0.03, noise_sigma=3.0, gain=0.9, shadow=ShadowBand(width=0.5, darkness=0.4))


def robots(effects: bool) -> list[RobotView]:
    velocity = (0.22, 1.0) if effects else (0.0, 0.0)
    return [RobotView((0.3, 0.2, 0.5), 0, velocity=velocity, occlusion=(0.0, 0.0, 0.4, 0.3) if effects else None),
            RobotView((-0.9, -0.7, 2.0), 1, velocity=velocity)]


def frames_per_second(renderer: OverheadRenderer, views: list[RobotView], frames: int, repeats: int) -> float:
    renderer.render(views)  # warm up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for i in range(frames):
            renderer.render(views, t=i / 30)
        rates.append(frames / (time.perf_counter() - start))
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--world", default="stage2")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    load = os.getloadavg()[0]
    world = load_world(args.world)
    rows = []
    for width, height in RESOLUTIONS:
        cam = default_camera(world, width, height)
        fps, build = {}, {}
        for name, options in (("off", RenderOptions()), ("on", EFFECTS)):
            start = time.perf_counter()
            renderer = OverheadRenderer(world, cam, options=options, seed=0)
            build[name] = time.perf_counter() - start
            fps[name] = frames_per_second(renderer, robots(name == "on"), args.frames, args.repeats)
        which = TARGET_EFFECTS[(width, height)]
        target = f"effects {which} >= {TARGET_FPS:.0f} fps: {'yes' if fps[which] >= TARGET_FPS else 'NO'}"
        rows.append([f"{width} x {height}", f"{fps['off']:.0f}", f"{fps['on']:.0f}", f"{fps['on'] / fps['off']:.2f}",
                     f"{build['on']:.2f}", target])
        print(f"{width}x{height}: off {fps['off']:.0f} fps, on {fps['on']:.0f} fps, static build {build['on']:.2f} s")
    command = f".venv/bin/python bench/render.py --frames {args.frames} --repeats {args.repeats} --world {args.world}"
    body = "\n\n".join([
        "## Overhead renderer (`sim/render.py`)",
        f"Frames/s on one core (`cv2.setNumThreads(1)`), world `{args.world}`, two robots, median of "
        f"{args.repeats} runs of {args.frames} frames, rendering only (the virtual camera's JPEG encoding is not "
        f"in it). *On*: motion blur, occlusion, noise sigma 3, gain 0.9, shadow band; *on / off* compares the two "
        f"rates of one run. Targets, computed from the measured rates: >= {TARGET_FPS:.0f} frames/s at 1280 x 720 "
        f"with all effects on; at 1920 x 1080 >= {TARGET_FPS:.0f} frames/s with the effects off, what `arena demo` "
        f"renders for stage 3's 4 m arena (its virtual camera renders without effects, at 1080p for arenas of "
        f"3.9 m or more). Load average at the start: {load:.2f} on {os.cpu_count()} cores shared with other work.",
        table(["resolution", "effects off (fps)", "all on (fps)", "on / off", "static build (s)", "meets target"],
              rows),
        f"Command: `{command}`",
    ])
    write_section("render", body)


if __name__ == "__main__":
    main()
