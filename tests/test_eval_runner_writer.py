"""The runner's batched writer on a real SQLite store: a trial closes after everything queued for it, and a
trial closed behind the writer's back costs only its own samples."""

from __future__ import annotations

from evaluation.models import Outcome
from evaluation.schemas import Message, Plan, Point, Pose, Sample, SessionCreate, Slot
from evaluation.store import Store
from evaluation.trial_writer import TrialWriter
from wire.codecs import TWIST, encode_twist


def _trial(store: Store, ns: str) -> int:
    session = store.create_session(SessionCreate(name=ns, world="stage1", algorithm="dqn", robot_namespace=ns),
                                   Plan(goals=[Point(x=1.0, y=1.0)], trials_per_goal=1))
    return store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0.0, y=0.0)).id


def test_a_trial_closes_after_all_that_was_queued_for_it(store):
    writer = TrialWriter(store, flush_interval=5.0)  # nothing is flushed by the clock during the test
    trial = _trial(store, "tb3_1")
    for i in range(500):
        writer.sample(trial, Sample(100.0 + i / 30, 0.01 * i, 0.0, 0.0, "tracker"))
    writer.message(trial, Message(100.5, "cmd_vel", TWIST, encode_twist(0.15, 0.0)))
    done = writer.finish(trial, Outcome.success, actor="runner", metrics={"episode_time": 16.6, "n_commands": 1})
    assert done.result(10).outcome == "success"
    writer.close()
    assert len(store.trajectory(trial)) == 500 and len(store.messages(trial)) == 1
    assert writer.stored_samples == 500 and writer.failed == 0


def test_one_trial_closed_elsewhere_does_not_lose_the_others_samples(store):
    writer = TrialWriter(store, flush_interval=5.0)
    alive, closed = _trial(store, "tb3_1"), _trial(store, "tb3_2")
    store.finish_trial(closed, Outcome.aborted, actor="operator")
    for i in range(10):
        writer.sample(alive, Sample(float(i), 0.0, 0.0, 0.0, "odom"))
        writer.sample(closed, Sample(float(i), 0.0, 0.0, 0.0, "odom"))
    writer.close()  # flushes what is queued
    assert len(store.trajectory(alive)) == 10 and store.trajectory(closed) == []
    assert writer.failed == 10
