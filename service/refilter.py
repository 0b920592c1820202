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
        self._asset = None
        self._asset_kept: tuple[str | None, str | None] | None = None  # what self._asset was made from
        self._mesh_id = (store.request(dec_id) or {}).get("mesh_id", "")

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
        """The format of the mesh's kept upload (``glb``, ``obj``, ``ply``), or ``None``: read
        from the mesh's record each time, since the same geometry uploaded again replaces it."""
        return self._store.kept_asset(self._mesh_id)[0]

    def asset(self) -> tuple[ss.assets.KeptAsset, str] | tuple[None, None]:
        """The kept upload ready to take filtered positions (:mod:`shapespectra.assets`) and its
        format, or ``(None, None)`` (none kept, or evicted). Built again when the kept file
        changed (another upload of the same geometry, seen by its SHA-256 in the mesh's record)."""
        kept = self._store.kept_asset(self._mesh_id)
        with self._lock:
            if kept != self._asset_kept:
                own = kept[0]
                source = None if own is None else self._store.mesh_asset(self._mesh_id)
                self._asset = None
                if source is not None:
                    writer = ss.assets.ASSET_WRITERS[own]
                    try:  # the all-pass shape is the input to rounding: each file vertex finds its own
                        self._asset = writer(source, self.synthesizer.allpass, self.faces)
                    except ss.assets.AssetError:
                        self._asset = None  # checked at upload; bare geometry if it ever fails here
                self._asset_kept = kept if source is not None else None
            if self._asset is None:
                return None, None
            return self._asset, self._asset_kept[0]

    def encode_asset(self, gains: np.ndarray) -> tuple[bytes, str] | None:
        """The kept upload with the filtered positions for ``gains`` ``(B,)`` and its format, or
        ``None``."""
        asset, own = self.asset()
        return None if asset is None else (asset.write(self.synthesizer.vertices(gains)), own)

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
