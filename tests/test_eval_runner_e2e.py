"""The runner with the real processes: `arena sim robot` and `arena agent run` with the shipped DDQN model
drive one goal x one trial of stage1 unattended (the runner resets the virtual robot itself) to a success."""

from __future__ import annotations

import time

import pytest
from helpers import REPO

from arena.processes import ProcessGroup, arena_argv
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import Plan, Point, SessionCreate
from evaluation.store import Store
from wire.session import open_session

MODEL = "ddqn_general"  # trained with command latency randomised, as a loaded machine's agent process adds
SPEED = "1"  # simulated seconds per wall second: the agent's lateness on a busy machine grows with the speed
# (at 4, then at 2, a loaded 2-core CI machine made it late enough to graze a wall by 1 mm near a corner goal)
# A goal 0.65 m from the walls: this test is about the runner and the real processes; how the models do at the
# corner goals, 0.35 m from two walls, is measured by bench/models.py with latency up to 0.2 s.
GOAL = (1.2, -1.2)

pytestmark = pytest.mark.skipif(not list((REPO / "agent" / "models").glob(f"{MODEL}.*")),
                                reason=f"no shipped model agent/models/{MODEL}.* yet (the agent's training ships it)")


def test_one_simulated_trial_of_the_shipped_model_ends_in_success(zenoh_ports, tmp_path):
    store = Store.open(f"sqlite:///{tmp_path / 'arena.db'}")
    with ProcessGroup() as group:
        robot = group.start("robot", arena_argv("sim", "robot", "--world", "stage1", "--namespace", "tb3_1",
                                                "--speed", SPEED))
        agent = group.start("agent", arena_argv("agent", "run", "--model", MODEL, "--pose", "odom",
                                                "--namespace", "tb3_1"))
        group.wait_for_line(robot, "ready", 60)
        group.wait_for_line(agent, "ready", 60)
        runner = Runner(store, open_session(), RunnerConfig(sim=True, pose_source="odom"))
        try:
            goal = GOAL
            spec = SessionCreate(name="e2e", world="stage1", algorithm="ddqn", model_id=MODEL, robot_namespace="tb3_1")
            session = store.create_session(spec, Plan(goals=[Point(x=goal[0], y=goal[1])], trials_per_goal=1))
            deadline = time.monotonic() + 30
            while True:
                try:
                    trial = runner.start_trial(session, session.next_slot, "e2e")
                    break
                except RunnerError:
                    assert time.monotonic() < deadline, "the runner never saw the robot and the agent"
                    time.sleep(0.2)
            deadline = time.monotonic() + 120
            while (trial := store.get_trial(trial.id)).outcome is None:
                assert time.monotonic() < deadline, "the trial did not end"
                time.sleep(0.2)
            last = store.events(trial_id=trial.id)[-1].detail
        finally:
            runner.close()
            store.close()
    assert trial.outcome == "success", f"{trial.outcome}: {last}"
    assert 0 < trial.episode_time < 100 and trial.n_commands > 0
