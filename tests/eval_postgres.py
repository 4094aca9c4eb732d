"""A throw-away PostgreSQL server for the evaluation store tests (initdb + pg_ctl in a temp dir).

As root, the server runs as the unprivileged ``postgres`` user via ``runuser`` (PostgreSQL refuses to
run as root). :func:`unavailable_reason` says why no server can be started here, for a skip message.
"""

from __future__ import annotations

import os
import pwd
import shutil
import subprocess
import tempfile
import uuid
from pathlib import Path

from helpers import free_port

PG_BIN = Path(os.environ.get("ARENA_PG_BIN", "/usr/lib/postgresql/15/bin"))
RUN_AS = "postgres"


def _is_root() -> bool:
    return os.geteuid() == 0


def unavailable_reason() -> str | None:
    if not (PG_BIN / "initdb").is_file() or not (PG_BIN / "pg_ctl").is_file():
        return f"PostgreSQL server binaries not found in {PG_BIN} (set ARENA_PG_BIN)"
    if _is_root():
        if shutil.which("runuser") is None:
            return "running as root and runuser is missing (PostgreSQL refuses to run as root)"
        try:
            pwd.getpwnam(RUN_AS)
        except KeyError:
            return f"running as root and there is no unprivileged user {RUN_AS!r} to run PostgreSQL as"
    return None


class PostgresServer:
    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="arena-pg-"))
        self.data = self.dir / "data"
        self.port = free_port()

    def _run(self, *argv: str) -> None:
        cmd = [str(PG_BIN / argv[0]), *argv[1:]]
        if _is_root():
            cmd = ["runuser", "-u", RUN_AS, "--", *cmd]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        if done.returncode != 0:
            raise RuntimeError(f"{argv[0]} failed ({done.returncode}): {done.stderr.strip() or done.stdout.strip()}")

    def start(self) -> PostgresServer:
        if _is_root():
            shutil.chown(self.dir, RUN_AS)
        self._run("initdb", "-D", str(self.data), "-U", "arena", "--auth=trust", "-E", "UTF8", "--no-sync")
        options = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._run("pg_ctl", "-D", str(self.data), "-o", options, "-l", str(self.dir / "server.log"), "-w", "-t", "30", "start")
        return self

    def stop(self) -> None:
        try:
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)

    def url(self, dbname: str = "postgres") -> str:
        return f"postgresql+psycopg://arena@127.0.0.1:{self.port}/{dbname}"

    def new_database(self) -> str:
        """URL of a fresh, empty database."""
        import psycopg

        name = f"t_{uuid.uuid4().hex[:12]}"
        with psycopg.connect(f"host=127.0.0.1 port={self.port} user=arena dbname=postgres", autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)
