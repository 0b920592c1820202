"""Optional API keys: with ``API_KEYS`` set, every /v1 route needs ``Authorization: Bearer <key>``,
and ``/metrics`` needs ``METRICS_KEY`` (or, without one, any of the API keys)."""

from __future__ import annotations

import hashlib
import hmac
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from store import ANONYMOUS

from .errors import NotAuthenticated
from .settings import ServiceSettings

bearer = HTTPBearer(auto_error=False, description="an API key, when the service has API_KEYS set")


def bearer_key(scope) -> bytes:
    """The key a request (its ASGI ``scope``) sends as ``Authorization: Bearer <key>`` (empty
    without one)."""
    header = dict(scope["headers"]).get(b"authorization", b"")
    scheme, _, given = header.partition(b" ")
    return given.strip() if scheme.lower() == b"bearer" else b""


def require_key(scope, keys: list[str], need: str) -> bytes:
    """The key of a request that sends one of ``keys``; raises :class:`NotAuthenticated` saying
    ``need`` otherwise."""
    given = bearer_key(scope)
    if not any(hmac.compare_digest(given, key.encode()) for key in keys):
        raise NotAuthenticated(
            f"{need}: send `Authorization: Bearer <key>`" + (" (the key given is not valid)" if given else "")
        )
    return given


def identify(scope, keys: list[str]) -> str:
    """Who sends a request (its ASGI ``scope``): a hash of its API key, or ``"anonymous"`` when
    the service has no keys or the path is not under ``/v1`` (health, metrics, the page); raises
    :class:`NotAuthenticated` for a ``/v1`` request without a valid key."""
    if not keys or not scope["path"].startswith("/v1"):
        return ANONYMOUS
    given = require_key(scope, keys, "this service needs an API key")
    return "key-" + hashlib.sha256(given).hexdigest()[:16]


def metrics_keys(settings: ServiceSettings) -> list[str]:
    """The keys that open ``/metrics``: ``METRICS_KEY``, else the API keys (none: open)."""
    if settings.metrics_key is not None:
        return [settings.metrics_key.get_secret_value()]
    return settings.api_keys


async def client_id(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]
) -> str:
    """The client :class:`~service.middleware.ApiKeyGuard` identified (the ``bearer`` scheme is
    declared here for the OpenAPI document)."""
    client = request.scope.get("state", {}).get("client")
    return client if client is not None else identify(request.scope, request.app.state.settings.api_keys)


ClientDep = Annotated[str, Depends(client_id)]
