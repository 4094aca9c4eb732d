"""The API's bearer token: one shared secret for every request that changes data or moves the robot.

If none is configured, a token is generated at first start, printed once, and stored with owner-only
permissions (0600). Reads are open to loopback clients (the dashboard on the lab machine); everyone
else needs the token for reads too. Behind a reverse proxy on the same host every client looks local,
so such a proxy must require its own authentication.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
import stat
import sys
from pathlib import Path
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

bearer = HTTPBearer(auto_error=False, description="the token printed at first start (stored in the data dir)")
Credentials = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


class TokenFileError(ValueError):
    """The token file is unsafe or unreadable."""


def read_token(path: Path) -> str:
    try:
        mode = path.stat().st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise TokenFileError(f"token file {path} is accessible by other users (mode {stat.S_IMODE(mode):o}); "
                                 f"run: chmod 600 {path}")
        token = path.read_text().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise TokenFileError(f"cannot read token file {path}: {exc}") from None
    if len(token) < 16:
        raise TokenFileError(f"token file {path} holds no token of at least 16 characters")
    return token


def ensure_token(path: Path) -> str:
    """The token stored at ``path``; generated (and printed once) if the file does not exist."""
    if path.exists():
        return read_token(path)
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:  # another service instance created it just now
        return read_token(path)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    print(f"arena serve: generated the API token (shown once; stored in {path}, mode 600):\n  {token}",
          file=sys.stderr, flush=True)
    return token


def is_loopback(host: str | None) -> bool:
    try:
        return host is not None and ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _valid(request: Request, credentials: HTTPAuthorizationCredentials | None) -> bool:
    expected: str = request.app.state.token
    return credentials is not None and secrets.compare_digest(credentials.credentials.encode(), expected.encode())


def _unauthorized(what: str) -> HTTPException:
    return HTTPException(status.HTTP_401_UNAUTHORIZED, detail=f"{what} needs the API token: send "
                         "'Authorization: Bearer <token>' (printed at first start, stored in the data dir)",
                         headers={"WWW-Authenticate": "Bearer"})


async def require_token(request: Request, credentials: Credentials) -> None:
    if not _valid(request, credentials):
        raise _unauthorized("this request")


async def require_read_access(request: Request, credentials: Credentials) -> None:
    if not (is_loopback(request.client.host if request.client else None) or _valid(request, credentials)):
        raise _unauthorized("reading from a non-loopback address")
