"""The service restarting next to a live agent: every new runner must send it a stop.

An agent that rejoins (or is found alive at start-up) may still be driving toward the goal of a trial the
last service left behind. Its liveliness token reaches a new runner as history, at once, while the runner is
still being built; the stop it triggers must not depend on how far the constructor got (it once hit
``AttributeError: 'Runner' object has no attribute 'bus'`` in about half of the restarts). The agent here is a
real Zenoh session holding the agent's liveliness token and listening on its control key, as
``arena agent run`` does; each runner is a real one on its own session, as ``arena serve`` builds it."""

from __future__ import annotations

import threading

from helpers import wait_until

from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.schemas import Plan, Point, SessionCreate
from wire import keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

RESTARTS = 15


def test_every_restart_stops_the_live_agent(store, zenoh_ports):
    store.create_session(SessionCreate(name="left over", world="stage1", algorithm="ddqn", robot_namespace="tb3_1"),
                         Plan(goals=[Point(x=-1.5, y=1.5)], trials_per_goal=1))
    agent = open_session()
    token = agent.liveliness().declare_token(keys.agent_alive("tb3_1"))
    stops, lock = [0], threading.Lock()

    def on_control(_key, command) -> None:
        if command == {"command": "stop"}:
            with lock:
                stops[0] += 1

    control = subscribe(agent, keys.agent_control("tb3_1"), decode_json, on_control)
    missed = []

    def restart(i: int) -> None:
        with lock:
            before = stops[0]
        runner = Runner(store, open_session(), RunnerConfig(sim=True))
        try:
            wait_until(lambda: (r := runner._robots.get("tb3_1")) is not None and r.agent_alive, 10.0,
                       f"restart {i}: the runner to see the agent")
            try:
                wait_until(lambda: stops[0] > before, 2.0, "a stop")
            except AssertionError:
                missed.append(i)
        finally:
            runner.close()

    try:
        for i in range(RESTARTS):
            restart(i)
    finally:
        control.undeclare()
        token.undeclare()
        agent.close()
    assert not missed, f"restarts {missed} of {RESTARTS} sent the live agent no stop"
