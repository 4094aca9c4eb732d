"""Two models in one session with the real processes: `arena agent run --model dqn_general --model
ddqn_general` holds both, the runner selects the one each trial's slot was assigned (ABBA) before sending the
goal, and every stored trial names the model the agent's own status said was driving it."""

from __future__ import annotations

import json
import threading
import time

import pytest
from helpers import shipped_model, wait_until

from arena.processes import ProcessGroup, arena_argv
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import COUNTED, ModelRef, Point, SessionCreate
from evaluation.store import Store
from evaluation.worlds import resolve_plan
from wire import keys
from wire.session import open_session

NS = "tb3_1"
MODELS = ("dqn_general", "ddqn_general")
GOALS = [Point(x=1.0, y=0.0), Point(x=0.0, y=-1.0)]  # 1 m from stage 1's spawn: four short trials


def driving_statuses(session, into: list) -> object:
    """Collect the agent's status messages while it drives (with the local arrival time)."""
    lock = threading.Lock()

    def on_status(sample) -> None:
        status = json.loads(sample.payload.to_bytes())
        if status.get("state") == "driving":
            with lock:
                into.append((time.time(), status))

    return session.declare_subscriber(keys.agent_status(NS), on_status)


def test_each_trial_is_driven_by_its_assigned_model_and_stores_it(zenoh_ports, tmp_path):
    for name in MODELS:
        shipped_model(name)
    store = Store.open(f"sqlite:///{tmp_path / 'arena.db'}")
    with ProcessGroup() as group:
        robot = group.start("robot", arena_argv("sim", "robot", "--world", "stage1", "--namespace", NS))
        agent = group.start("agent", arena_argv("agent", "run", "--model", MODELS[0], "--model", MODELS[1],
                                                "--pose", "odom", "--namespace", NS))
        group.wait_for_line(robot, "ready", 60)
        assert "dqn_general (DQN), ddqn_general (DDQN)" in group.wait_for_line(agent, "ready", 60)
        runner = Runner(store, open_session(), RunnerConfig(sim=True, pose_source="odom"))
        statuses: list = []
        listener = open_session()
        subscriber = driving_statuses(listener, statuses)
        try:
            spec = SessionCreate(name="both", world="stage1", robot_namespace=NS, goals=GOALS, trials_per_goal=2,
                                 models=[ModelRef(model_id=m, algorithm=m.split("_")[0]) for m in MODELS])
            session = store.create_session(spec, resolve_plan(spec, None))

            def start():
                try:
                    return runner.start_trial(session, session.next_slot, "e2e")
                except RunnerError:
                    return None
            wait_until(start, 30, "the runner to see the robot and the agent", period=0.2)
            # the runner goes on through the plan by itself, selecting each trial's model first
            def finished():
                ts = store.list_trials(session_id=session.id)
                return ts if store.get_session(session.id).next_slot is None and all(t.outcome for t in ts) else None
            trials = wait_until(finished, 90, "the session to run its four trials", period=0.2,
                detail=lambda: str([(e.kind, e.detail) for e in store.events(session_id=session.id)][-4:]))

            # a model the agent does not hold is refused before any goal goes out
            spec = SessionCreate(name="missing", world="stage1", robot_namespace=NS, goals=GOALS[:1], trials_per_goal=2,
                                 models=[ModelRef(model_id="ddqn_stage2", algorithm="ddqn"),
                                         ModelRef(model_id="dqn_general", algorithm="dqn")])
            missing = store.create_session(spec, resolve_plan(spec, None))
            with pytest.raises(RunnerError, match="refused model 'ddqn_stage2'.*holds dqn_general, ddqn_general"):
                runner.start_trial(missing, missing.next_slot, "e2e")
            assert store.list_trials(session_id=missing.id) == []
            # and so is a model whose file is not the one the session names
            spec = spec.model_copy(update={"name": "other file", "models": [
                ModelRef(model_id="dqn_general", algorithm="dqn", model_hash="sha256:0123"),
                ModelRef(model_id="ddqn_general", algorithm="ddqn")]})
            other = store.create_session(spec, resolve_plan(spec, None))
            with pytest.raises(RunnerError, match="model 'dqn_general' has hash sha256:[0-9a-f]{64}, the session "
                                                  "names sha256:0123"):
                runner.start_trial(other, other.next_slot, "e2e")
            assert store.list_trials(session_id=other.id) == []
        finally:
            subscriber.undeclare()
            listener.close()
            runner.close()
            store.close()

    assert [t.outcome in COUNTED for t in trials] == [True] * 4, [(t.outcome, t.model_id) for t in trials]
    plan = session.plan
    assert [t.model_id for t in trials] == [plan.model_for(t).model_id for t in trials]  # the ABBA assignment
    assert sorted(t.model_id for t in trials) == sorted(MODELS * 2)
    for t in trials:
        during = [s for at, s in statuses if t.started_at.timestamp() <= at <= t.ended_at.timestamp()
                  and s["goal"] == [t.goal.x, t.goal.y]]
        assert during, f"no status of the agent driving trial {t.id}"
        assert {s["model_name"] for s in during} == {t.model_id}, f"trial {t.id}"
        assert {s["model_hash"] for s in during} == {t.model_hash} and t.model_hash.startswith("sha256:")
        assert {s["algorithm"] for s in during} == {t.algorithm}
        assert all(s["models"] == list(MODELS) for s in during)
