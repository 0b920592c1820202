"""Every error the API answers with, mapped to HTTP in one place.

Bodies are ``{"detail": "<message a user can act on>"}`` (FastAPI's own shape), never a traceback.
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

log = logging.getLogger("shapespectra.service")


class ApiError(Exception):
    """An error with its HTTP status; raised by routes, answered by :func:`install`."""

    def __init__(self, status: int, detail: str, headers: dict | None = None):
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.headers = headers


def not_found(kind: str, ident: str) -> ApiError:
    return ApiError(404, f"no {kind} with id {ident!r}")


def mesh_missing(store, mesh_id: str) -> ApiError:
    """410 for a mesh that was stored and has expired or been evicted, 404 for an unknown one."""
    if store.mesh_evicted(mesh_id):
        return ApiError(410, f"mesh {mesh_id} is no longer stored (expired or evicted); upload it again")
    return not_found("mesh", mesh_id)


STATUS_OF_DOMAIN_ERROR: dict[type[Exception], int] = {
    ss.MeshError: 422,
    ss.ParameterError: 422,
    ss.FlowError: 422,
    ss.DecompositionFileError: 422,
}


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    @app.exception_handler(ApiError)
    async def api_error(request: Request, exc: ApiError):
        return JSONResponse({"detail": exc.detail}, status_code=exc.status, headers=exc.headers)

    @app.exception_handler(ss.ShapeSpectraError)
    async def domain_error(request: Request, exc: ss.ShapeSpectraError):
        status = next((s for t, s in STATUS_OF_DOMAIN_ERROR.items() if isinstance(exc, t)), 422)
        return JSONResponse({"detail": str(exc)}, status_code=status)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError):
        messages = []
        for error in exc.errors():
            where = ".".join(str(p) for p in error["loc"] if p != "body")
            messages.append(f"{where}: {error['msg']}" if where else error["msg"])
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
