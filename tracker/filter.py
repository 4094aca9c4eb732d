"""Per-robot pose filter: constant velocity, gating against impossible jumps, coasting, loss, re-acquisition.

x, y and yaw each follow an independent constant-velocity Kalman filter (white-acceleration process
noise), which is exact for this model with uncorrelated measurement noise, and cheaper than a joint 6-state
filter. The yaw innovation is wrapped to [-pi, pi] so crossing +-180 deg is not a 360 deg jump.

The track state machine:

* ``lost`` (no estimate): the next plausible measurement (re-)initialises the track -> ``tracking``;
* ``tracking``: a measurement was accepted at this frame;
* ``coasting``: no accepted measurement for less than ``coast_timeout`` s; the pose is the prediction;
* ``coast_timeout`` s after the last one the robot is ``lost`` again (a later detection re-acquires it).

Gating is physical: a measurement farther from the last accepted pose than the robot could have moved
(``max_speed`` / ``max_yaw_rate`` times the elapsed time, plus a margin) is rejected, so a misdetection can
never teleport the pose. A robot really picked up and moved is re-acquired once the track is lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig

TRACKING, COASTING, LOST = "tracking", "coasting", "lost"


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


Positive = Annotated[float, Field(gt=0)]  # and finite: FrozenConfig refuses NaN and infinity


class FilterSettings(FrozenConfig):
    position_noise: Positive = 0.002  # m, measurement standard deviation
    yaw_noise: Positive = math.radians(0.5)  # rad
    accel_noise: Positive = 1.0  # m/s^2, white-acceleration spectral density (sqrt)
    yaw_accel_noise: Positive = 20.0  # rad/s^2; TurtleBot3 turn commands switch every 0.2 s
    coast_timeout: Positive = 0.3  # s without an accepted measurement before the robot is reported lost
    max_speed: Positive = 0.5  # m/s; TurtleBot3 Burger tops out at 0.22 m/s
    max_yaw_rate: Positive = 6.0  # rad/s; Burger: 2.84 rad/s
    gate_position: Positive = 0.05  # m, slack on top of max_speed * dt
    gate_yaw: Positive = math.radians(20.0)  # rad, slack on top of max_yaw_rate * dt


class ConstantVelocityFilter:
    """Three independent [position, rate] Kalman filters for x, y, yaw."""

    def __init__(self, settings: FilterSettings, x: float, y: float, yaw: float, t: float) -> None:
        self.s = settings
        self.t = t
        self.state = np.array([[x, 0.0], [y, 0.0], [yaw, 0.0]])
        meas = np.array([settings.position_noise, settings.position_noise, settings.yaw_noise]) ** 2
        rate = np.array([settings.max_speed, settings.max_speed, settings.max_yaw_rate]) ** 2
        self.P = np.zeros((3, 2, 2))
        self.P[:, 0, 0], self.P[:, 1, 1] = meas, rate
        self._r = meas
        self._q = np.array([settings.accel_noise, settings.accel_noise, settings.yaw_accel_noise]) ** 2

    def predicted(self, t: float) -> np.ndarray:
        """(x, y, yaw, vx, vy, yaw_rate) extrapolated to time t, without changing the filter."""
        dt = max(t - self.t, 0.0)
        pos = self.state[:, 0] + dt * self.state[:, 1]
        return np.array([pos[0], pos[1], wrap(pos[2]), *self.state[:, 1]])

    def predict(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0:
            return
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        self.state = self.state @ F.T
        self.state[2, 0] = wrap(self.state[2, 0])
        self.P = F @ self.P @ F.T + self._q[:, None, None] * Q
        self.t = t

    def update(self, x: float, y: float, yaw: float) -> None:
        innovation = np.array([x, y, yaw]) - self.state[:, 0]
        innovation[2] = wrap(innovation[2])
        S = self.P[:, 0, 0] + self._r
        gain = self.P[:, :, 0] / S[:, None]  # (3, 2)
        self.state += gain * innovation[:, None]
        self.state[2, 0] = wrap(self.state[2, 0])
        self.P = self.P - gain[:, :, None] * self.P[:, None, 0, :]


@dataclass(frozen=True)
class TrackEstimate:
    state: str
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    age: float = math.inf  # s since the last accepted measurement


class RobotTrack:
    """One robot's filter plus the tracking / coasting / lost state machine."""

    def __init__(self, settings: FilterSettings) -> None:
        self.settings = settings
        self.filter: ConstantVelocityFilter | None = None
        self.last: tuple[float, float, float, float] | None = None  # x, y, yaw, t of the last accepted one
        self.gated = 0  # measurements rejected by the gate, for the status

    def plausible(self, x: float, y: float, yaw: float, t: float) -> bool:
        """Could the robot have got from its last accepted pose to this one by time t?"""
        if self.last is None or self.state_at(t) == LOST:
            return True
        lx, ly, lyaw, lt = self.last
        dt = max(t - lt, 0.0)
        s = self.settings
        return (math.hypot(x - lx, y - ly) <= s.max_speed * dt + s.gate_position
                and abs(wrap(yaw - lyaw)) <= s.max_yaw_rate * dt + s.gate_yaw)

    def state_at(self, t: float) -> str:
        """Lost from the first frame ``coast_timeout`` after the last accepted measurement (1 ns of slack
        absorbs the rounding of frame times)."""
        if self.last is None or t - self.last[3] >= self.settings.coast_timeout - 1e-9:
            return LOST
        return TRACKING if t == self.last[3] else COASTING

    def step(self, t: float, measurement: tuple[float, float, float] | None) -> TrackEstimate:
        """Advance to frame time t with the frame's measurement (or None) and return the estimate."""
        if measurement is not None and not self.plausible(*measurement, t):
            self.gated += 1
            measurement = None
        if measurement is not None:
            if self.filter is None or self.state_at(t) == LOST:
                self.filter = ConstantVelocityFilter(self.settings, *measurement, t)
            else:
                self.filter.predict(t)
                self.filter.update(*measurement)
            self.last = (*measurement, t)
        state = self.state_at(t)
        if state == LOST:
            self.filter = None
            return TrackEstimate(LOST)
        x, y, yaw, vx, vy, w = self.filter.predicted(t)
        return TrackEstimate(state, x, y, yaw, vx, vy, w, age=t - self.last[3])

    def predicted(self, t: float) -> np.ndarray | None:
        """Where the robot should be at t (x, y, yaw, vx, vy, yaw_rate), or None when lost."""
        if self.filter is None or self.state_at(t) == LOST:
            return None
        return self.filter.predicted(t)
