"""Typed access to the stored meshes, decompositions and batches (layout: :mod:`store.keys`).

Two classes of keys, on two connections that may be one server: *bookkeeping* (requests,
"seen" markers, batches, quotas, locks, and rq's queue) on :attr:`Store.redis`, which must never
evict, and *cached data* (meshes, bands and results, everything large) on :attr:`Store.cache`,
which may: a cache forgets data, never its own bookkeeping. A mesh or result that is gone from
the cache answers "evicted" (410) or "expired", and is recomputed when asked again.

No pickle anywhere: arrays are raw little-endian bytes with their shapes in JSON, so a poisoned
entry can at worst be wrong numbers, never code. A mesh's id is its geometry hash; a
decomposition's id is a content hash of (mesh id, method, resolved params, algorithm version,
storage). Every key has a TTL.
"""

from __future__ import annotations

import redis

from .batches import Batches
from .config import Settings
from .keys import Keys
from .meshes import MeshRecords
from .owners import Owners
from .records import ANONYMOUS, BAND_DTYPES, REQUEST_TTL_FACTOR, STORE_VERSION, decomposition_id
from .results import DecompositionRecords

__all__ = ["ANONYMOUS", "BAND_DTYPES", "REQUEST_TTL_FACTOR", "STORE_VERSION", "Store", "decomposition_id"]


class Store(MeshRecords, DecompositionRecords, Owners, Batches):
    """Meshes, decompositions and batches in Redis, each resource a module of its own
    (:mod:`store.meshes`, :mod:`store.results`, :mod:`store.owners`, :mod:`store.batches`).

    Parameters
    ----------
    connection : the bookkeeping Redis (never evicts)
    key_prefix : prefix of every key; queue : the rq queue's name (its job ids)
    ttl_seconds : lifetime of meshes and results (requests and markers live
        :data:`REQUEST_TTL_FACTOR` times longer)
    cache : the Redis of cached data (may evict); default ``connection``
    """

    def __init__(
        self,
        connection: redis.Redis,
        key_prefix: str,
        queue: str,
        ttl_seconds: int,
        cache: redis.Redis | None = None,
    ):
        self.redis = connection
        self.cache = connection if cache is None else cache
        self.keys = Keys(key_prefix, queue)
        self.ttl = ttl_seconds

    @classmethod
    def from_settings(
        cls, connection: redis.Redis, settings: Settings, cache: redis.Redis | None = None
    ) -> Store:
        return cls(connection, settings.key_prefix, settings.queue_name, settings.result_ttl_seconds, cache)

    @property
    def layout(self) -> dict:
        """What a worker needs to find this store's data: ``Store(connection, **layout)``."""
        return {"key_prefix": self.keys.prefix, "queue": self.keys.queue, "ttl_seconds": self.ttl}
