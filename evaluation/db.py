"""Engine set-up and schema migrations.

SQLite gets WAL (readers never block the runner's writes), foreign keys on, ``synchronous=FULL`` (a
committed trial survives a power cut, not only a crash) and ``BEGIN IMMEDIATE`` for write transactions,
so two writers queue on the busy timeout instead of failing with "database is locked" half-way through.
Migrations are the Alembic scripts shipped in ``evaluation/migrations``; :func:`migrate` runs them
programmatically, so users never need an ``alembic.ini``.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import sqlalchemy as sa
from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy.engine import Engine, make_url

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
WRITE = "arena_write"  # execution option marking a write transaction
BUSY_TIMEOUT_S = 30.0


class DatabaseError(ValueError):
    """The database cannot be used: a bad URL, unreachable, or its schema is newer than this program."""


def _sqlite_pragmas(engine: Engine) -> None:
    @sa.event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record) -> None:
        dbapi_conn.isolation_level = None  # let SQLAlchemy's begin event issue BEGIN itself
        cur = dbapi_conn.cursor()
        for pragma in ("journal_mode=WAL", "foreign_keys=ON", "synchronous=FULL", f"busy_timeout={int(BUSY_TIMEOUT_S * 1000)}"):
            cur.execute(f"PRAGMA {pragma}")
        cur.close()

    @sa.event.listens_for(engine, "begin")
    def _on_begin(conn) -> None:
        conn.exec_driver_sql("BEGIN IMMEDIATE" if conn.get_execution_options().get(WRITE) else "BEGIN")


def _redacted(url: str) -> str:
    try:
        return make_url(url).render_as_string(hide_password=True)
    except sa.exc.ArgumentError:
        return url


def _owner_only(database: Path) -> None:
    """The SQLite file made 0600 before SQLite opens it (created so when missing, else chmod-ed: a file left
    world-readable by an older version or another umask); SQLite gives its -wal and -shm files the same mode."""
    with contextlib.suppress(FileExistsError):
        os.close(os.open(database, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    for path in (database, database.with_name(database.name + "-wal"), database.with_name(database.name + "-shm")):
        if path.exists() and path.stat().st_uid == os.geteuid():
            path.chmod(0o600)


def create_engine(url: str) -> Engine:
    """An engine for ``url``; for a SQLite file, its directory is created (owner-only) if missing, and the file
    is made owner-only (0600)."""
    try:
        parsed = make_url(url)
        sqlite = parsed.get_backend_name() == "sqlite"
        connect_args = {"check_same_thread": False, "timeout": BUSY_TIMEOUT_S} if sqlite else {}
        engine = sa.create_engine(parsed, connect_args=connect_args, pool_pre_ping=not sqlite)
    except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as exc:
        raise DatabaseError(f"database URL {_redacted(url)!r}: {exc} (expected sqlite:///path/arena.db or "
                            "postgresql+psycopg://user:password@host/dbname)") from None
    if sqlite:
        if parsed.database and parsed.database != ":memory:":
            database = Path(parsed.database).expanduser()
            database.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            _owner_only(database)
        _sqlite_pragmas(engine)
    return engine


def alembic_config(connection: sa.Connection | None = None) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.attributes["connection"] = connection
    return cfg


def head_revision() -> str:
    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def migrate(engine: Engine) -> None:
    """Bring the schema to the newest revision (a no-op when it is there already)."""
    try:
        current = current_revision(engine)
    except sa.exc.OperationalError as exc:
        raise DatabaseError(f"cannot open database {engine.url.render_as_string(hide_password=True)}: {exc.orig}") from None
    scripts = ScriptDirectory.from_config(alembic_config())
    if current is not None and current not in {rev.revision for rev in scripts.walk_revisions()}:
        raise DatabaseError(f"database schema revision {current!r} is newer than this arena version "
                            f"(knows up to {head_revision()!r}); upgrade arena")
    if current == scripts.get_current_head():
        return
    with engine.begin() as conn:
        command.upgrade(alembic_config(conn), "head")
