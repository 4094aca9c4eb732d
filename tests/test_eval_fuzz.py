"""Property-based fuzzing of the HTTP API against its own OpenAPI schema (schemathesis).

Every generated request, valid or not, must get a documented answer: no 5xx, a 4xx for bad input,
responses matching the schema. The store holds a session with finished and running trials so that
requests on ids 1 and 2 reach real data, not only 404s.
"""

from __future__ import annotations

import pytest
import schemathesis
from helpers import TOKEN
from hypothesis import HealthCheck, settings
from schemathesis.config import SchemathesisConfig
from schemathesis.specs.openapi.checks import positive_data_acceptance

from evaluation.app import app_factory
from evaluation.schemas import Plan, Point, Pose, Sample, SessionCreate, Slot
from evaluation.settings import Settings
from evaluation.store import Store

# Examples and fuzzing (valid and invalid data); the coverage phase takes minutes to generate its cases.
# Extra query parameters are off: schemathesis can generate one whose value serialises to nothing (an empty
# list), then flags the 200 the server rightly gives; test_eval_api checks unknown parameters are refused.
CONFIG = SchemathesisConfig.from_dict({"phases": {"coverage": {"enabled": False}, "stateful": {"enabled": False}},
                                       "generation": {"allow-extra-parameters": False}})


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory):
    data = tmp_path_factory.mktemp("fuzz")
    store = Store.open(f"sqlite:///{data / 'arena.db'}")
    session = store.create_session(SessionCreate(name="fuzz", world="stage2", algorithm="dqn"),
                                   Plan(goals=[Point(x=1.0, y=1.0), Point(x=-1.0, y=1.0)], trials_per_goal=2))
    app = app_factory(Settings(data_dir=data, token=TOKEN, static_dir=None), store=store)
    done = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    store.append_samples(done.id, [Sample(1000.0 + i, 0.1 * i, 0.0, 0.0) for i in range(5)])
    store.finish_trial(done.id, "success")
    store.create_trial(session.id, Slot(goal_index=1, repetition=0), Pose(x=0, y=0))  # left running
    yield schemathesis.openapi.from_asgi("/openapi.json", app, config=CONFIG)
    store.close()


# The live routes are left out: this app has no runner, so they answer 503 by design (test_eval_api), and with
# one the SSE stream never ends (test_eval_live reads it).
schema = schemathesis.pytest.from_fixture("api_schema").exclude(path_regex="^/api/live/")


@schema.parametrize()
@settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_every_request_gets_a_documented_answer(case):
    # Schema-valid input may still be refused with a 422 the schema cannot express (an unknown world, a goal
    # outside the arena), so the check that every schema-valid request succeeds does not apply.
    case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"}, excluded_checks=[positive_data_acceptance])
