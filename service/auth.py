"""Optional API keys: with ``API_KEYS`` set, every /v1 route needs ``Authorization: Bearer <key>``."""

from __future__ import annotations

import hashlib
import hmac
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from store import ANONYMOUS

from .errors import NotAuthenticated

bearer = HTTPBearer(auto_error=False, description="an API key, when the service has API_KEYS set")


def identify(scope, keys: list[str]) -> str:
    """Who sends a request (its ASGI ``scope``): a hash of its API key, or ``"anonymous"`` when
    the service has no keys or the path is not under ``/v1`` (health, metrics, the page); raises
    :class:`NotAuthenticated` for a ``/v1`` request without a valid key."""
    if not keys or not scope["path"].startswith("/v1"):
        return ANONYMOUS
    header = dict(scope["headers"]).get(b"authorization", b"")
    scheme, _, given = header.partition(b" ")
    given = given.strip() if scheme.lower() == b"bearer" else b""
    if not any(hmac.compare_digest(given, key.encode()) for key in keys):
        raise NotAuthenticated(
            "this service needs an API key: send `Authorization: Bearer <key>`"
            + (" (the key given is not valid)" if given else "")
        )
    return "key-" + hashlib.sha256(given).hexdigest()[:16]


async def client_id(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]
) -> str:
    """The client :class:`~service.middleware.ApiKeyGuard` identified (the ``bearer`` scheme is
    declared here for the OpenAPI document)."""
    client = request.scope.get("state", {}).get("client")
    return client if client is not None else identify(request.scope, request.app.state.settings.api_keys)


ClientDep = Annotated[str, Depends(client_id)]
