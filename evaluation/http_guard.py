"""ASGI middleware at the HTTP edge, in front of routing and authentication: which Host names are answered,
how much request body is read, and the security headers every response carries.

The connection-level limits (idle and slow sockets, how many connections) live in
:mod:`evaluation.connection_guard`, where uvicorn's protocol sees a socket before any request exists.
"""

from __future__ import annotations

import asyncio
import ipaddress
import socket
from collections.abc import Iterable

from starlette.datastructures import Headers, MutableHeaders
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

# Everything from this origin only, no inline script, never framed (the dashboard and /docs load their scripts
# as files; /docs adds the hash of its one inline script, evaluation.api_docs). Inline styles stay allowed:
# the Plotly bundle writes its own CSS into <style> elements as it loads.
CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
       "connect-src 'self'; font-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'self'; "
       "frame-ancestors 'none'")
SECURITY_HEADERS = {"content-security-policy": CSP, "x-content-type-options": "nosniff",
                    "x-frame-options": "DENY", "referrer-policy": "no-referrer"}
WILDCARD_BINDS = {"", "0.0.0.0", "::"}


def _host_of(header: str) -> str:
    """The host part of a Host header: ``[::1]:8000`` -> ``::1``, ``name:8000`` -> ``name``."""
    if header.startswith("["):
        return header[1:].partition("]")[0]
    return header.rpartition(":")[0] if header.count(":") == 1 else header


def is_ip_literal(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def host_names(bind: str, extra: Iterable[str] = ()) -> tuple[str, ...]:
    """The Host names ``arena serve --host bind`` answers besides IP literals: localhost, ``bind`` when it is a
    name, this machine's own name when bound beyond loopback, and the ``--allowed-host`` names."""
    names = ["localhost", *extra]
    if bind not in WILDCARD_BINDS and not is_ip_literal(bind):
        names.append(bind)
    if bind in WILDCARD_BINDS or (is_ip_literal(bind) and not ipaddress.ip_address(bind).is_loopback):
        names.append(socket.gethostname())
    return tuple(dict.fromkeys(names))


class TrustedHosts:
    """Starlette's TrustedHostMiddleware for names, so a DNS-rebinding page (a name of the attacker's that
    resolves to this machine) gets 400 instead of the data open to loopback clients. IP literals always pass:
    a browser sends one only to the address it connected to, which no rebinding can reach (Starlette's own
    check also cannot parse a bracketed IPv6 literal)."""

    def __init__(self, app: ASGIApp, allowed_hosts: Iterable[str]) -> None:
        self.app = app
        self.by_name = TrustedHostMiddleware(app, allowed_hosts=list(allowed_hosts), www_redirect=False)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] in ("http", "websocket") and is_ip_literal(_host_of(Headers(scope=scope).get("host", ""))):
            await self.app(scope, receive, send)
        else:
            await self.by_name(scope, receive, send)


class BodyLimit:
    """Reads each request body before the app sees it, at most ``max_bytes`` of it: a larger one (announced by
    Content-Length, or counted while it streams) gets 413 unread, one that takes longer than ``timeout_s`` 408.
    FastAPI parses a JSON body before it checks the token, so without this one large POST costs memory
    before its 401."""

    def __init__(self, app: ASGIApp, max_bytes: int, timeout_s: float) -> None:
        self.app, self.max_bytes, self.timeout_s = app, max_bytes, timeout_s

    def _too_large(self) -> JSONResponse:
        return JSONResponse({"detail": f"the request body is larger than this service accepts "
                                       f"({self.max_bytes} bytes)"}, status_code=413)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = Headers(scope=scope).get("content-length", "0")
        if not length.isdigit() or int(length) > self.max_bytes:  # h11 refuses a malformed one before this
            await self._too_large()(scope, receive, send)
            return
        chunks, size = [], 0
        try:
            async with asyncio.timeout(self.timeout_s):
                while True:
                    message = await receive()
                    if message["type"] == "http.disconnect":
                        return
                    chunks.append(message.get("body", b""))
                    size += len(chunks[-1])
                    if size > self.max_bytes:
                        await self._too_large()(scope, receive, send)
                        return
                    if not message.get("more_body", False):
                        break
        except TimeoutError:
            response = JSONResponse({"detail": f"the request body did not arrive within {self.timeout_s:g} s"},
                                    status_code=408, headers={"Connection": "close"})
            await response(scope, receive, send)
            return
        body, replayed = b"".join(chunks), False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()  # only http.disconnect is left
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}

        await self.app(scope, replay, send)


class SecurityHeaders:
    """:data:`SECURITY_HEADERS` on every response, unless the route set its own (``/docs``' CSP)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in SECURITY_HEADERS.items():
                    headers.setdefault(name, value)
            await send(message)

        await self.app(scope, receive, send_with_headers)
