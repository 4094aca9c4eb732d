"""TurtleBot3 Burger motion: a disk on a unicycle, integrated exactly over each control step.

Within a step the commanded (v, w) is constant, so the robot drives an arc of curvature w / v. The chord
form used here, x' = x + v dt sinc(w dt / 2) cos(yaw + w dt / 2), is the closed-form solution and stays
exact as w -> 0 (straight line), with no branch. Optional realism (all off in :class:`Realism`, on in
:meth:`Realism.realistic`) shapes the command before it is applied, as the Burger's OpenCR firmware and
motors do:

* the firmware clamps the command to 0.22 m/s and 2.84 rad/s (the Burger's limits), then each wheel's speed
  on its own to the wheels' top speed (0.22 m/s), which does *not* keep the curvature: the paper's 0.15 m/s
  with 1.5 rad/s asks 0.27 m/s of the outer wheel, so the robot drives 0.125 m/s at 1.19 rad/s instead
  (a 0.105 m turning radius instead of 0.100 m);
* acceleration limits, command latency (the command in force for the first ``latency`` seconds of a step is
  the previous one), motor noise.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig
from domain.geometry import wrap_angle
from domain.robot import FOOTPRINT_RADIUS as ROBOT_RADIUS  # noqa: F401 (re-exported: the Burger as a disk, m)
from domain.robot import MAX_ANGULAR, MAX_LINEAR

WHEEL_SEPARATION = 0.160  # m
MAX_WHEEL_SPEED = 0.22  # m/s, the Burger's top wheel speed


class Realism(FrozenConfig):
    """Departures from the ideal unicycle; each switch is off by default (the paper's simulator)."""

    wheel_saturation: bool = False  # the firmware's command clamp, then each wheel's
    max_linear: float = Field(MAX_LINEAR, gt=0)
    max_angular: float = Field(MAX_ANGULAR, gt=0)
    max_wheel_speed: float = Field(MAX_WHEEL_SPEED, gt=0)
    wheel_separation: float = Field(WHEEL_SEPARATION, gt=0)
    acceleration_limit: bool = False
    max_linear_accel: float = Field(2.5, gt=0)  # m/s^2 (TurtleBot3 Burger navigation limits)
    max_angular_accel: float = Field(3.2, gt=0)  # rad/s^2
    motor_noise: bool = False
    linear_noise: float = Field(0.01, ge=0)  # m/s, std of Gaussian noise on the applied v
    angular_noise: float = Field(0.05, ge=0)  # rad/s, std on the applied w
    latency: float = Field(0.0, ge=0, le=1.0)  # s from a command's arrival to its taking effect (at most one step)

    @classmethod
    def realistic(cls, latency: float = 0.05) -> Realism:
        """The real Burger as far as it is modelled: firmware clamping, acceleration limits, motor noise and
        a command latency (0.05 s: Zenoh bridge, DDS and the OpenCR's serial link; 0-0.2 s in the robustness
        benchmark)."""
        return cls(wheel_saturation=True, acceleration_limit=True, motor_noise=True, latency=latency)

    @property
    def is_ideal(self) -> bool:
        return self == Realism()


def integrate(poses: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Poses (N, 3) x, y, yaw after driving (v, w) for ``dt`` seconds; yaw wrapped to [-pi, pi)."""
    poses = np.asarray(poses, dtype=np.float64)
    turn = np.asarray(w, dtype=np.float64) * dt
    chord = np.asarray(v, dtype=np.float64) * dt * np.sinc(turn / (2 * np.pi))  # np.sinc(x) = sin(pi x)/(pi x)
    heading = poses[..., 2] + turn / 2
    out = np.empty(np.broadcast_shapes(poses.shape, turn.shape + (3,)))
    out[..., 0] = poses[..., 0] + chord * np.cos(heading)
    out[..., 1] = poses[..., 1] + chord * np.sin(heading)
    out[..., 2] = wrap_angle(poses[..., 2] + turn)
    return out


class Drive:
    """Turns commanded (v, w) into applied (v, w) for N robots under a :class:`Realism` setting; keeps
    the last applied velocities (before noise) when accelerations are limited (robots start at rest)."""

    def __init__(self, n: int, realism: Realism, dt: float):
        self.realism, self.dt = realism, dt
        self.velocity = np.zeros((n, 2))  # last applied (v, w), before noise

    @property
    def noise_channels(self) -> int:
        """Standard normals :meth:`apply` needs per robot per step."""
        return 2 if self.realism.motor_noise else 0

    def stop(self, rows) -> None:
        """Robots ``rows`` start an episode at rest."""
        self.velocity[rows] = 0.0

    def apply(self, v, w, noise: np.ndarray | None = None):
        """Applied (v, w) for commands (N,) (or scalars), with ``noise`` (N, 2) standard normals for motor
        noise."""
        r = self.realism
        if r.acceleration_limit:
            dv, dw = r.max_linear_accel * self.dt, r.max_angular_accel * self.dt
            v = self.velocity[:, 0] + np.clip(v - self.velocity[:, 0], -dv, dv)
            w = self.velocity[:, 1] + np.clip(w - self.velocity[:, 1], -dw, dw)
        if r.wheel_saturation:
            v, w = np.clip(v, -r.max_linear, r.max_linear), np.clip(w, -r.max_angular, r.max_angular)
            half = w * (r.wheel_separation / 2)
            right = np.clip(v + half, -r.max_wheel_speed, r.max_wheel_speed)
            left = np.clip(v - half, -r.max_wheel_speed, r.max_wheel_speed)
            v, w = (right + left) / 2, (right - left) / r.wheel_separation
        if r.acceleration_limit:
            self.velocity[:, 0], self.velocity[:, 1] = v, w
        if r.motor_noise:
            v = v + r.linear_noise * noise[:, 0]
            w = w + r.angular_noise * noise[:, 1]
        return v, w
