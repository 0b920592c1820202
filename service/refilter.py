"""Re-filtering cached decompositions: ``V_1 + sum_b (g_b - 1) D_b`` (:mod:`shapespectra.bands`).

Only the bands whose gain is not 1 are read, each at most once per process: an LRU bounded in
bytes (``REFILTER_CACHE_BYTES``) keeps the recently used decompositions' synthesizers and
encoders in memory. A decomposition larger than the whole bound is still re-filtered, from
memory it holds only while it is the most recent.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import shapespectra as ss
from shapespectra.formats import KEEPERS
from store import Store

ASSETS_PER_DECOMPOSITION = 4
"""Kept files held ready per decomposition (clients who uploaded the same geometry each keep
their own file; the most recently used are held)."""


@dataclass
class KeptFile:
    """A client's kept upload, ready to write, and its compressions (one per encoding asked for:
    what is per file, the new layout and the bytes of every view a filter does not change, is
    made once, by its format's keeper: :class:`shapespectra.formats.gltf.compression.GlbCompression`)."""

    asset: ss.assets.KeptAsset
    compressions: dict[str, Any] = field(default_factory=dict)

    @property
    def nbytes(self) -> int:
        return self.asset.nbytes + sum(c.nbytes for c in list(self.compressions.values()))

    def compression(self, compress: str) -> Any:
        """The kept file's compression ``compress``, made on first use (two requests that race
        both make it; one is kept)."""
        made = self.compressions.get(compress)
        if made is None:
            made = KEEPERS[self.asset.format].compression(self.asset, compress)
            made = self.compressions.setdefault(compress, made)
        return made


class CachedDecomposition:
    """One finished decomposition, ready to re-filter: its synthesizer, faces and encoders, and
    the kept files of the clients who re-filter it, each read once (by its SHA-256)."""

    def __init__(self, store: Store, dec_id: str, meta: dict):
        self.id = dec_id
        self.meta = meta
        self.synthesizer = store.synthesizer(dec_id, meta)
        self.faces = self.synthesizer.faces
        self._encoders: dict[tuple[str, str], ss.formats.MeshEncoder] = {}
        self._lock = threading.Lock()
        self._store = store
        self._assets: OrderedDict[str, KeptFile] = OrderedDict()
        self._mesh_id = (store.request(dec_id) or {}).get("mesh_id", "")

    @property
    def table(self) -> ss.BandTable:
        return self.synthesizer.table

    @property
    def nbytes(self) -> int:
        """Memory held: the all-pass shape, the displacements read so far, the faces (and a copy
        in each encoder), the kept files ready to write and their compressions."""
        with self._lock:
            kept = sum(file.nbytes for file in self._assets.values())
        return self.synthesizer.nbytes + (1 + len(self._encoders)) * self.faces.nbytes + kept

    def asset_format(self, client: str) -> str | None:
        """The format of ``client``'s kept upload of the mesh (``glb``, ``obj``, ``ply``, ``zip``),
        or ``None``: read from the client's record each time, since its next upload replaces it."""
        return self._store.kept_asset(self._mesh_id, client)[0]

    def asset(self, client: str) -> tuple[ss.assets.KeptAsset, str] | tuple[None, None]:
        """``client``'s kept upload ready to take filtered positions (:mod:`shapespectra.assets`)
        and its format, or ``(None, None)`` (none kept, or evicted)."""
        kept, own = self._kept_file(client)
        return (kept.asset, own) if kept is not None else (None, None)

    def _kept_file(self, client: str) -> tuple[KeptFile, str] | tuple[None, None]:
        own, sha = self._store.kept_asset(self._mesh_id, client)
        if own is None:
            return None, None
        with self._lock:
            if sha in self._assets:
                self._assets.move_to_end(sha)
                return self._assets[sha], own
        source, plan = self._store.mesh_asset(self._mesh_id, client)
        if source is None or hashlib.sha256(source).hexdigest() != sha:
            return None, None  # evicted, or replaced between the two reads: bare geometry this time
        try:  # read at upload, in a reader process: here only its plan is loaded
            asset = ss.formats.asset_from_plan(source, plan, self.faces)
        except ss.assets.AssetError:
            return None, None  # bare geometry if it ever fails here
        with self._lock:
            kept = self._assets.setdefault(sha, KeptFile(asset))
            while len(self._assets) > ASSETS_PER_DECOMPOSITION:
                self._assets.popitem(last=False)
        return kept, own

    def encode_asset(
        self,
        gains: np.ndarray,
        client: str,
        untangle: bool = ss.DEFAULT_UNTANGLE,
        compress: str = "none",
    ) -> tuple[bytes, str, ss.Untangled, list[str]] | None:
        """``client``'s kept upload with the filtered positions for ``gains`` ``(B,)``, encoded
        as ``compress`` (where its format's keeper compresses: GLB), its format, what
        untangling did and what the compression left as it was (notes), or ``None`` (none kept,
        or a kept file of a format that is not compressed)."""
        kept, own = self._kept_file(client)
        if kept is None or (compress != "none" and KEEPERS[own].compression is None):
            return None
        compression = kept.compression(compress) if compress != "none" else None
        filtered = self.synthesizer.filtered(gains, untangle=untangle)
        if compression is None:
            return kept.asset.write(filtered.vertices), own, filtered, []
        return kept.asset.write(filtered.vertices, compression), own, filtered, compression.notes

    def encode(
        self, gains: np.ndarray, format: str, compress: str = "none", untangle: bool = ss.DEFAULT_UNTANGLE
    ) -> tuple[bytes, ss.Untangled]:
        """The filtered mesh for per-band ``gains`` ``(B,)`` as file bytes of ``format``, encoded
        as ``compress``, and what untangling did."""
        chosen = ss.EXPORT_FORMATS.lookup(format)
        with self._lock:
            encoder = self._encoders.get((format, compress))
            if encoder is None:
                encoder = self._encoders[format, compress] = chosen.make_encoder(self.faces, compress)
        filtered = self.synthesizer.filtered(gains, np.dtype(chosen.vertex_dtype).type, untangle)
        return encoder(filtered.vertices), filtered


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
