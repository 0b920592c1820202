"""Decomposition requests and results in the store (:class:`store.Store`)."""

from __future__ import annotations

import json
import time

import numpy as np

import shapespectra as ss

from .errors import NotFound, ResultExpired
from .records import BAND_DTYPES, REQUEST_TTL_FACTOR, Records


class DecompositionRecords(Records):
    """What was asked for (the request), and the bands, tables and arrays computed for it."""

    def put_request(self, dec_id: str, request: dict) -> None:
        self.redis.set(
            self.keys.dec(dec_id, "request"), json.dumps(request), ex=self.ttl * REQUEST_TTL_FACTOR
        )

    def request(self, dec_id: str) -> dict | None:
        raw = self.redis.get(self.keys.dec(dec_id, "request"))
        return None if raw is None else json.loads(raw)

    def require_request(self, dec_id: str) -> dict:
        """A decomposition's request; raises :class:`NotFound`."""
        request = self.request(dec_id)
        if request is None:
            raise NotFound("decomposition", dec_id)
        return request

    def put_result(self, dec_id: str, dec: ss.Decomposition, band_dtype: str = "float32") -> dict:
        """Store the arrays of a decomposition, then its meta record (the completion marker).

        Raises :class:`ResultExpired` when the cache already evicted a part of it (it is full):
        the job fails as internal, and is retried.

        ``band_dtype="float16"`` halves the bands' size; ``f0`` stays float32, so the all-pass
        result is unchanged; a re-filter errs by about 7e-5 of the mesh size (bench/README.md).
        """
        arrays = {"f0": (dec.f0, "<f4"), "residual": (dec.residual, "<f4")}
        arrays.update({f"band:{b}": (band, BAND_DTYPES[band_dtype]) for b, band in enumerate(dec.bands)})
        arrays.update({name: (getattr(dec, name), "<f4") for name in dec.table.stored_fields})
        encoded = {part: np.ascontiguousarray(a, dtype=dt).tobytes() for part, (a, dt) in arrays.items()}
        meta = {
            "id": dec_id,
            "table": dec.table.to_json(),
            "vertices": dec.n_vertices,
            "faces": int(len(dec.faces)),
            "band_dtype": band_dtype,
            "bytes": int(sum(len(blob) for blob in encoded.values())),
            "finished": time.time(),
        }
        with self.cache.pipeline(transaction=False) as pipe:
            for part, blob in encoded.items():
                pipe.set(self.keys.dec(dec_id, part), blob, ex=self.ttl)
            pipe.set(self.keys.dec(dec_id, "faces"), dec.faces.astype("<i4").tobytes(), ex=self.ttl)
            pipe.execute()
        self.cache.set(self.keys.dec(dec_id, "meta"), json.dumps(meta), ex=self.ttl)
        if self.result_meta(dec_id) is None:  # a full cache evicted part of it while it was written
            raise ResultExpired(dec_id)
        return meta

    @staticmethod
    def _parts(meta: dict) -> list[str]:
        """Every stored part of a result."""
        table = meta["table"]
        parts = ["f0", "residual", "faces"] + [f"band:{b}" for b in range(len(table["band_steps"]))]
        return parts + list(ss.BandTable.from_json(table).stored_fields)

    def result_metas(self, dec_ids: list[str]) -> list[dict | None]:
        """:meth:`result_meta` of each of ``dec_ids``, in two round trips for them all."""
        raws = self.cache.mget([self.keys.dec(d, "meta") for d in dec_ids]) if dec_ids else []
        metas = [None if raw is None else json.loads(raw) for raw in raws]
        with self.cache.pipeline(transaction=False) as pipe:
            for dec_id, meta in zip(dec_ids, metas, strict=True):
                if meta is not None:
                    pipe.exists(*(self.keys.dec(dec_id, p) for p in self._parts(meta)))
            stored = iter(pipe.execute())
        return [
            meta if meta is not None and next(stored) == len(self._parts(meta)) else None for meta in metas
        ]

    def requests(self, dec_ids: list[str]) -> list[dict | None]:
        """:meth:`request` of each of ``dec_ids``, in one round trip."""
        raws = self.redis.mget([self.keys.dec(d, "request") for d in dec_ids]) if dec_ids else []
        return [None if raw is None else json.loads(raw) for raw in raws]

    def result_meta(self, dec_id: str) -> dict | None:
        """The meta record if every array of the result is still stored, else ``None``."""
        raw = self.cache.get(self.keys.dec(dec_id, "meta"))
        if raw is None:
            return None
        meta = json.loads(raw)
        parts = self._parts(meta)
        if self.cache.exists(*(self.keys.dec(dec_id, p) for p in parts)) != len(parts):
            return None
        return meta

    @staticmethod
    def table(meta: dict) -> ss.BandTable:
        """The band table of a result's meta record."""
        return ss.BandTable.from_json(meta["table"])

    def _array(self, dec_id: str, part: str, meta: dict) -> np.ndarray:
        """One stored field ``(n, C)`` (``(n, 3)`` for base and direction) as float32."""
        raw = self.cache.get(self.keys.dec(dec_id, part))
        if raw is None:
            raise ResultExpired(dec_id)
        if part in ("base", "direction"):
            rows, columns = meta["vertices"], 3
        else:  # the bands, f0 and the residual: on vertices, or on faces (ntv)
            rows = self.table(meta).rows(meta["vertices"], meta["faces"])
            columns = meta["table"]["channels"]
        dtype = BAND_DTYPES[meta["band_dtype"]] if part.startswith("band:") else "<f4"
        return np.frombuffer(raw, dtype=dtype).reshape(rows, columns).astype(np.float32)

    def synthesizer(self, dec_id: str, meta: dict) -> ss.Synthesizer:
        """A re-filter of a finished result that reads its bands on demand; raises :class:`ResultExpired`."""
        table = self.table(meta)
        fields = {part: self._array(dec_id, part, meta).astype(np.float64) for part in table.stored_fields}
        base, direction = fields.get("base"), fields.get("direction")
        return ss.Synthesizer(
            table,
            self._array(dec_id, "f0", meta),
            lambda b: self._array(dec_id, f"band:{b}", meta),
            base,
            direction,
            self.result_faces(dec_id),
        )

    def result_faces(self, dec_id: str) -> np.ndarray:
        """``(m, 3)`` faces of a result; raises :class:`ResultExpired`."""
        raw = self.cache.get(self.keys.dec(dec_id, "faces"))
        if raw is None:
            raise ResultExpired(dec_id)
        return np.frombuffer(raw, dtype="<i4").reshape(-1, 3).astype(np.int64)
