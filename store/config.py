"""The settings of the store and the workers, read from the environment (pydantic-settings).

These are the ones every process of a deployment reads: the Redis servers, the key layout, the
queue, the jobs and the limits a request is checked against before it is queued. The API adds its
own (:class:`service.settings.ServiceSettings`, a subclass) and ``shapespectra serve`` its own to
those (:class:`supervisor.settings.SupervisorSettings`), so each package reads only what it needs
and a setting is declared once, beside the package that uses it.
"""

from __future__ import annotations

import functools

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """The store's and the workers' settings; each is an environment variable of the same name in
    upper case.

    ``API_KEYS`` is here, not with the API's settings, because the queue reads it too: with
    ``ISOLATE_TENANTS`` a decomposition is its key's own only when keys are configured.
    """

    model_config = SettingsConfigDict(env_prefix="", case_sensitive=False, extra="ignore")

    redis_url: str | None = Field(
        None,
        description="the Redis of the queue and the bookkeeping (must not evict: noeviction); "
        "unset: `shapespectra serve` starts an embedded one",
    )
    cache_redis_url: str | None = Field(
        None,
        description="the Redis of cached meshes and bands, which may evict (maxmemory with allkeys-lru); "
        "unset: the same as REDIS_URL",
    )
    redis_ca_cert: str | None = Field(
        None,
        description="PEM file of the CA that signed the Redis servers' TLS certificates, for rediss:// URLs "
        "(unset: the system's CAs)",
    )
    redis_password: SecretStr | None = Field(
        None,
        description="the password of both Redis servers (AUTH), for URLs that carry none (a password in "
        "a URL wins): a Kubernetes Secret holds it while the URLs stay in the ConfigMap",
    )
    key_prefix: str = Field("shapespectra:", description="prefix of every Redis key the service writes")
    queue_name: str = Field("shapespectra", description="rq queue of the decomposition jobs")
    result_ttl_seconds: int = Field(7 * 24 * 3600, description="lifetime of cached bands and meshes")
    job_timeout_seconds: int = Field(3600, description="a decomposition running longer is failed, for good")
    job_retries: int = Field(2, description="re-runs of a job whose worker died")
    job_heartbeat_seconds: int = Field(
        10,
        description="how often a running job proves its worker alive (JOB_HEARTBEAT_GRACE_SECONDS more pass "
        "before it counts as abandoned)",
    )
    job_heartbeat_grace_seconds: int = Field(
        60,
        ge=1,
        description="how long past a missed heartbeat a running job's worker is still taken for alive (rq's own "
        "60 s): then another worker's maintenance hands the job to a retry",
    )
    maintenance_seconds: int = Field(
        30, description="how often workers look for abandoned jobs and requeue them"
    )
    api_keys: list[str] = Field(
        default_factory=list, description="keys accepted as `Authorization: Bearer <key>` on /v1 (none: open)"
    )
    isolate_tenants: bool = Field(
        False,
        description="with API keys, each key's decompositions are its own, computed for it alone; off: the same "
        "request on the same geometry is computed once and shared (a key can tell from an instant finish that "
        "another asked for it before, and nothing else)",
    )
    max_steps: int = Field(2000, description="largest `steps` (and `base_steps`) a request may ask for")
    max_bands: int = Field(64, description="largest `bands`")
    max_k: int = Field(2000, description="largest `k` of the lb baseline")
    max_result_bytes: int = Field(1024**3, description="largest cached decomposition (float32 bands)")
    max_job_memory_bytes: int = Field(
        8 * 1024**3, description="largest estimated working memory of one decomposition on a worker"
    )
    max_job_seconds: int = Field(
        1800,
        description="largest estimated running time of one decomposition on a worker (shapespectra.cost)",
    )
    max_active_jobs_per_client: int = Field(
        20, description="queued or running decompositions one API key (or, without keys, everyone) may have"
    )

    @field_validator("api_keys")
    @classmethod
    def _no_empty_keys(cls, keys: list[str]) -> list[str]:
        if any(not key.strip() for key in keys):
            raise ValueError("API_KEYS holds an empty key, which would let anyone in; remove it")
        return keys


@functools.cache
def get_settings() -> Settings:
    """The store's settings of this process's environment, read once.

    Returns
    -------
    Settings
        The same instance on every call (``get_settings.cache_clear()`` reads the environment again).
    """
    return Settings()
