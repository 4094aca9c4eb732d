"""uvicorn's HTTP protocol with limits on idle and slow connections, and the server configuration of
``arena serve``.

uvicorn 0.38 (h11) times out a connection only after a response (``timeout_keep_alive``), and any byte
received cancels even that timer: a socket that never sends a request, or sends its head a byte at a time,
stays open for ever, and a thousand of them use up the open-file limit. Its ``limit_concurrency`` does not
help: it counts those sockets too, then answers 503 to everyone. So here each connection must send a complete
request head within ``header_timeout_s`` of opening or of its last response, and past ``max_connections``
open connections the one idle the longest (no request in flight) is closed to make room, so a new client
is always served. The listen backlog is kept small: each loop turn asyncio accepts up to that many sockets,
and a socket accepted takes about four turns to be closed again, so that many times four are open beyond the
limit during a burst (and asyncio logs a traceback per refused accept once the open-file limit is reached).
"""

from __future__ import annotations

import asyncio
import functools
import resource

import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

from evaluation.settings import Settings

BACKLOG = 128


def default_max_connections() -> int:
    """Half of the open-file soft limit left after a burst of accepts (the other half for the database, Zenoh
    and the dashboard's files), at most 2048: 256 under the common limit of 1024."""
    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    soft = 8192 if soft == resource.RLIM_INFINITY else soft
    return max(16, min(2048, (soft - 4 * BACKLOG) // 2))


class GuardedH11Protocol(H11Protocol):
    """H11Protocol with a deadline for each request head and a cap on open connections."""

    def __init__(self, *args, header_timeout_s: float, max_connections: int, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.header_timeout_s, self.max_connections = header_timeout_s, max_connections
        self.idle_since = 0.0
        self._head_deadline: asyncio.TimerHandle | None = None

    def idle(self) -> bool:
        """No request in flight: never sent one, is sending its head, or its last response is done."""
        return self.cycle is None or self.cycle.response_complete

    def _await_head(self) -> None:
        self._cancel_head_deadline()
        self.idle_since = self.loop.time()
        self._head_deadline = self.loop.call_later(self.header_timeout_s, self._head_timed_out)

    def _cancel_head_deadline(self) -> None:
        if self._head_deadline is not None:
            self._head_deadline.cancel()
            self._head_deadline = None

    def _head_timed_out(self) -> None:
        self._head_deadline = None
        if self.idle():
            self.transport.close()

    def _make_room(self) -> None:
        open_ = [c for c in self.connections if not c.transport.is_closing()]
        excess = len(open_) - self.max_connections
        if excess <= 0:
            return
        idle = sorted((c for c in open_ if isinstance(c, GuardedH11Protocol) and c.idle()), key=lambda c: c.idle_since)
        for connection in idle[:excess]:
            connection.transport.close()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._await_head()
        self._make_room()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_deadline()
        super().connection_lost(exc)

    def handle_events(self) -> None:
        super().handle_events()
        if not self.idle():  # a complete head arrived: the request is the app's now
            self._cancel_head_deadline()

    def on_response_complete(self) -> None:
        super().on_response_complete()  # may start a pipelined request already received
        if self.idle() and not self.transport.is_closing():
            self._await_head()


def server_config(app, settings: Settings, host: str, port: int, **options) -> uvicorn.Config:
    """uvicorn's configuration for ``app`` with the connection limits of ``settings``."""
    protocol = functools.partial(GuardedH11Protocol, header_timeout_s=settings.header_timeout_s,
                                 max_connections=settings.max_connections or default_max_connections())
    return uvicorn.Config(app, host=host, port=port, http=protocol, backlog=BACKLOG,
                          timeout_keep_alive=settings.keep_alive_timeout_s,
                          h11_max_incomplete_event_size=settings.max_header_bytes, **options)
