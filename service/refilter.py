"""Re-filtering cached decompositions: ``V_1 + sum_b (g_b - 1) D_b`` (:mod:`shapespectra.bands`).

Only the bands whose gain is not 1 are read, each at most once per process: an LRU bounded in
bytes (``REFILTER_CACHE_BYTES``) keeps the recently used decompositions' synthesizers and
encoders in memory. A decomposition larger than the whole bound is still re-filtered, from
memory it holds only while it is the most recent.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

import shapespectra as ss
from store import Store


class CachedDecomposition:
    """One finished decomposition, ready to re-filter: its synthesizer, faces and encoders."""

    def __init__(self, store: Store, dec_id: str, meta: dict):
        self.id = dec_id
        self.meta = meta
        self.synthesizer = store.synthesizer(dec_id, meta)
        self.faces = store.result_faces(dec_id)
        self._encoders: dict[tuple[str, str], ss.export.MeshEncoder] = {}
        self._lock = threading.Lock()
        self._store = store
        self._asset = False  # False: not looked for yet
        self._format: str | None | bool = False
        self._mesh_id = ""

    @property
    def table(self) -> ss.BandTable:
        return self.synthesizer.table

    @property
    def nbytes(self) -> int:
        """Memory held: the all-pass shape, the displacements read so far, the faces (and a copy
        in each encoder)."""
        kept = self._asset.nbytes if self._asset else 0
        return self.synthesizer.nbytes + (1 + len(self._encoders)) * self.faces.nbytes + kept

    def asset_format(self) -> str | None:
        """The format of the mesh's kept upload (``glb``, ``obj``, ``ply``), or ``None``."""
        if self._format is False:
            request = self._store.request(self.id) or {}
            self._format = self._store.kept_format(self._store.mesh_meta(request.get("mesh_id", "")) or {})
            self._mesh_id = request.get("mesh_id", "")
        return self._format

    def asset(self):
        """The kept upload ready to take filtered positions (:mod:`shapespectra.assets`), or
        ``None`` (none kept, or evicted)."""
        with self._lock:
            if self._asset is False:
                own = self.asset_format()
                source = None if own is None else self._store.mesh_asset(self._mesh_id)
                self._asset = None
                if source is not None:
                    writer = ss.assets.ASSET_WRITERS[own]
                    try:  # the all-pass shape is the input to rounding: each file vertex finds its own
                        self._asset = writer(source, self.synthesizer.allpass, self.faces)
                    except ss.assets.AssetError:
                        self._asset = None  # checked at upload; bare geometry if it ever fails here
            return self._asset

    def encode_asset(self, gains: np.ndarray) -> bytes | None:
        """The kept upload with the filtered positions for ``gains`` ``(B,)``, or ``None``."""
        asset = self.asset()
        return None if asset is None else asset.write(self.synthesizer.vertices(gains))

    def encode(self, gains: np.ndarray, format: str, compress: str = "none") -> bytes:
        """The filtered mesh for per-band ``gains`` ``(B,)`` as file bytes of ``format``, encoded
        as ``compress``."""
        chosen = ss.EXPORT_FORMATS.lookup(format)
        with self._lock:
            encoder = self._encoders.get((format, compress))
            if encoder is None:
                encoder = self._encoders[format, compress] = chosen.make_encoder(self.faces, compress)
        return encoder(self.synthesizer.vertices(gains, np.dtype(chosen.vertex_dtype).type))


class RefilterCache:
    """LRU of :class:`CachedDecomposition` bounded in bytes, safe across request threads."""

    def __init__(self, store: Store, capacity_bytes: int):
        self.store = store
        self.capacity_bytes = capacity_bytes
        self._items: OrderedDict[str, CachedDecomposition] = OrderedDict()
        self._lock = threading.Lock()

    @property
    def nbytes(self) -> int:
        with self._lock:
            return sum(item.nbytes for item in self._items.values())

    def __len__(self) -> int:
        return len(self._items)

    def _shrink(self) -> None:
        """Drop the least recently used until the rest fits (the most recent always stays)."""
        total = sum(item.nbytes for item in self._items.values())
        while len(self._items) > 1 and total > self.capacity_bytes:
            _, dropped = self._items.popitem(last=False)
            total -= dropped.nbytes

    def get(self, dec_id: str, meta: dict) -> tuple[CachedDecomposition, bool]:
        """The decomposition ``dec_id`` with result ``meta``, and whether it was cached already."""
        with self._lock:
            item = self._items.get(dec_id)
            if item is not None and item.meta.get("finished") == meta.get("finished"):
                self._items.move_to_end(dec_id)
                self._shrink()  # its displacements grew since it was last counted
                return item, True
        item = CachedDecomposition(self.store, dec_id, meta)
        with self._lock:
            self._items[dec_id] = item
            self._items.move_to_end(dec_id)
            self._shrink()
        return item, False
