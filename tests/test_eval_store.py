"""The evaluation store against SQLite and a real PostgreSQL server: schema, trial lifecycle, audit log."""

from __future__ import annotations

import threading
from datetime import UTC, datetime

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from eval_postgres import PostgresServer, unavailable_reason

from evaluation.db import DatabaseError, create_engine, current_revision, head_revision, migrate
from evaluation.errors import Conflict, Invalid, NotFound
from evaluation.models import Base, Outcome
from evaluation.schemas import Message, Plan, Point, Pose, Sample, SessionCreate, Slot
from evaluation.store import Store
from wire.codecs import encode_scan, encode_twist

GOALS = [Point(x=1.0, y=0.0), Point(x=0.0, y=1.0)]


@pytest.fixture(scope="session")
def postgres():
    reason = unavailable_reason()
    if reason:
        pytest.skip(f"PostgreSQL backend not tested: {reason}")
    server = PostgresServer().start()
    yield server
    server.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path) -> str:
    """Overrides conftest's db_url, so each test here, and the shared ``store`` fixture, runs on both backends."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'arena.db'}"
    return request.getfixturevalue("postgres").new_database()


def new_session(store: Store, namespace: str = "tb3_1", world: str = "stage2", algorithm: str = "dqn", reps: int = 2):
    spec = SessionCreate(name="s", world=world, algorithm=algorithm, robot_namespace=namespace, operator="ana")
    return store.create_session(spec, Plan(goals=GOALS, trials_per_goal=reps))


def line(n: int, t0: float = 1000.0, x0: float = 0.0, source: str = "tracker") -> list[Sample]:
    """``n`` samples 0.1 m (and 0.2 s) apart along +x."""
    return [Sample(t0 + 0.2 * i, x0 + 0.1 * i, 0.0, 0.0, source) for i in range(n)]


def test_migrations_create_exactly_the_models_schema(db_url):
    engine = create_engine(db_url)
    migrate(engine)
    migrate(engine)  # a second start is a no-op
    assert current_revision(engine) == head_revision()
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
    engine.dispose()
    assert diff == []


def test_a_database_from_a_newer_version_is_refused(tmp_path):
    engine = create_engine(f"sqlite:///{tmp_path / 'a.db'}")
    migrate(engine)
    with engine.begin() as conn:
        conn.exec_driver_sql("UPDATE alembic_version SET version_num = 'ffff'")
    with pytest.raises(DatabaseError, match="newer than this arena version"):
        migrate(engine)


def test_sqlite_runs_in_wal_mode_with_foreign_keys(tmp_path):
    store = Store.open(f"sqlite:///{tmp_path / 'a.db'}")
    with store.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    store.close()


def test_plan_progress_and_next_slot(store):
    session = new_session(store)
    assert session.trials_planned == 4 and session.trials_done == 0
    assert session.plan.slots() == [Slot(goal_index=0, repetition=0), Slot(goal_index=1, repetition=0),
                                    Slot(goal_index=0, repetition=1), Slot(goal_index=1, repetition=1)]
    trial = store.create_trial(session.id, session.next_slot, Pose(x=0, y=0))
    assert store.get_session(session.id).next_slot == Slot(goal_index=1, repetition=0)  # running slot skipped
    store.finish_trial(trial.id, "interrupted")
    assert store.get_session(session.id).next_slot == Slot(goal_index=0, repetition=0)  # not a valid result
    store.finish_trial(store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0)).id, "timeout")
    again = store.get_session(session.id)
    assert (again.trials_done, again.next_slot) == (1, Slot(goal_index=1, repetition=0))


def test_trial_lifecycle_keeps_samples_messages_and_events(store):
    session = new_session(store)
    started = datetime(2025, 5, 1, 12, 0, tzinfo=UTC)
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0.0, y=0.0, yaw=0.5),
                               started_at=started)
    assert trial.state == "running" and trial.goal == GOALS[0] and trial.world == "stage2"
    assert store.append_samples(trial.id, line(6)) == 6
    assert store.append_samples(trial.id, line(5, t0=1001.2, x0=0.6)) == 5  # a second batch continues the line
    payloads = [Message(1000.0, "cmd_vel", "geometry_msgs/msg/Twist", encode_twist(0.15, -0.75)),
                Message(1000.1, "scan", "sensor_msgs/msg/LaserScan", encode_scan([1.0] * 360, 1000.1))]
    store.append_messages(trial.id, payloads)
    done = store.finish_trial(trial.id, Outcome.success, ended_at=datetime(2025, 5, 1, 12, 0, 30, tzinfo=UTC),
                              min_clearance=0.21, n_commands=150)
    assert done.outcome == done.auto_outcome == Outcome.success
    assert done.episode_time == pytest.approx(30.0)  # end minus start when the runner gives none
    assert done.path_length == pytest.approx(1.0)  # of the stored trajectory when the runner gives none
    assert done.started_at == started and done.started_at.tzinfo is not None
    assert [s.x for s in store.trajectory(trial.id)][:3] == pytest.approx([0.0, 0.1, 0.2])
    assert store.messages(trial.id) == payloads  # bytes exactly as recorded
    kinds = [e.kind for e in store.events(trial_id=trial.id)]
    assert kinds == ["trial_started", "trial_finished"]
    assert store.events(trial_id=trial.id)[1].detail["n_commands"] == 150


def test_path_length_follows_one_source(store):
    session = new_session(store)
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    zigzag = [Sample(1000.0 + 0.2 * i + 0.1, 0.1 * i, 0.05 * (-1) ** i, 0.0, "odom") for i in range(11)]
    store.append_samples(trial.id, line(11) + zigzag)
    assert store.finish_trial(trial.id, "success").path_length == pytest.approx(1.0)  # tracker only


def test_robot_runs_one_trial_at_a_time_and_results_are_not_rerun(store):
    a, b, other = new_session(store), new_session(store), new_session(store, namespace="tb3_2")
    first = store.create_trial(a.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    with pytest.raises(Conflict, match=f"trial {first.id} .* still running on robot 'tb3_1'"):
        store.create_trial(b.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    store.finish_trial(store.create_trial(other.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0)).id, "success")
    store.finish_trial(first.id, "collision")
    with pytest.raises(Conflict, match="already has a result"):
        store.create_trial(a.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    with pytest.raises(Invalid, match="not in the plan"):
        store.create_trial(a.id, Slot(goal_index=2, repetition=0), Pose(x=0, y=0))
    store.override_outcome(first.id, "aborted", "tracker lost the robot", "ana")
    assert store.create_trial(a.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0)).state == "running"


def test_bad_runner_input_is_refused(store):
    session = new_session(store)
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    with pytest.raises(Invalid, match="non-finite"):
        store.append_samples(trial.id, [Sample(1.0, float("nan"), 0.0, 0.0)])
    with pytest.raises(Invalid, match="not a ROS 2 Humble type"):
        store.append_messages(trial.id, [Message(1.0, "scan", "sensor_msgs/msg/Nope", b"\0\1\0\0")])
    with pytest.raises(Invalid, match="unknown outcome"):
        store.finish_trial(trial.id, "crashed")
    store.finish_trial(trial.id, "timeout")
    with pytest.raises(Conflict, match="is finished"):
        store.append_samples(trial.id, line(2))
    with pytest.raises(Conflict, match="is finished"):
        store.finish_trial(trial.id, "success")
    with pytest.raises(NotFound, match="trial 9999"):
        store.add_event("note", "ana", trial_id=9999)
    assert store.trajectory(trial.id) == []  # nothing of the refused batch was stored


def test_a_batch_over_several_trials_is_refused_whole_if_one_is_not_running(store):
    first, second = new_session(store, "tb3_1"), new_session(store, "tb3_2")
    running = store.create_trial(first.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    finished = store.create_trial(second.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    store.finish_trial(finished.id, "timeout")
    assert store.running_trial_ids() == [running.id]
    with pytest.raises(Conflict, match=f"trial {finished.id} is finished \\(timeout\\)"):
        store.append_batch({running.id: line(3), finished.id: line(3)}, {})
    with pytest.raises(NotFound, match="trial 9999 not found"):
        store.append_batch({running.id: line(3)}, {9999: [Message(1.0, "scan", "sensor_msgs/msg/LaserScan", b"")]})
    assert store.trajectory(running.id) == []  # nothing of either refused batch was stored
    assert store.append_batch({running.id: line(3)}, {running.id: [Message(1.0, "scan", "sensor_msgs/msg/LaserScan",
                                                                          b"\0\1\0\0")]}) == (3, 1)


def test_override_keeps_the_automatic_outcome_in_the_trial_and_the_log(store):
    session = new_session(store)
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    with pytest.raises(Conflict, match="still running"):
        store.override_outcome(trial.id, "success", "reached", "ana")
    store.finish_trial(trial.id, "collision")
    with pytest.raises(Invalid, match="needs a reason"):
        store.override_outcome(trial.id, "success", "  ", "ana")
    with pytest.raises(Invalid, match="not 'interrupted'"):
        store.override_outcome(trial.id, "interrupted", "why", "ana")
    changed = store.override_outcome(trial.id, "success", "bumper touched the goal marker, not a wall", "ana")
    assert (changed.outcome, changed.auto_outcome) == (Outcome.success, Outcome.collision)
    event = store.events(trial_id=trial.id)[-1]
    assert (event.kind, event.actor) == ("outcome_overridden", "ana")
    assert event.detail == {"previous": "collision", "outcome": "success", "auto_outcome": "collision",
                            "reason": "bumper touched the goal marker, not a wall"}


def test_trials_left_running_are_marked_interrupted(store):
    session = new_session(store)
    finished = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    store.append_samples(finished.id, line(5))
    store.finish_trial(finished.id, "success")
    running = store.create_trial(session.id, Slot(goal_index=1, repetition=0), Pose(x=0, y=0),
                                 started_at=datetime.fromtimestamp(999.0, UTC))
    store.append_samples(running.id, line(4))
    assert store.interrupt_running_trials() == [running.id]
    assert store.interrupt_running_trials() == []
    trial = store.get_trial(running.id)
    assert trial.outcome == trial.auto_outcome == Outcome.interrupted
    assert trial.ended_at == datetime.fromtimestamp(1000.6, UTC)  # the last sample's time
    assert store.get_trial(finished.id).outcome == Outcome.success
    assert store.events(trial_id=running.id)[-1].kind == "trial_interrupted"


def test_list_trials_filters(store):
    a = new_session(store, world="stage2", algorithm="dqn")
    b = new_session(store, world="stage3", algorithm="ddqn", namespace="tb3_2")
    ta = store.finish_trial(store.create_trial(a.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0)).id, "success")
    tb = store.finish_trial(store.create_trial(b.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0)).id, "collision")
    tr = store.create_trial(b.id, Slot(goal_index=1, repetition=0), Pose(x=0, y=0))
    ids = lambda **f: [t.id for t in store.list_trials(**f)]  # noqa: E731
    assert ids() == [ta.id, tb.id, tr.id]
    assert ids(world="stage3") == ids(algorithm="ddqn") == ids(session_id=b.id) == [tb.id, tr.id]
    assert ids(outcome=Outcome.collision) == [tb.id]
    assert ids(state="running") == [tr.id] and ids(state="finished") == [ta.id, tb.id]
    assert ids(limit=1, offset=1) == [tb.id]
    assert [s.id for s in store.list_sessions(world="stage2")] == [a.id]


def test_concurrent_runner_and_operator_writes_all_land(store):
    """The runner appends samples while an operator writes events: both wait their turn, none fail."""
    session = new_session(store)
    other = new_session(store, namespace="tb3_2")
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    errors: list[BaseException] = []

    def run(work) -> None:
        try:
            work()
        except BaseException as exc:  # collected and asserted below
            errors.append(exc)

    def runner() -> None:
        for batch in range(20):
            store.append_samples(trial.id, line(10, t0=1000.0 + 2 * batch))

    def operator() -> None:
        for i in range(20):
            store.add_event("note", "ana", session_id=other.id, detail={"i": i})

    threads = [threading.Thread(target=run, args=(w,)) for w in (runner, operator)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len(store.trajectory(trial.id)) == 200
    assert [e.detail["i"] for e in store.events(session_id=other.id) if e.kind == "note"] == list(range(20))


def test_upgrading_from_0001_keeps_old_sessions_and_gives_their_trials_the_sessions_model(db_url):
    from alembic import command

    from evaluation.db import alembic_config

    engine = create_engine(db_url)
    with engine.begin() as conn:
        command.upgrade(alembic_config(conn), "0001")
    plan = '{"goals": [[1.0, 0.0], [0.0, 1.0]], "trials_per_goal": 2}'
    with engine.begin() as conn:
        conn.exec_driver_sql(
            "INSERT INTO sessions (name, world, algorithm, model_id, model_hash, robot_namespace, operator, notes, "
            f"plan, created_at) VALUES ('old', 'stage2', 'ddqn', 'ddqn_stage2', 'sha256:ab', 'tb3_1', 'ana', '', "
            f"'{plan}', '2026-12-01 10:00:00+00:00')")
        conn.exec_driver_sql(
            "INSERT INTO trials (session_id, goal_index, goal_x, goal_y, repetition, start_x, start_y, start_yaw, "
            "started_at, ended_at, outcome, auto_outcome, episode_time) VALUES (1, 0, 1.0, 0.0, 0, 0.0, 0.0, 0.0, "
            "'2026-12-01 10:01:00+00:00', '2026-12-01 10:01:20+00:00', 'success', 'success', 20.0)")
        conn.exec_driver_sql("INSERT INTO trajectory_samples (trial_id, t, x, y, yaw, source) "
                             "VALUES (1, 1000.0, 0.0, 0.0, 0.0, 'tracker'), (1, 1001.0, 0.5, 0.0, 0.0, 'tracker')")
    engine.dispose()
    store = Store.open(db_url)  # migrates to the head
    try:
        session = store.get_session(1)
        assert (session.algorithm, session.model_id, session.plan.models, session.trials_done) == \
            ("ddqn", "ddqn_stage2", [], 1)
        trial = store.get_trial(1)
        assert (trial.algorithm, trial.model_id, trial.model_hash, trial.outcome) == \
            ("ddqn", "ddqn_stage2", "sha256:ab", "success")
        assert len(store.trajectory(1)) == 2  # the columns were added in place: no rebuilt table, no lost samples
        assert [t.id for t in store.list_trials(algorithm="ddqn")] == [1]
        new = store.create_trial(1, Slot(goal_index=1, repetition=0), Pose(x=0, y=0))
        assert (new.algorithm, new.model_id, new.model_hash) == ("ddqn", "ddqn_stage2", "sha256:ab")
    finally:
        store.close()


def test_a_trial_of_several_models_records_its_slots_model_and_the_agents_hash(store):
    from evaluation.worlds import resolve_plan

    spec = SessionCreate(name="both", world="stage2", robot_namespace="tb3_1", goals=GOALS, trials_per_goal=2,
                         models=[{"model_id": "dqn_general", "algorithm": "dqn", "model_hash": "sha256:d"},
                                 {"model_id": "ddqn_general", "algorithm": "ddqn"}])
    session = store.create_session(spec, resolve_plan(spec, None))
    assert session.plan.assignment == [[0, 1], [1, 0]] and session.algorithm == "dqn+ddqn"
    first = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0), model_hash="sha256:x")
    assert (first.model_id, first.algorithm, first.model_hash) == ("dqn_general", "dqn", "sha256:d")  # the session's
    store.finish_trial(first.id, "success")
    second = store.create_trial(session.id, Slot(goal_index=1, repetition=0), Pose(x=0, y=0), model_hash="sha256:e")
    assert (second.model_id, second.algorithm, second.model_hash) == ("ddqn_general", "ddqn", "sha256:e")
    started = [e.detail for e in store.events(trial_id=second.id) if e.kind == "trial_started"]
    assert started[0]["model_id"] == "ddqn_general"
    assert store.get_session(session.id).plan == session.plan
