"""Per-app resources and their FastAPI dependency types."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import redis
from fastapi import Depends, Request

from store import Jobs, Store, redis_client

from .errors import NotConfigured
from .intake import IntakePool, ThreadIntake, intake_pool
from .metrics import Metrics
from .refilter import RefilterCache
from .settings import ServiceSettings


@dataclass
class Resources:
    settings: ServiceSettings
    redis: redis.Redis
    store: Store
    jobs: Jobs
    refilter: RefilterCache
    metrics: Metrics
    intake: IntakePool | ThreadIntake
    """The upload readers (:class:`ThreadIntake` with ``INTAKE_PROCESSES=0``)."""

    @classmethod
    def create(cls, settings: ServiceSettings) -> Resources:
        if not settings.redis_url:
            raise NotConfigured("REDIS_URL is not set (shapespectra serve starts an embedded Redis)")
        connection = connect(settings.redis_url)
        cache = connect(settings.cache_redis_url) if settings.cache_redis_url else None
        store = Store.from_settings(connection, settings, cache)
        intake = ThreadIntake()
        if settings.intake_processes > 0:
            intake = intake_pool(
                settings.intake_processes, settings.intake_memory_bytes, settings.intake_seconds
            )
            intake.start()
        return cls(
            settings=settings,
            redis=connection,
            store=store,
            jobs=Jobs(connection, store, settings),
            refilter=RefilterCache(store, settings.refilter_cache_bytes),
            metrics=Metrics(),
            intake=intake,
        )


def connect(url: str) -> redis.Redis:
    """A connection for the API: requests fail fast (a 503) rather than hang while Redis is away."""
    return redis_client(url, socket_timeout=5, socket_connect_timeout=2, health_check_interval=10)


async def get_resources(request: Request) -> Resources:
    resources = getattr(request.app.state, "resources", None)
    if resources is None:
        raise NotConfigured("the service has no Redis configured: set REDIS_URL, or run `shapespectra serve`")
    return resources


ResourcesDep = Annotated[Resources, Depends(get_resources)]


async def get_app_settings(request: Request) -> ServiceSettings:
    return request.app.state.settings


SettingsDep = Annotated[ServiceSettings, Depends(get_app_settings)]
