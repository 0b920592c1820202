"""The FastAPI app, assembled in one place."""

from __future__ import annotations

import time
from pathlib import Path

from fastapi import Depends, FastAPI, Request
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

import shapespectra as ss
from store import Settings, get_settings

from . import errors
from .auth import client_id
from .deps import Resources
from .routes import batches, decompositions, health, meshes, methods

WEB_DIR = Path(__file__).parent / "web"
"""The web front end, served at ``/`` (three.js vendored under ``vendor/``)."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API; ``settings`` default to the environment's."""
    settings = settings or get_settings()
    app = FastAPI(
        title="ShapeSpectra",
        version=ss.__version__,
        summary="Nonlinear spectral processing of 3D shapes: upload, decompose on workers, re-filter to glTF.",
    )
    app.state.settings = settings
    if settings.redis_url:
        app.state.resources = Resources.create(settings)
    errors.install(app)
    errors.document_errors(app)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"], allow_headers=["*"]
        )

    @app.middleware("http")
    async def record_latency(request: Request, call_next):
        start = time.perf_counter()
        response = await call_next(request)
        route = request.scope.get("route")
        resources = getattr(request.app.state, "resources", None)
        if resources is not None:
            resources.metrics.latency.labels(
                request.method, getattr(route, "path", "unmatched"), str(response.status_code)
            ).observe(time.perf_counter() - start)
        return response

    protected = [Depends(client_id)]  # API keys, when configured
    app.include_router(meshes.router, dependencies=protected)
    app.include_router(decompositions.router, dependencies=protected)
    app.include_router(batches.router, dependencies=protected)
    app.include_router(methods.router, dependencies=protected)
    app.include_router(health.router)
    app.mount("/", StaticFiles(directory=WEB_DIR, html=True), name="web")  # last: routes win
    return app
