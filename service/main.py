"""The FastAPI app, assembled in one place."""

from __future__ import annotations

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

import shapespectra as ss
from shapespectra.formats.gltf.normals import compile_now
from shapespectra.untangle import compile_now as compile_untangling

from . import errors
from .admission import Admission
from .auth import client_id
from .deps import Resources
from .middleware import ApiKeyGuard, BodyGuard, HeadAsGet, InternalErrors, LatencyRecorder, SecurityHeaders
from .page import Page
from .routes import batches, decompositions, formats, health, meshes, methods
from .settings import ServiceSettings, get_service_settings


def metrics_of(scope):
    """The metrics of the app serving ``scope`` (none without Redis)."""
    resources = getattr(scope["app"].state, "resources", None)
    return None if resources is None else resources.metrics


def is_upload(scope) -> bool:
    """Whether a request is a mesh upload (which streams under MAX_UPLOAD_BYTES instead)."""
    return scope["method"] == "POST" and scope["path"].rstrip("/") == "/v1/meshes"


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """The API; ``settings`` default to the environment's."""
    settings = settings or get_service_settings()
    app = FastAPI(
        title="ShapeSpectra",
        version=ss.__version__,
        summary="Nonlinear spectral processing of 3D shapes: upload, decompose on workers, re-filter to glTF.",
    )
    app.state.settings = settings
    app.state.admission = Admission(settings.max_concurrent_refilters)
    compile_now()  # the GLB writer's kernel, before the first re-filter rather than in it
    compile_untangling()
    if settings.redis_url:
        app.state.resources = Resources.create(settings)
    errors.install(app)
    errors.document_errors(app)

    # the last added is the outermost: the security headers and the latency recorder are on
    # every answer (the guards' 401s, 408s and 413s among them); CORS headers go on those too; the key is checked before
    # anything of a body is read; the body guard raises where FastAPI reads the body
    app.add_middleware(InternalErrors)  # innermost: around the routes and their handlers
    app.add_middleware(HeadAsGet)
    app.add_middleware(
        BodyGuard,
        limit=settings.max_request_bytes,
        stall_seconds=settings.request_body_timeout_seconds,
        min_rate=settings.request_body_min_rate,
        exempt=is_upload,
    )
    app.add_middleware(ApiKeyGuard, keys=settings.api_keys)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"], allow_headers=["*"]
        )
    app.add_middleware(LatencyRecorder, metrics_of=metrics_of)
    app.add_middleware(SecurityHeaders)

    protected = [Depends(client_id)]  # API keys, when configured
    app.include_router(meshes.router, dependencies=protected)
    app.include_router(decompositions.router, dependencies=protected)
    app.include_router(batches.router, dependencies=protected)
    app.include_router(methods.router, dependencies=protected)
    app.include_router(formats.router, dependencies=protected)
    app.include_router(health.router)
    app.mount("/", Page(), name="web")  # last: routes win
    return app
