"""What every stored record shares: the layout's version (in every decomposition id), the one
client of a service without keys, how long bookkeeping outlives data, the band storage types, a
decomposition's content id and the raw bytes of an array."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import redis

import shapespectra as ss

from .keys import Keys

STORE_VERSION = 4
"""Changes whenever this layout changes; part of every decomposition id, so old entries are never misread."""

ANONYMOUS = "anonymous"
"""The one client of a service without API keys."""

REQUEST_TTL_FACTOR = 4
"""Requests and markers outlive their results, so an evicted result reports ``expired``, not unknown."""

BAND_DTYPES = {"float32": "<f4", "float16": "<f2"}
"""How bands may be stored; f0, the residual and the base stay float32 whatever is chosen."""


def decomposition_id(
    mesh_id: str,
    method: str,
    params: dict,
    band_dtype: str = "float32",
    parts: str = "together",
    scope: str | None = None,
) -> str:
    """Content hash of a decomposition request (32 hex digits).

    ``parts`` is ``"together"`` or ``"each:<parts id>"`` (the partition of the vertices the
    parts are, :meth:`Store.put_mesh`); ``scope`` a client whose results are its own
    (``ISOLATE_TENANTS``), ``None`` for results shared by everyone who asks for the same.
    """
    fields = {
        "mesh": mesh_id,
        "method": method,
        "params": params,
        "version": ss.ALGORITHM_VERSION,
        "store": STORE_VERSION,
        "band_dtype": band_dtype,
    }
    if parts != "together":  # the whole shape's ids stay what they were
        fields["parts"] = parts
    if scope is not None:
        fields["scope"] = scope
    key = json.dumps(fields, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:32]


def raw_bytes(array: np.ndarray, dtype: str) -> memoryview:
    """The bytes of ``array`` as ``dtype`` (a view when it already is)."""
    return memoryview(np.ascontiguousarray(array, dtype=dtype)).cast("B")


class Records:
    """What each resource's part of :class:`store.Store` reads: the bookkeeping Redis, the cache
    Redis, the key layout and the data's lifetime (set by ``Store.__init__``)."""

    redis: redis.Redis
    cache: redis.Redis
    keys: Keys
    ttl: int
