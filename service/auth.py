"""Optional API keys: with ``API_KEYS`` set, every /v1 route needs ``Authorization: Bearer <key>``."""

from __future__ import annotations

import hashlib
import hmac
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from .errors import NotAuthenticated

bearer = HTTPBearer(auto_error=False, description="an API key, when the service has API_KEYS set")


async def client_id(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]
) -> str:
    """Who is asking: a hash of the API key, or ``"anonymous"`` when the service has no keys."""
    keys = request.app.state.settings.api_keys
    if not keys:
        return "anonymous"
    given = credentials.credentials if credentials is not None else ""
    if not any(hmac.compare_digest(given.encode(), key.encode()) for key in keys):
        raise NotAuthenticated(
            "this service needs an API key: send `Authorization: Bearer <key>`"
            + (" (the key given is not valid)" if given else "")
        )
    return "key-" + hashlib.sha256(given.encode()).hexdigest()[:16]


ClientDep = Annotated[str, Depends(client_id)]
