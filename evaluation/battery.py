"""The robots' batteries: the voltage each trial starts and ends at, a warning when it runs low, and a pause of
the robot's sessions before the firmware cuts the motors.

A TurtleBot3 Burger runs on a 3S Li-Po (11.1 V nominal, 12.6 V full). Its OpenCR firmware
(``turtlebot3_core``'s ``updateVoltageCheck``) averages the input voltage over 1 s (10 readings 100 ms apart)
and, once that mean has stayed under 11.0 V for 5 s, switches the Dynamixels' power off and beeps: a robot
that crosses 11.0 V mid-trial stops dead. The defaults therefore stay above it: a warning at 11.5 V (about 40 %
left on the resting Li-Po curve: time to have the spare pack charged) and a pause at 11.2 V (about 20 %), so
no trial starts that the firmware could cut short. Like the firmware, the thresholds are judged on the mean of
the last ``window`` seconds of readings (message stamps), so the sag of one reading under load is not a flat
battery; a threshold fires again only after the mean has risen ``hysteresis`` above it (a fresh pack).

The pause lets the running trial finish (its data are valid: the motors still run) and stops the session's
chain there; an operator resumes it once the battery is swapped (the resume is refused while the mean is
still under the pause voltage).
"""

from __future__ import annotations

import time
from collections import deque
from typing import Annotated, Literal

from pydantic import Field, model_validator

from domain.config import FrozenConfig
from wire.codecs import Battery

Level = Literal["ok", "warn", "pause"]
Volts = Annotated[float, Field(gt=0, le=100)]
STALE = 5.0  # s (wall clock) after the last reading a robot's voltage is no longer known


class BatteryRules(FrozenConfig):
    warn_voltage: Volts = 11.5  # V: the mean under this logs a warning (event battery_warning)
    pause_voltage: Volts = 11.2  # V: the mean under this pauses the robot's sessions (reason battery_low)
    window: Annotated[float, Field(gt=0, le=60)] = 1.0  # s of readings averaged (the OpenCR's 1 s mean)
    hysteresis: Annotated[float, Field(ge=0, le=5)] = 0.1  # V above a threshold before it can fire again

    @model_validator(mode="after")
    def _ordered(self) -> BatteryRules:
        if not self.pause_voltage < self.warn_voltage:
            raise ValueError(f"the battery pause voltage ({self.pause_voltage} V) must be below the warning "
                             f"voltage ({self.warn_voltage} V)")
        return self


class BatteryWatch:
    """One robot's readings: the windowed mean and the level it is at."""

    def __init__(self, rules: BatteryRules) -> None:
        self.rules = rules
        self.readings: deque[tuple[float, float]] = deque()  # (stamp, volts)
        self.level: Level = "ok"
        self.latest: Battery | None = None
        self.received = -float("inf")

    @property
    def mean(self) -> float | None:
        return sum(v for _, v in self.readings) / len(self.readings) if self.readings else None

    def update(self, battery: Battery) -> Level | None:
        """Take a reading; returns the level it has just fallen to ("warn", "pause"), "ok" once recovered, or
        None when the level did not change."""
        self.latest, self.received = battery, time.monotonic()
        if self.readings and battery.t < self.readings[-1][0]:  # a restarted robot's clock, or out of order
            self.readings.clear()
        self.readings.append((battery.t, battery.voltage))
        while battery.t - self.readings[0][0] > self.rules.window + 1e-6:  # stamps are float seconds
            self.readings.popleft()
        before = self.level
        self.level = _level(before, self.mean, self.rules)
        changed = self.level != before and (self.level == "ok" or _worse(self.level, before))
        return self.level if changed else None

    def voltage(self) -> float | None:
        """The windowed mean, or None when no reading came for :data:`STALE` seconds."""
        return self.mean if time.monotonic() - self.received <= STALE else None

    def status(self) -> dict:
        b = self.latest
        return {"t": b.t, "voltage": round(b.voltage, 3), "mean": round(self.mean, 3), "percentage": b.percentage,
                "current": b.current, "level": self.level, "warn_voltage": self.rules.warn_voltage,
                "pause_voltage": self.rules.pause_voltage}


def _level(before: Level, mean: float, r: BatteryRules) -> Level:
    """The level at ``mean`` volts: down at once when a threshold is crossed, up only ``hysteresis`` above it."""
    if mean < r.pause_voltage:
        return "pause"
    if before == "pause" and mean < r.pause_voltage + r.hysteresis:
        return "pause"
    if mean < r.warn_voltage:
        return "warn"
    if before != "ok" and mean < r.warn_voltage + r.hysteresis:
        return "warn"
    return "ok"


def _worse(level: Level, than: Level) -> bool:
    order = ("ok", "warn", "pause")
    return order.index(level) > order.index(than)


class BatteryMonitor:
    """Every robot's :class:`BatteryWatch` (the runner calls it under its lock)."""

    def __init__(self, rules: BatteryRules) -> None:
        self.rules = rules
        self._robots: dict[str, BatteryWatch] = {}

    def update(self, ns: str, battery: Battery) -> tuple[Level | None, dict]:
        watch = self._robots.setdefault(ns, BatteryWatch(self.rules))
        return watch.update(battery), watch.status()

    def voltage(self, ns: str) -> float | None:
        watch = self._robots.get(ns)
        return None if watch is None else watch.voltage()

    def forget(self, ns: str) -> None:
        self._robots.pop(ns, None)
