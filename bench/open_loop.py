"""An open-loop HTTP load generator, in a process of its own: GET requests at fixed times, whatever the server
does, each request's latency counted from the time it was due (so a stalled server is charged for every
request it held up, not only the one it was busy with: no coordinated omission).

Request ``i`` is due at ``start + i / rps`` and cycles through ``--path``. Each is sent on an asyncio task of
its own over a pool of at most ``--connections`` kept-alive HTTP/1.1 connections (asyncio streams, h11 for the
protocol: a tenth of httpx's CPU a request, so the generator keeps its schedule on a busy machine); a request
that waits for a free connection waits inside its latency. The first ``--warmup`` seconds (connections
opening) are sent but not kept. The JSON written to ``--out``: per request [due offset s, send lag s (task
start minus due), latency s (completion minus due), HTTP status or 0 for an error], the errors by type, and
this process's CPU seconds and wall seconds.

    .venv/bin/python bench/open_loop.py --url http://127.0.0.1:8000 --rps 100 --seconds 60 --path /api/health --out r.json
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time
from collections import Counter
from pathlib import Path
from urllib.parse import urlsplit

import h11

READ_BYTES = 65536
KEEP_IDLE_S = 4.0  # s an idle connection is reused for


class Connection:
    """One kept-alive HTTP/1.1 connection."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, host: str) -> None:
        self.reader, self.writer, self.host = reader, writer, host
        self.h11 = h11.Connection(h11.CLIENT)

    async def get(self, path: str) -> int:
        """GET ``path``; the status once the whole body is read."""
        request = h11.Request(method="GET", target=path, headers=[("Host", self.host), ("Accept", "*/*")])
        self.writer.write(self.h11.send(request) + self.h11.send(h11.EndOfMessage()))
        status = 0
        while True:
            event = self.h11.next_event()
            if event is h11.NEED_DATA:
                data = await self.reader.read(READ_BYTES)
                if not data:
                    raise ConnectionError("the server closed the connection")
                self.h11.receive_data(data)
            elif isinstance(event, h11.Response):
                status = event.status_code
            elif isinstance(event, h11.EndOfMessage):
                self.h11.start_next_cycle()
                return status

    def close(self) -> None:
        self.writer.close()


class Pool:
    """At most ``size`` connections to ``host:port``, opened as needed, reused when idle for less than
    :data:`KEEP_IDLE_S` (the server closes idle ones after its keep-alive timeout, 5 s for uvicorn's default and
    the service's); a request on a reused connection that the server closed meanwhile is sent again once on a
    new one, as browsers and httpx do."""

    def __init__(self, host: str, port: int, size: int) -> None:
        self.host, self.port = host, port
        self.idle: list[tuple[float, Connection]] = []  # (idle since, connection), newest last
        self.slots = asyncio.Semaphore(size)

    async def _open(self) -> Connection:
        reader, writer = await asyncio.open_connection(self.host, self.port)
        return Connection(reader, writer, f"{self.host}:{self.port}")

    def _reusable(self) -> Connection | None:
        now = time.monotonic()
        while self.idle:
            since, conn = self.idle.pop()
            if now - since < KEEP_IDLE_S and not conn.reader.at_eof():
                return conn
            conn.close()
        return None

    async def get(self, path: str) -> int:
        async with self.slots:
            conn = self._reusable()
            if conn is None:
                conn = await self._open()
            else:
                try:
                    status = await conn.get(path)
                except ConnectionError:  # closed by the server while idle: once more, on a new connection
                    conn.close()
                    conn = await self._open()
                else:
                    self.idle.append((time.monotonic(), conn))
                    return status
            try:
                status = await conn.get(path)
            except BaseException:
                conn.close()
                raise
            self.idle.append((time.monotonic(), conn))
            return status

    def close(self) -> None:
        for _, conn in self.idle:
            conn.close()


async def run(url: str, paths: list[str], rps: float, seconds: float, warmup: float, connections: int,
              timeout: float) -> tuple[list[list[float]], Counter[str]]:
    where = urlsplit(url)
    pool = Pool(where.hostname, where.port or 80, connections)
    kept: list[list[float]] = []
    errors: Counter[str] = Counter()
    loop = asyncio.get_running_loop()

    async def one(i: int, due: float) -> None:
        lag = loop.time() - due
        try:
            status = await asyncio.wait_for(pool.get(paths[i % len(paths)]), timeout)
        except (OSError, TimeoutError, h11.ProtocolError) as exc:
            status = 0
            errors[type(exc).__name__] += 1
        offset = due - start - warmup
        if offset >= 0:
            kept.append([offset, lag, loop.time() - due, status])

    start = loop.time() + 0.05
    tasks = []
    for i in range(int((warmup + seconds) * rps)):
        due = start + i / rps
        await asyncio.sleep(max(0.0, due - loop.time()))
        tasks.append(asyncio.create_task(one(i, due)))
    await asyncio.gather(*tasks)
    pool.close()
    kept.sort()
    return kept, errors


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", required=True)
    ap.add_argument("--path", action="append", required=True, help="request path (repeatable: cycled through)")
    ap.add_argument("--rps", type=float, default=100.0)
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds kept, after the warm-up")
    ap.add_argument("--warmup", type=float, default=2.0)
    ap.add_argument("--connections", type=int, default=64)
    ap.add_argument("--timeout", type=float, default=30.0)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    cpu, wall = time.process_time(), time.monotonic()
    kept, errors = asyncio.run(run(args.url, args.path, args.rps, args.seconds, args.warmup, args.connections,
                                   args.timeout))
    args.out.write_text(json.dumps({"requests": kept, "errors": dict(errors), "cpu_s": time.process_time() - cpu,
                                    "wall_s": time.monotonic() - wall}))


if __name__ == "__main__":
    main()
