"""docker-compose.yml and the Dockerfile, checked without Docker: the file parses, and the command lines and
settings it hands each service are ones the real ``arena`` parser, the evaluation service's URL handling and
the installed Zenoh binding accept, so renaming a flag or bumping Zenoh breaks this test, not a deployment.

Compose's variable interpolation (``${NAME:-default}``) is applied as Compose does, for the environments the
compose file's header documents.
"""

from __future__ import annotations

import importlib.metadata
import re
import shlex
from pathlib import PurePosixPath

import pytest
import yaml
from helpers import REPO
from sqlalchemy.engine import make_url

from arena.cli import build_parser
from evaluation.db import create_engine
from evaluation.settings import Settings
from wire import keys

COMPOSE = REPO / "docker-compose.yml"
ROUTER = "tcp/router:7447"
ARENA_SERVICES = ["tracker", "agent", "evaluation", "robot"]
POSTGRES_URL = "postgresql+psycopg://arena:arena@postgres:5432/arena"
_VARIABLE = re.compile(r"\$\{(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?::-(?P<default>[^}]*))?\}")


def interpolate(value, env: dict[str, str]):
    """``${NAME}`` / ``${NAME:-default}`` substituted everywhere in a parsed compose file."""
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value
    out = _VARIABLE.sub(lambda m: env.get(m["name"]) or (m["default"] or ""), value)
    assert "$" not in out, f"unsupported interpolation in {value!r}"
    return out


def compose(env: dict[str, str] | None = None) -> dict:
    return interpolate(yaml.safe_load(COMPOSE.read_text()), env or {})


def command(service: dict) -> list[str]:
    """A service's argv after the image's ``arena`` entry point (a string is split as Compose does)."""
    cmd = service["command"]
    return shlex.split(cmd) if isinstance(cmd, str) else [str(c) for c in cmd]


def parse(argv: list[str]):
    return build_parser().parse_args(argv)


@pytest.fixture(scope="module")
def services() -> dict:
    return compose()["services"]


def test_every_arena_service_is_one_image_built_from_the_dockerfile(services):
    assert (REPO / "Dockerfile").is_file()
    assert sorted(n for n, s in services.items() if s.get("build")) == sorted(ARENA_SERVICES)
    for name in ARENA_SERVICES:
        assert services[name]["image"] == services["tracker"]["image"]
        assert services[name]["build"]["context"] == "."
    dockerfile = (REPO / "Dockerfile").read_text()
    assert 'ENTRYPOINT ["arena"]' in dockerfile
    assert 'pip install "torch==2.13.0" ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"}' in dockerfile
    assert re.search(r'^ARG TORCH_INDEX_URL=""$', dockerfile, re.M)
    assert "://" not in dockerfile  # no registry or host is written into the repository


def test_the_router_image_matches_the_zenoh_binding(services):
    router = services["router"]
    assert router["image"] == f"eclipse/zenoh:{importlib.metadata.version('eclipse-zenoh')}"
    assert router["command"][:2] == ["--listen", "tcp/0.0.0.0:7447"]  # reachable from the other containers
    assert router["ports"] == ["127.0.0.1:7447:7447"]


@pytest.mark.parametrize("name", ARENA_SERVICES)
def test_each_command_parses_and_is_a_client_of_the_router(services, name):
    args = parse(command(services[name]))
    assert args.connect == [ROUTER] and args.mode in (None, "client") and args.listen == []
    assert args.zenoh_config is None
    assert callable(args.func)
    assert services[name]["depends_on"]["router"]["condition"] == "service_healthy"


@pytest.mark.parametrize("name", [*ARENA_SERVICES, "router", "postgres"])
def test_every_service_has_a_health_check(services, name):
    check = services[name]["healthcheck"]
    assert check["test"][0] == "CMD" and len(check["test"]) > 1
    assert {"interval", "timeout", "retries"} <= check.keys()
    if name in ARENA_SERVICES:
        assert check["test"][1] == "arena"
        probe = parse(check["test"][2:])
        assert probe.command == "health"
        assert probe.http or probe.connect == [ROUTER]


def _probe(services, name):
    return parse(services[name]["healthcheck"]["test"][2:])


def test_health_checks_probe_what_their_service_provides(services):
    agent = parse(command(services["agent"]))
    assert _probe(services, "agent").liveliness == keys.agent_alive(agent.namespace)
    robot = parse(command(services["robot"]))
    assert _probe(services, "robot").liveliness == keys.robot_alive(robot.namespace)
    tracker = parse(command(services["tracker"]))
    namespace = tracker.robot[0].split("=", 1)[1]
    assert _probe(services, "tracker").sample == keys.tracker_status(namespace)
    serve = parse(command(services["evaluation"]))
    assert _probe(services, "evaluation").http == f"http://127.0.0.1:{serve.port}/api/health"


def test_one_robot_is_named_alike_everywhere(services):
    tracker, agent = parse(command(services["tracker"])), parse(command(services["agent"]))
    robot = parse(command(services["robot"]))
    assert tracker.robot == [f"{robot.marker_id}={robot.namespace}"]
    assert agent.namespace == robot.namespace and agent.pose == "tracker"
    assert tracker.source == "zenoh" and robot.camera


def test_the_tracker_reads_the_camera_model_the_virtual_robot_writes(services):
    tracker, robot = parse(command(services["tracker"])), parse(command(services["robot"]))
    assert tracker.camera == robot.write_camera_info
    mount = str(PurePosixPath(tracker.camera).parent)
    assert f"arena-camera:{mount}:ro" in services["tracker"]["volumes"]
    assert f"arena-camera:{mount}" in services["robot"]["volumes"]


def test_only_the_evaluation_service_binds_all_interfaces_inside_its_container(services):
    serve = parse(command(services["evaluation"]))
    assert serve.host == "0.0.0.0"
    assert services["evaluation"]["ports"] == [f"127.0.0.1:{serve.port}:{serve.port}"]
    for name in ("tracker", "agent", "robot"):
        assert "ports" not in services[name]


def test_publishing_beyond_this_host_is_an_explicit_choice():
    opened = compose({"ARENA_BIND": "0.0.0.0"})["services"]
    assert opened["router"]["ports"] == ["0.0.0.0:7447:7447"]
    assert opened["evaluation"]["ports"] == ["0.0.0.0:8000:8000"]


def test_sqlite_lives_in_the_data_volume_by_default(services):
    serve = parse(command(services["evaluation"]))
    url = Settings(data_dir=serve.data_dir, db_url=serve.db).database_url
    assert make_url(url).get_backend_name() == "sqlite"
    assert PurePosixPath(make_url(url).database).parent == PurePosixPath(serve.data_dir)
    assert f"arena-data:{serve.data_dir}" in services["evaluation"]["volumes"]


def test_profiles_sim_and_postgres(services):
    assert services["robot"]["profiles"] == ["sim"]
    assert services["postgres"]["profiles"] == ["postgres"]
    assert {n for n, s in services.items() if "profiles" not in s} == {"router", "tracker", "agent", "evaluation"}
    for name, optional in (("tracker", "robot"), ("evaluation", "postgres")):
        assert services[name]["depends_on"][optional] == {"condition": "service_healthy", "required": False}


def test_the_sim_profile_runs_sessions_unattended():
    serve = parse(command(compose({"ARENA_SERVE_ARGS": "--sim"})["services"]["evaluation"]))
    assert serve.sim and serve.connect == [ROUTER]


def test_the_postgres_profile_url_is_one_the_evaluation_service_accepts(tmp_path):
    doc = compose()
    url = doc["x-postgres-url"]
    assert url == POSTGRES_URL
    assert f"ARENA_DB_URL={url}" in COMPOSE.read_text() and f"ARENA_DB_URL={url}" in (REPO / "README.md").read_text()
    serve = parse(command(compose({"ARENA_DB_URL": url})["services"]["evaluation"]))
    settings = Settings(data_dir=tmp_path, db_url=serve.db)
    engine = create_engine(settings.database_url)  # validates the URL and loads the driver; does not connect
    try:
        assert engine.dialect.name == "postgresql" and engine.driver == "psycopg"
        assert engine.url.host in doc["services"] and engine.url.port == 5432
        pg = doc["services"]["postgres"]["environment"]
        assert (engine.url.username, engine.url.password, engine.url.database) == (
            pg["POSTGRES_USER"], pg["POSTGRES_PASSWORD"], pg["POSTGRES_DB"])
    finally:
        engine.dispose()
    secret = compose({"ARENA_DB_PASSWORD": "s3cret"})
    password = secret["services"]["postgres"]["environment"]["POSTGRES_PASSWORD"]
    assert password == "s3cret" and make_url(secret["x-postgres-url"]).password == password


def test_the_interpolation_helper_refuses_what_it_does_not_model():
    with pytest.raises(AssertionError):
        interpolate("${NAME:?required}", {})
    assert interpolate({"a": ["${X:-1}", "${Y}"]}, {"Y": "2"}) == {"a": ["1", "2"]}
