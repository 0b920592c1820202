"""Every setting of the service and its workers, read from the environment (pydantic-settings)."""

from __future__ import annotations

import functools

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Deployment settings; each is an environment variable of the same name in upper case."""

    model_config = SettingsConfigDict(env_prefix="", case_sensitive=False, extra="ignore")

    redis_url: str | None = Field(
        None, description="Redis to use; unset: `shapespectra serve` starts an embedded one"
    )
    key_prefix: str = Field("shapespectra:", description="prefix of every Redis key the service writes")
    queue_name: str = Field("shapespectra", description="rq queue of the decomposition jobs")
    max_upload_bytes: int = Field(200 * 1024 * 1024, description="largest accepted upload")
    max_vertices: int = Field(2_000_000, description="largest accepted mesh")
    result_ttl_seconds: int = Field(7 * 24 * 3600, description="lifetime of cached bands and meshes")
    job_timeout_seconds: int = Field(3600, description="a decomposition running longer is failed")
    job_retries: int = Field(2, description="re-runs of a job whose worker died")
    job_heartbeat_seconds: int = Field(
        10,
        description="how often a running job proves its worker alive (rq adds 60 s of grace before it is abandoned)",
    )
    maintenance_seconds: int = Field(
        30, description="how often workers look for abandoned jobs and requeue them"
    )
    worker_count: int = Field(1, description="workers `shapespectra serve` starts")
    cors_origins: list[str] = Field(
        default_factory=list, description="origins allowed by CORS (none: CORS off)"
    )
    data_dir: str = Field(".shapespectra", description="where the embedded Redis keeps its data")
    refilter_cache_items: int = Field(8, description="decompositions kept in each API process's memory")
    api_keys: list[str] = Field(
        default_factory=list, description="keys accepted as `Authorization: Bearer <key>` on /v1 (none: open)"
    )
    max_steps: int = Field(2000, description="largest `steps` (and `base_steps`) a request may ask for")
    max_bands: int = Field(64, description="largest `bands`")
    max_k: int = Field(2000, description="largest `k` of the lb baseline")
    max_result_bytes: int = Field(4 * 1024**3, description="largest cached decomposition (float32 bands)")
    max_job_memory_bytes: int = Field(
        8 * 1024**3, description="largest estimated working memory of one decomposition on a worker"
    )
    max_active_jobs_per_client: int = Field(
        20, description="queued or running decompositions one API key (or, without keys, everyone) may have"
    )


@functools.cache
def get_settings() -> Settings:
    return Settings()
