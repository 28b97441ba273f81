"""API keys: ``Authorization: Bearer KEY`` or ``X-API-Key: KEY``.

Mutating endpoints need a key with the ``write`` role; reads need any known key, unless
``open_reads`` is set. No key: 401; a key that is not known: 401; a known key without the
right: 403. Keys are compared in constant time (sha256 digests, every configured key looked
at) and never logged or echoed.
"""

from __future__ import annotations

import hashlib
import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer

_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer KEY")
_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="X-API-Key: KEY")


def _digest(key: str) -> bytes:
    return hashlib.sha256(key.encode("utf-8", "surrogatepass")).digest()


class KeyRing:
    """The configured keys, as digests with their roles."""

    def __init__(self, keys: dict[str, str]):
        self._entries = [(_digest(k), role) for k, role in keys.items()]

    def role(self, key: str) -> str | None:
        """The role of ``key``, or ``None``; constant time in the key's content."""
        probe = _digest(key)
        found = None
        for digest, role in self._entries:  # no early exit
            if hmac.compare_digest(probe, digest):
                found = role
        return found


def _unauthorised(message: str) -> HTTPException:
    return HTTPException(status.HTTP_401_UNAUTHORIZED, message,
                         headers={"WWW-Authenticate": "Bearer"})


def _presented(bearer: HTTPAuthorizationCredentials | None, header: str | None) -> str | None:
    if header:
        return header
    if bearer is not None and bearer.credentials:
        return bearer.credentials
    return None


def presented_key(request: Request) -> str | None:
    """The key a request carries (``X-API-Key``, else ``Authorization: Bearer``), if any."""
    header = request.headers.get("x-api-key")
    if header:
        return header
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    return credentials.strip() or None if scheme.lower() == "bearer" else None


def has_valid_key(request: Request) -> bool:
    """Whether the request carries a configured key (any role)."""
    key = presented_key(request)
    return key is not None and request.app.state.keys.role(key) is not None


def client_identity(request: Request) -> str:
    """Whom per-client limits count: the key's digest (a valid key), else the client's
    address."""
    key = presented_key(request)
    if key is not None and request.app.state.keys.role(key) is not None:
        return "key:" + _digest(key).hex()[:16]
    return "addr:" + (request.client.host if request.client else "unknown")


def require(right: str):
    """A dependency that admits a request with ``right`` (``"read"`` or ``"write"``)."""

    def check(request: Request,
              bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
              header: Annotated[str | None, Depends(_header)]) -> str | None:
        ring: KeyRing = request.app.state.keys
        open_reads: bool = request.app.state.settings.open_reads
        key = _presented(bearer, header)
        if key is None:
            if right == "read" and open_reads:
                return None
            raise _unauthorised("an API key is required (Authorization: Bearer KEY or "
                                "X-API-Key: KEY)")
        role = ring.role(key)
        if role is None:
            if right == "read" and open_reads:
                return None
            raise _unauthorised("the API key is not valid")
        if right == "write" and role != "write":
            raise HTTPException(status.HTTP_403_FORBIDDEN,
                                "this API key may only read (it has the 'read' role)")
        return role

    return check


read_access = require("read")
write_access = require("write")
