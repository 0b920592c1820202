"""Every error the API answers with, mapped to HTTP in one place.

The library, the store and the service's own modules raise domain errors; :data:`STATUS` maps
each class to a status (and headers), and :func:`install` answers them. Bodies are
``{"detail": "<message a user can act on>"}`` (FastAPI's own shape), never a traceback. Any
other error is a 500, answered by :class:`service.middleware.InternalErrors`.
"""

from __future__ import annotations

import logging

import redis
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from starlette.requests import ClientDisconnect

import shapespectra as ss
from store import MeshEvicted, NotFinished, NotFound, QuotaExceeded, ResultExpired

log = logging.getLogger("shapespectra.service")


class ServiceError(Exception):
    """Base class of the service's own domain errors."""


class UploadTooLarge(ServiceError):
    def __init__(self, limit: int):
        super().__init__(f"the upload is larger than the limit of {limit:,} bytes")


class RequestTooLarge(ServiceError):
    def __init__(self, limit: int):
        super().__init__(f"the request body is larger than the limit of {limit:,} bytes (MAX_REQUEST_BYTES)")


class UnsupportedFormat(ServiceError):
    """The upload's format is unknown, or could not be told."""


class MalformedBody(ServiceError):
    """The request body does not parse (multipart framing, a body cut off midway)."""


class NotAuthenticated(ServiceError):
    """An API key is needed and was not given, or is not valid."""


class NotConfigured(ServiceError):
    """The service runs without a Redis to talk to."""


class Overloaded(ServiceError):
    """More work of one kind is in flight than this process takes on (re-filters, upload reads):
    shed with a 503 and ``Retry-After`` instead of queued without end."""

    retry_after_seconds = 1


STATUS: dict[type[Exception], tuple[int, dict[str, str]]] = {
    ss.MeshError: (422, {}),
    ss.ParameterError: (422, {}),
    ss.FlowError: (422, {}),
    ss.DecompositionFileError: (422, {}),
    ss.ShapeSpectraError: (422, {}),  # any other error of the library's input checks
    NotFound: (404, {}),
    MeshEvicted: (410, {}),
    NotFinished: (409, {}),
    ResultExpired: (409, {}),
    QuotaExceeded: (429, {"Retry-After": str(QuotaExceeded.retry_after_seconds)}),
    UploadTooLarge: (413, {"Connection": "close"}),  # answered before the body's end
    RequestTooLarge: (413, {"Connection": "close"}),
    UnsupportedFormat: (415, {}),
    MalformedBody: (400, {}),
    NotAuthenticated: (401, {"WWW-Authenticate": "Bearer"}),
    NotConfigured: (503, {}),
    Overloaded: (503, {"Retry-After": str(Overloaded.retry_after_seconds)}),
}
"""Domain error class -> (HTTP status, headers)."""


def status_of(exc: Exception) -> tuple[int, dict[str, str]]:
    """The status and headers of a domain error (its nearest class in :data:`STATUS`)."""
    for cls in type(exc).__mro__:
        if cls in STATUS:
            return STATUS[cls]
    raise LookupError(f"{type(exc).__name__} has no HTTP status")


def error_response(exc: Exception) -> JSONResponse:
    """The answer to a domain error (for the middleware, which answers outside the app's handlers)."""
    status, headers = status_of(exc)
    return JSONResponse({"detail": str(exc)}, status_code=status, headers=headers or None)


SEND_JSON = "send a JSON object with content-type: application/json"


def validation_message(error: dict, content_type: str | None) -> str:
    """One validation error as a user can act on it: where, what, and for a body that is not a
    JSON object (not JSON at all, a form, an array), what to send instead."""
    place = [str(p) for p in error["loc"] if p != "body"]
    if error["type"] == "json_invalid":
        at = f" at character {place[0]}" if place else ""
        return f"the body is not valid JSON ({error.get('ctx', {}).get('error', 'JSON decode error')}{at}): {SEND_JSON}"
    if error["loc"] == ("body",) and error["type"] in ("model_attributes_type", "dict_type", "model_type"):
        return f"the body is not a JSON object (content-type: {content_type or 'none'}): {SEND_JSON}"
    where = ".".join(place)
    return f"{where}: {error['msg']}" if where else error["msg"]


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    async def domain_error(request: Request, exc: Exception):
        return error_response(exc)

    for cls in STATUS:
        app.add_exception_handler(cls, domain_error)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError):
        messages = [validation_message(error, request.headers.get("content-type")) for error in exc.errors()]
        return JSONResponse({"detail": "; ".join(messages)}, status_code=422)

    @app.exception_handler(ClientDisconnect)
    async def client_gone(request: Request, exc: ClientDisconnect):
        # nobody reads this answer; it is counted as a 400 (the client left), not a server error
        return JSONResponse(
            {"detail": "the request body was interrupted before its end; send it again"}, status_code=400
        )

    @app.exception_handler(redis.RedisError)
    async def redis_down(request: Request, exc: redis.RedisError):
        log.warning("redis unavailable: %s", exc)
        return JSONResponse(
            {"detail": f"the job store (Redis) is unavailable: {exc}; try again shortly"},
            status_code=503,
            headers={"Retry-After": "5"},
        )


ERROR_SCHEMA = {
    "title": "Error",
    "type": "object",
    "required": ["detail"],
    "properties": {"detail": {"type": "string", "description": "what went wrong, and what to change"}},
}
ERROR_DESCRIPTIONS = {
    "400": "malformed request body",
    "401": "an API key is needed (when the service has API_KEYS set)",
    "404": "no such resource",
    "409": "not finished (the message says its status)",
    "410": "the mesh expired or was evicted: upload it again",
    "413": "larger than the service's limit",
    "415": "unknown mesh format",
    "422": "invalid input: the message names the field and the allowed range",
    "429": "too many queued or running decompositions",
    "503": "the job store (Redis) is unavailable",
}


def document_errors(app: FastAPI) -> None:
    """Make the OpenAPI document tell the truth about errors: every /v1 error is ``Error``
    (``{"detail": str}``, not FastAPI's default list), with the statuses each route can answer."""

    def openapi() -> dict:
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(title=app.title, version=app.version, summary=app.summary, routes=app.routes)
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        components.pop("HTTPValidationError", None)
        components.pop("ValidationError", None)
        components["Error"] = ERROR_SCHEMA
        for path, operations in schema["paths"].items():
            if not path.startswith("/v1"):
                continue
            for method, operation in operations.items():
                responses = operation.setdefault("responses", {})
                codes = {"401", "422", "503"}
                if "{" in path:
                    codes.add("404")
                if method == "post" and path in ("/v1/decompositions", "/v1/batches"):
                    codes.update({"404", "410", "429"})
                if path == "/v1/meshes" and method == "post":
                    codes.update({"400", "413", "415"})
                codes.update(code for code in responses if code[0] in "45")
                for code in sorted(codes):
                    entry = responses.setdefault(code, {})
                    entry["description"] = entry.get("description") or ERROR_DESCRIPTIONS.get(code, "error")
                    if entry["description"] == "Validation Error":
                        entry["description"] = ERROR_DESCRIPTIONS["422"]
                    entry["content"] = {
                        "application/json": {"schema": {"$ref": "#/components/schemas/Error"}}
                    }
        app.openapi_schema = schema
        return schema

    app.openapi = openapi
