"""Where the evaluation service keeps its data and how it is reached (pydantic-settings).

Defaults suit one lab machine: a SQLite file and the API token in ``./data``, training runs read from
``./runs``, the service on 127.0.0.1:8000. A PostgreSQL URL (``postgresql+psycopg://user@host/db``) works as
``db_url``. ``arena serve`` passes its flags as init arguments, which win over the environment; the
environment supplies exactly two fields, under the names the service has always read (:data:`ENV`), and
nothing else is taken from it (a shell's ``ARENA_DB_URL`` for Docker Compose must not move a local service's
database). Route handlers get the app's settings through ``Depends(evaluation.api.deps.get_settings)``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator
from pydantic.fields import FieldInfo
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
DATA_ENV = "ARENA_DATA_DIR"
RUNS_ENV = "ARENA_RUNS_DIR"
ENV = {"data_dir": DATA_ENV, "runs_dir": RUNS_ENV}  # field -> environment variable


def default_static_dir() -> Path:
    import web

    return Path(web.__file__).resolve().parent / "static"


class _NamedEnvironment(PydanticBaseSettingsSource):
    """The fields of :data:`ENV`, from their variables; no other field is read from the environment."""

    def get_field_value(self, field: FieldInfo, field_name: str) -> tuple[Any, str, bool]:
        name = ENV.get(field_name)
        return (os.environ.get(name) if name else None), field_name, False

    def __call__(self) -> dict[str, Any]:
        return {field: os.environ[name] for field, name in ENV.items() if name in os.environ}


class Settings(BaseSettings):
    model_config = SettingsConfigDict(frozen=True, extra="forbid")

    data_dir: Path = Field(Path("data"), description=f"SQLite file and token (${DATA_ENV}, default ./data)")
    db_url: str | None = Field(None, description="database URL; None: SQLite file arena.db in data_dir")
    token: str | None = Field(None, repr=False, description="API token; None: read (or create) token_file")
    token_file: Path | None = Field(None, description="None: token in data_dir")
    static_dir: Path | None = Field(default_factory=default_static_dir,
                                    description="the dashboard, served at / if the folder exists")
    worlds_dir: Path | None = Field(None, description="extra world YAML files, accepted by file stem")
    runs_dir: Path = Field(Path("runs"), description=f"training runs for the dashboard (${RUNS_ENV}, default ./runs)")
    allowed_hosts: tuple[str, ...] | None = Field(
        None, description="Host header names answered besides IP literals (``*.example.org`` patterns, ``*``: "
                          "any); None: any (an app built in-process; ``arena serve`` always sets it)")
    max_body_bytes: int = Field(1 << 20, ge=1, description="larger request bodies get 413, unread")
    body_timeout_s: float = Field(30.0, gt=0, description="a request body must arrive within this (else 408)")
    header_timeout_s: float = Field(10.0, gt=0, description="a connection must send a request head within this "
                                                            "of opening or of its last response, else it is closed")
    keep_alive_timeout_s: int = Field(5, ge=1, description="an idle keep-alive connection is closed after this")
    max_header_bytes: int = Field(16 * 1024, ge=1024, description="larger request heads get 400")
    max_connections: int | None = Field(None, ge=2, description="open connections past this close the oldest idle "
                                                                "one; None: from the open-file soft limit (256 of 1024)")

    @field_validator("data_dir", "runs_dir")
    @classmethod
    def _expand_home(cls, path: Path) -> Path:
        return path.expanduser()

    @classmethod
    def settings_customise_sources(cls, settings_cls: type[BaseSettings], init_settings: PydanticBaseSettingsSource,
                                   env_settings: PydanticBaseSettingsSource, dotenv_settings: PydanticBaseSettingsSource,
                                   file_secret_settings: PydanticBaseSettingsSource) -> tuple[PydanticBaseSettingsSource, ...]:
        return init_settings, _NamedEnvironment(settings_cls)

    @property
    def database_url(self) -> str:
        return self.db_url or f"sqlite:///{self.data_dir / 'arena.db'}"

    @property
    def token_path(self) -> Path:
        return self.token_file or self.data_dir / "token"

