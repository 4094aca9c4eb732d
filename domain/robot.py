"""The TurtleBot3 Burger's footprint and velocity limits: the one definition of how much floor the robot
covers and how fast it can go.

The footprint is a disk of :data:`FOOTPRINT_RADIUS` around the robot centre (the Burger's ``robot_radius``
in its nav2 parameters, ``turtlebot3_navigation2/param/burger.yaml``). The simulator moves that disk and
stops it on contact; the evaluation service judges a collision when the disk, widened by a margin for the
pose tracker's uncertainty, touches or overlaps a wall or obstacle of the world file.
"""

from __future__ import annotations

import math

import numpy as np

# The Burger's firmware clamps on the commanded velocity (turtlebot3 OpenCR firmware, BURGER's
# MAX_LINEAR_VELOCITY / MAX_ANGULAR_VELOCITY): the simulator models them, the agent and the virtual robot
# hold every cmd_vel to them.
MAX_LINEAR = 0.22  # m/s: the Burger's top speed
MAX_ANGULAR = 2.84  # rad/s
FOOTPRINT_RADIUS = 0.105  # m: the Burger's footprint as a disk around its centre
TRACKER_MARGIN = 0.01  # m: default allowance for the tracked pose's error when judging contact


def footprint_contact(clearance, radius: float = FOOTPRINT_RADIUS, margin: float = TRACKER_MARGIN):
    """Whether a footprint whose centre lies ``clearance`` metres from the nearest obstacle surface
    (negative inside one) touches or overlaps it, allowing ``margin`` for the pose's error:
    ``clearance < radius + margin``. Scalars give a bool, arrays a boolean array."""
    touching = np.asarray(clearance) < radius + margin
    return bool(touching) if touching.ndim == 0 else touching


def clamp_twist(linear: float, angular: float) -> tuple[float, float]:
    """(linear, angular) held to the Burger's limits; a non-finite value in either means stop: (0.0, 0.0)."""
    if not (math.isfinite(linear) and math.isfinite(angular)):
        return 0.0, 0.0
    return min(max(linear, -MAX_LINEAR), MAX_LINEAR), min(max(angular, -MAX_ANGULAR), MAX_ANGULAR)
