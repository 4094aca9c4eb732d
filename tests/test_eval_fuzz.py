"""Property-based fuzzing of the HTTP API against its own OpenAPI schema (schemathesis).

Every generated request, valid or not, with the token and without, must get a documented answer: no 5xx, a
4xx for bad input, responses matching the schema; so must a lone surrogate in any JSON body. The store holds
a session with finished and running trials so that requests on ids 1 and 2 reach real data, not only 404s.
"""

from __future__ import annotations

import re

import pytest
import schemathesis
from fastapi.testclient import TestClient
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


@schema.parametrize()
@settings(max_examples=5, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_without_the_token_every_request_gets_a_documented_answer(case):
    case.call_and_validate(excluded_checks=[positive_data_acceptance])


def _json_bodies(openapi: dict) -> list[tuple[str, str, list[str]]]:
    """(method, path with ids 1, the body's property names) of every operation that takes a JSON object."""
    found = []
    for path, operations in openapi["paths"].items():
        for method, operation in operations.items():
            content = operation.get("requestBody", {}).get("content", {}).get("application/json")
            if content is None:
                continue
            body = content["schema"]
            for option in body.get("anyOf", [body]):
                ref = option.get("$ref")
                if ref is not None:
                    model = openapi["components"]["schemas"][ref.rsplit("/", 1)[1]]
                    found.append((method.upper(), re.sub(r"\{[^}]+\}", "1", path), list(model["properties"])))
    return found


def test_a_lone_surrogate_anywhere_in_any_json_body_gets_a_4xx(api_schema):
    """Hypothesis never generates unpaired surrogates, which JSON can carry as ``\\ud800``: every operation
    that takes a body gets one in each field and as a key, with the token, so the request is read."""
    app = api_schema.app
    bodies = _json_bodies(app.openapi())
    assert len(bodies) >= 4, bodies
    with TestClient(app, client=("127.0.0.1", 40000)) as client:
        for method, path, fields in bodies:
            for raw in [*(f'{{"{f}": "\\ud800"}}' for f in fields), '{"\\udfff": 1}', '"\\ud800\\ud800"']:
                r = client.request(method, path, content=raw, headers={"Authorization": f"Bearer {TOKEN}",
                                                                       "Content-Type": "application/json"})
                assert 400 <= r.status_code < 500, f"{method} {path} {raw}: {r.status_code} {r.text[:300]}"
                assert r.json()["detail"]
