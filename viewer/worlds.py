"""The world of each trial's session, read from the evaluation service (``arena foxglove --service URL``): the
node learns a session's id from the trial events and reads its world as the dashboard does
(``GET /api/sessions/{id}``, then ``GET /api/worlds/{name}``), so a day of sessions in several worlds needs no
restart and a world only the service's ``--worlds-dir`` holds is drawn too."""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable

import httpx

from domain.world import World

log = logging.getLogger(__name__)


class SessionWorlds:
    """Fetches the world of each new session id given to :meth:`follow` in a thread of its own (never in a
    Zenoh callback) and hands it to ``on_world``; a service that cannot be read is logged, never fatal."""

    def __init__(self, url: str, on_world: Callable[[World], None], token: str | None = None,
                 timeout: float = 5.0) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.client = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout)
        self.on_world = on_world
        self._last: int | None = None
        self._queue: queue.SimpleQueue[int | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="foxglove-worlds", daemon=True)
        self._thread.start()

    def follow(self, session_id: int) -> None:
        if session_id != self._last:
            self._last = session_id
            self._queue.put(session_id)

    def world_of(self, session_id: int) -> World:
        session = self.client.get(f"/api/sessions/{session_id}")
        session.raise_for_status()
        world = self.client.get(f"/api/worlds/{session.json()['world']}")
        world.raise_for_status()
        return World.model_validate(world.json())

    def _run(self) -> None:
        while (session_id := self._queue.get()) is not None:
            try:
                world = self.world_of(session_id)
            except (httpx.HTTPError, ValueError, KeyError) as exc:
                log.warning("cannot read the world of session %d from %s: %s", session_id, self.client.base_url, exc)
                continue
            self.on_world(world)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=10)
        self.client.close()
