"""The emergency stop's last line: the service itself publishes zero Twists on the robot's ``cmd_vel``.

Normally only the agent commands a robot and the service stops it through ``arena/NS/agent/control``. An
agent that hangs (SIGSTOPped, deadlocked, swapping) reads no control message, and the robot's firmware goes
on with the last command for its 0.5 s motor timeout. So an emergency stop also sends zero velocity straight
to the robot, at :data:`RATE` Hz for ``hold`` seconds (the evaluation role may publish ``cmd_vel`` for this:
``deploy/zenoh/router-acl.json5``); a zero Twist is what ``turtlebot3_node`` and the virtual robot stop on,
within their command latency. After the hold the firmware's timeout keeps the robot still, and the agent,
when it wakes, holds too: the stop message waits for it, and :mod:`agent.live_node` drops its goal after a
stall. Resuming a robot's session ends its hold early.
"""

from __future__ import annotations

import threading
import time

from wire import codecs, keys

RATE = 20.0  # Hz: zero Twists per second during the hold (the agent commands at 5 Hz)
ZERO = codecs.encode_twist(0.0, 0.0)


class ZeroTwistHold:
    def __init__(self, session, hold: float) -> None:
        self.session, self.hold_s = session, hold
        self._until: dict[str, float] = {}  # namespace -> monotonic end of its hold
        self._cond = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="estop-hold", daemon=True)
        self._thread.start()

    def hold(self, namespaces: list[str]) -> None:
        """Zero velocity to each robot now (from the caller's thread: no scheduling delay), then for the hold."""
        for ns in namespaces:
            self.session.put(keys.cmd_vel(ns), ZERO)
        with self._cond:
            until = time.monotonic() + self.hold_s
            for ns in namespaces:
                self._until[ns] = until
            self._cond.notify_all()

    def release(self, ns: str) -> None:
        with self._cond:
            self._until.pop(ns, None)

    def holding(self, ns: str) -> bool:
        with self._cond:
            return self._until.get(ns, 0.0) > time.monotonic()

    def _run(self) -> None:
        period = 1.0 / RATE
        with self._cond:
            while not self._closed:
                now = time.monotonic()
                self._until = {ns: t for ns, t in self._until.items() if t > now}
                if not self._until:
                    self._cond.wait()
                    continue
                targets = list(self._until)
                self._cond.release()
                try:
                    for ns in targets:
                        self.session.put(keys.cmd_vel(ns), ZERO)
                finally:
                    self._cond.acquire()
                self._cond.wait(period)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(2.0)
