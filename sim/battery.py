"""The virtual robot's battery: a TurtleBot3 Burger's 3S Li-Po (11.1 V nominal, 1800 mAh) draining as it runs.

The model, in the order it is computed each physics tick:

* current: ``idle_current`` (the Raspberry Pi, the OpenCR and the LDS-01 spinning: about 0.5 A at 11.1 V, the
  Burger's 2 h 30 min operating time on 1.8 Ah being roughly 0.7 A on average) plus ``motor_current`` times
  the motor effort, the mean of the two wheels' speeds over their 0.22 m/s limit (0 at rest, 1 with both wheels
  at full speed);
* charge: the state of charge falls by ``current * dt / capacity``, times ``drain`` (1: as fast as the real
  pack; tests pass ``arena sim robot --battery-drain 300`` so the thresholds come within seconds);
* voltage: three times the resting cell voltage at that charge (:data:`CELL_CURVE`, the commonly published
  Li-Po discharge table, 4.20 V full to 3.27 V empty) minus the sag ``current * internal_resistance`` under
  load, so the voltage falls with time and falls further while the motors work.

It is published as ``sensor_msgs/BatteryState`` on ``battery_state`` with the voltage, the percentage and the
current (negative: discharging), as ``turtlebot3_node`` publishes the OpenCR's reading.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig
from domain.robot import MAX_LINEAR

CELLS = 3
# Resting voltage of one Li-Po cell against its state of charge (0..1).
CELL_CURVE = (
    (0.00, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00),
    (3.27, 3.61, 3.69, 3.73, 3.77, 3.80, 3.84, 3.87, 3.95, 4.02, 4.11, 4.20),
)


class BatteryModel(FrozenConfig):
    capacity_ah: float = Field(1.8, gt=0)  # the Burger's LB-012 pack
    idle_current: float = Field(0.5, ge=0)  # A with the wheels at rest
    motor_current: float = Field(1.0, ge=0)  # A more with both wheels at full speed
    internal_resistance: float = Field(0.1, ge=0)  # ohm, the pack's sag under load
    drain: float = Field(1.0, ge=0)  # how many times faster than the real pack it drains (0: never)
    charge: float = Field(1.0, ge=0, le=1)  # state of charge at start


class Battery:
    """The pack's state; :meth:`step` drains it, :meth:`voltage` reads it."""

    def __init__(self, model: BatteryModel) -> None:
        self.model, self.charge, self.current = model, model.charge, model.idle_current

    def step(self, dt: float, v: float, w: float, wheel_separation: float) -> None:
        """Drain for ``dt`` seconds with the wheels driving (v, w)."""
        m = self.model
        half = w * wheel_separation / 2
        effort = min(1.0, (abs(v + half) + abs(v - half)) / (2 * MAX_LINEAR))
        self.current = m.idle_current + m.motor_current * effort
        self.charge = max(0.0, self.charge - m.drain * self.current * dt / (3600.0 * m.capacity_ah))

    def cell_voltage(self) -> float:
        return float(np.interp(self.charge, *CELL_CURVE))

    def voltage(self) -> float:
        return CELLS * self.cell_voltage() - self.current * self.model.internal_resistance
