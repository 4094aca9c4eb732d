"""A typed client of the evaluation service's HTTP API (httpx), speaking the models of :mod:`evaluation.schemas`.

``arena.pipeline`` drives the service with it (``arena demo``, ``arena reproduce``, the end-to-end tests); any
script can too::

    with EvaluationClient("http://127.0.0.1:8000", token=token) as api:
        session = api.create_session(SessionCreate(name="lab", world="stage2", algorithm="ddqn"))
        trial = api.start_trial(session.id)

A connection that fails to open (the service not listening yet, or restarting) is retried by httpx's transport
(``retries`` times, backing off 0, 0.5, 1, 2 s, ...); only the connect is retried, so no request is ever sent
twice. An error answer raises :class:`ApiError` with the service's message. Filters are checked against the
API's own query models before anything is sent. :meth:`EvaluationClient.get` and :meth:`EvaluationClient.post`
return the decoded JSON of any route, for the few without a model here (statistics, live state).
"""

from __future__ import annotations

import time
from typing import Any, TypeVar

import httpx
from pydantic import BaseModel, TypeAdapter

from evaluation.api.query import EventQuery, ResultFilter, SessionQuery, TrialQuery
from evaluation.schemas import (
    AbortRequest,
    EventOut,
    Health,
    OperatorAction,
    OutcomeOverride,
    SampleOut,
    SessionCreate,
    SessionOut,
    StopOut,
    StopRequest,
    TrialOut,
    TrialStart,
)

M = TypeVar("M", bound=BaseModel)
DEFAULT_TIMEOUT = 10.0  # s per request
DEFAULT_RETRIES = 3  # failed connects retried per request


class ApiError(RuntimeError):
    """The service answered ``status_code`` (4xx, 5xx); ``detail`` is its message."""

    def __init__(self, method: str, path: str, status_code: int, detail: Any) -> None:
        super().__init__(f"{method} {path}: HTTP {status_code}: {detail}")
        self.method, self.path, self.status_code, self.detail = method, path, status_code, detail


def _detail(response: httpx.Response) -> Any:
    try:
        return response.json()["detail"]
    except (ValueError, KeyError, TypeError):
        return response.text


def _load(model: type[M], data: Any) -> M:
    """``data`` as ``model``; fields the service computes (``TrialOut.state``) are output only."""
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k not in model.model_computed_fields}
    return model.model_validate(data)


def _load_list(model: type[M], data: Any) -> list[M]:
    return [_load(model, item) for item in TypeAdapter(list[dict[str, Any]]).validate_python(data)]


def _body(model: BaseModel | None) -> dict[str, Any]:
    return {} if model is None else model.model_dump(mode="json", exclude_unset=True)


def _params(query: type[BaseModel], filters: dict[str, Any]) -> dict[str, Any]:
    """``filters`` checked by the route's query model, as query parameters (unset ones left out)."""
    return query.model_validate(filters).model_dump(mode="json", exclude_unset=True, exclude_none=True)


class EvaluationClient:
    """The service at ``base_url``; ``token`` (settable later) goes with every request. ``http``: an httpx
    client to send through instead (e.g. FastAPI's TestClient; then ``base_url``, ``timeout`` and ``retries``
    are its own)."""

    def __init__(self, base_url: str = "", token: str = "", *, timeout: float = DEFAULT_TIMEOUT,
                 retries: int = DEFAULT_RETRIES, http: httpx.Client | None = None) -> None:
        self.http = http if http is not None else httpx.Client(
            base_url=base_url, timeout=timeout, transport=httpx.HTTPTransport(retries=retries))
        self.token = token

    @property
    def base(self) -> str:
        return str(self.http.base_url).rstrip("/")

    @property
    def token(self) -> str:
        return self._token

    @token.setter
    def token(self, token: str) -> None:
        self._token = token
        if token:
            self.http.headers["Authorization"] = f"Bearer {token}"
        else:
            self.http.headers.pop("Authorization", None)

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> EvaluationClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- any route --------------------------------------------------------------------------------------

    def request(self, method: str, path: str, *, json: Any = None, params: dict[str, Any] | None = None) -> httpx.Response:
        """The answer to ``method path``; :class:`ApiError` if it is an error (transport errors: httpx's)."""
        response = self.http.request(method, path, json=json, params=params)
        if response.is_error:
            raise ApiError(method, path, response.status_code, _detail(response))
        return response

    def get(self, path: str, params: dict[str, Any] | None = None) -> Any:
        """The decoded JSON of ``GET path`` (text for CSV, HTML, LaTeX)."""
        response = self.request("GET", path, params=params)
        return response.json() if response.headers.get("content-type", "").startswith("application/json") else response.text

    def post(self, path: str, body: Any = None) -> Any:
        """The decoded JSON of ``POST path`` with ``body`` (default ``{}``)."""
        return self.request("POST", path, json=body if body is not None else {}).json()

    # --- the service --------------------------------------------------------------------------------------

    def health(self) -> Health:
        return _load(Health, self.get("/api/health"))

    def wait_up(self, timeout: float = 60.0, period: float = 0.3) -> Health:
        """The service's health once it answers; TimeoutError if it does not within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self.health()
            except (httpx.TransportError, ApiError) as exc:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"the evaluation service at {self.base} did not answer within {timeout:.0f} s") from exc
                time.sleep(period)

    def worlds(self) -> list[str]:
        return TypeAdapter(list[str]).validate_python(self.get("/api/worlds"))

    # --- sessions -----------------------------------------------------------------------------------------

    def create_session(self, spec: SessionCreate) -> SessionOut:
        return _load(SessionOut, self.post("/api/sessions", _body(spec)))

    def sessions(self, **filters: Any) -> list[SessionOut]:
        """Filters: ``world``, ``algorithm``, ``limit``, ``offset``."""
        return _load_list(SessionOut, self.get("/api/sessions", _params(SessionQuery, filters)))

    def session(self, session_id: int) -> SessionOut:
        return _load(SessionOut, self.get(f"/api/sessions/{session_id}"))

    def session_trials(self, session_id: int) -> list[TrialOut]:
        return _load_list(TrialOut, self.get(f"/api/sessions/{session_id}/trials"))

    def start_trial(self, session_id: int, start: TrialStart | None = None) -> TrialOut:
        """Start the session's next planned trial (or ``start``'s slot)."""
        return _load(TrialOut, self.post(f"/api/sessions/{session_id}/trials", _body(start)))

    def confirm_start(self, session_id: int, action: OperatorAction | None = None) -> EventOut:
        """The operator confirms the robot is back at the start pose."""
        return _load(EventOut, self.post(f"/api/sessions/{session_id}/confirm-start", _body(action)))

    def resume_session(self, session_id: int, action: OperatorAction | None = None) -> SessionOut:
        """Lift a session's pause (after an emergency stop or a low battery)."""
        return _load(SessionOut, self.post(f"/api/sessions/{session_id}/resume", _body(action)))

    def emergency_stop(self, request: StopRequest | None = None) -> StopOut:
        """Stop one robot (``request.namespace``) or every robot now, abort its trial, pause its sessions."""
        return _load(StopOut, self.post("/api/stop", _body(request)))

    # --- trials -------------------------------------------------------------------------------------------

    def trials(self, **filters: Any) -> list[TrialOut]:
        """Filters: ``session_id``, ``world``, ``algorithm``, ``outcome``, ``state``, ``limit``, ``offset``."""
        return _load_list(TrialOut, self.get("/api/trials", _params(TrialQuery, filters)))

    def trial(self, trial_id: int) -> TrialOut:
        return _load(TrialOut, self.get(f"/api/trials/{trial_id}"))

    def trajectory(self, trial_id: int, source: str | None = None) -> list[SampleOut]:
        params = {"source": source} if source is not None else None
        return _load_list(SampleOut, self.get(f"/api/trials/{trial_id}/trajectory", params))

    def trial_events(self, trial_id: int) -> list[EventOut]:
        return _load_list(EventOut, self.get(f"/api/trials/{trial_id}/events"))

    def abort_trial(self, trial_id: int, request: AbortRequest | None = None) -> TrialOut:
        return _load(TrialOut, self.post(f"/api/trials/{trial_id}/abort", _body(request)))

    def override_outcome(self, trial_id: int, change: OutcomeOverride) -> TrialOut:
        return _load(TrialOut, self.post(f"/api/trials/{trial_id}/outcome", _body(change)))

    # --- results ------------------------------------------------------------------------------------------

    def stats(self, **filters: Any) -> dict[str, Any]:
        """``GET /api/stats`` as JSON (:class:`evaluation.stats.Stats`'s fields). Filters: ``world``,
        ``algorithm``, ``session_id``."""
        return self.get("/api/stats", _params(ResultFilter, filters))

    def events(self, **filters: Any) -> list[EventOut]:
        """The audit log. Filters: ``session_id``, ``limit``, ``offset``."""
        return _load_list(EventOut, self.get("/api/events", _params(EventQuery, filters)))

    def live_state(self, robots: list[str] | None = None) -> dict[str, Any]:
        """The latest value of every live channel of every robot (or of ``robots``)."""
        return self.get("/api/live/state", {"robot": robots} if robots else None)
