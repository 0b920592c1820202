"""``shapespectra serve``'s settings: how many workers and API processes, and the embedded Redis.

:class:`SupervisorSettings` adds them to the API's (:class:`service.settings.ServiceSettings`,
which add theirs to the store's): serve runs the API in its own process too, and queues and
reads through the store itself. The workers and the API processes it starts read their own
classes from the environment it gives them.
"""

from __future__ import annotations

import os

from pydantic import Field

from service.settings import ServiceSettings


def quarter_of_memory() -> int:
    """A quarter of this machine's physical memory, bytes (1 GiB where it cannot be read)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 4
    except (ValueError, OSError, AttributeError):
        return 1024**3


class SupervisorSettings(ServiceSettings):
    """The settings of ``shapespectra serve``: the API's, and the processes and Redis it starts."""

    worker_count: int = Field(1, description="workers `shapespectra serve` starts")
    api_processes: int = Field(
        1,
        ge=1,
        description="API processes `shapespectra serve` starts (1: the API runs in serve's own process); "
        "they share one port and the band cache, each holds its own REFILTER_CACHE_BYTES",
    )
    data_dir: str = Field(".shapespectra", description="where the embedded Redis keeps its data")
    redis_maxmemory: int = Field(
        default_factory=quarter_of_memory,
        description="maxmemory of the embedded cache Redis, bytes (default a quarter of the machine's memory)",
    )
