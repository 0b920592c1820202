"""Re-filtering cached decompositions: ``f0 + sum_b (g_b - 1) band_b`` (method.md section 5).

Only the bands whose gain is not 1 are read, each at most once per process: a bounded LRU keeps
the recently used decompositions' arrays (float32, as stored) in memory.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from worker.store import Store

from .errors import ApiError
from .glb import GlbEncoder


class CachedDecomposition:
    """The arrays of one finished decomposition, loaded lazily from the store."""

    def __init__(self, store: Store, dec_id: str, meta: dict):
        self.id = dec_id
        self.meta = meta
        self._store = store
        self._bands: dict[int, np.ndarray] = {}
        self._lock = threading.Lock()
        self.f0 = self._load("f0")
        self.faces = store.result_faces(dec_id)
        if self.faces is None:
            raise ApiError(409, f"decomposition {dec_id} has expired; POST it again to recompute")
        self.encoder = GlbEncoder(self.faces)
        self.base = self._load("base") if meta["has_base"] else None
        self.direction = self._load("direction") if meta["has_base"] else None
        self.center = np.asarray(meta["normalization"]["center"])
        self.scale = float(meta["normalization"]["scale"])

    def _load(self, part: str) -> np.ndarray:
        array = self._store.result_array(self.id, part, self.meta)
        if array is None:
            raise ApiError(409, f"decomposition {self.id} has expired; POST it again to recompute")
        return array.astype(np.float32)

    def band(self, b: int) -> np.ndarray:
        with self._lock:
            if b not in self._bands:
                self._bands[b] = self._load(f"band:{b}")
            return self._bands[b]

    def filtered_state(self, gains: np.ndarray) -> np.ndarray:
        """``f = f0 + sum_b (g_b - 1) band_b`` ``(n, C)`` float32, reading only the bands with ``g_b != 1``."""
        f = self.f0.copy()
        for b in np.nonzero(gains != 1.0)[0]:
            f += np.float32(gains[b] - 1.0) * self.band(int(b))
        return f

    def vertices(self, gains: np.ndarray, dtype=np.float64) -> np.ndarray:
        """Filtered vertices ``(n, 3)`` in input coordinates for per-band ``gains`` ``(B,)``.

        float64 by default (OBJ, PLY, STL, JSON: coordinates far from the origin keep their
        precision); float32 for the GLB, whose positions are float32 anyway.
        """
        f = self.filtered_state(gains).astype(dtype, copy=False)
        V = f if self.base is None else self.base.astype(dtype, copy=False) + self.direction * f
        V = V * dtype(self.scale)
        V += self.center.astype(dtype)
        return V

    def glb(self, gains: np.ndarray) -> bytes:
        return self.encoder.encode(self.vertices(gains, np.float32))


class RefilterCache:
    """Bounded LRU of :class:`CachedDecomposition`, safe across request threads."""

    def __init__(self, capacity: int):
        self.capacity = max(1, capacity)
        self._items: OrderedDict[str, CachedDecomposition] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, store: Store, dec_id: str, meta: dict) -> CachedDecomposition:
        with self._lock:
            item = self._items.get(dec_id)
            if item is not None and item.meta.get("finished") == meta.get("finished"):
                self._items.move_to_end(dec_id)
                self.hits += 1
                return item
        item = CachedDecomposition(store, dec_id, meta)
        with self._lock:
            self.misses += 1
            self._items[dec_id] = item
            self._items.move_to_end(dec_id)
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
        return item
