"""Every error the API answers with, mapped to HTTP in one place.

Bodies are ``{"detail": "<message a user can act on>"}`` (FastAPI's own shape), never a traceback.
"""

from __future__ import annotations

import logging

import redis
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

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

    @app.exception_handler(redis.RedisError)
    async def redis_down(request: Request, exc: redis.RedisError):
        log.warning("redis unavailable: %s", exc)
        return JSONResponse(
            {"detail": f"the job store (Redis) is unavailable: {exc}; try again shortly"},
            status_code=503,
            headers={"Retry-After": "5"},
        )
