"""The Redis layout shared by the workers (who write) and the service (who reads).

Keys, under ``Settings.key_prefix`` (``P``), every one with a TTL:

=================================  ===========================================================
``P mesh:{id}:meta``               JSON: counts, area, bbox, cleaning report
``P mesh:{id}:vertices``           float64 ``(n, 3)``, raw little-endian bytes
``P mesh:{id}:faces``              int32 ``(m, 3)``
``P mesh:{id}:seen``               a marker that outlives the mesh: evicted, not unknown
``P dec:{id}:request``             JSON: mesh id, method, params (defaults filled)
``P dec:{id}:band:{b}``            float32 (or float16 on request) ``(n, C)``, one key per band
``P dec:{id}:f0``, ``:residual``   float32 ``(n, C)``: ``f0 = R + sum_b band_b``
``P dec:{id}:base``, ``:direction`` float32 ``(n, 3)``, m3 only
``P dec:{id}:faces``               int32 ``(m, 3)`` of the output mesh
``P dec:{id}:meta``                JSON: band table, spectrum, normalisation; written last, so
                                   its presence means the arrays are complete
=================================  ===========================================================

No pickle anywhere: arrays are raw bytes with shapes in the JSON, so a poisoned entry can at
worst be wrong numbers, never code. A mesh's id is its geometry hash; a decomposition's id is a
content hash of (mesh id, method, resolved params, algorithm version).
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np
import redis

import shapespectra as ss
from service.config import Settings

STORE_VERSION = 2
"""Changes whenever this layout changes; part of every decomposition id, so old entries are never misread."""

REQUEST_TTL_FACTOR = 4
"""Requests outlive their results, so an evicted result reports ``expired`` rather than unknown."""


BAND_DTYPES = {"float32": "<f4", "float16": "<f2"}
"""How bands may be stored; f0, the residual and m3's base stay float32 whatever is chosen."""


def decomposition_id(mesh_id: str, method: str, params: dict, band_dtype: str = "float32") -> str:
    """Content hash of a decomposition request (32 hex digits)."""
    key = json.dumps(
        {
            "mesh": mesh_id,
            "method": method,
            "params": params,
            "version": ss.ALGORITHM_VERSION,
            "store": STORE_VERSION,
            "band_dtype": band_dtype,
        },
        sort_keys=True,
    )
    return hashlib.sha256(key.encode()).hexdigest()[:32]


class Store:
    """Typed access to the keys above."""

    def __init__(self, connection: redis.Redis, settings: Settings):
        self.redis = connection
        self.prefix = settings.key_prefix
        self.ttl = settings.result_ttl_seconds

    # -- keys ----------------------------------------------------------------------------------

    def mesh_key(self, mesh_id: str, part: str) -> str:
        return f"{self.prefix}mesh:{mesh_id}:{part}"

    def dec_key(self, dec_id: str, part: str) -> str:
        return f"{self.prefix}dec:{dec_id}:{part}"

    # -- meshes --------------------------------------------------------------------------------

    def put_mesh(self, mesh: ss.Mesh, filename: str | None = None) -> tuple[dict, bool]:
        """Store a cleaned mesh; returns its public record and whether it was new."""
        existing = self.mesh_meta(mesh.hash)
        if existing is not None and self.redis.exists(self.mesh_key(mesh.hash, "vertices")):
            self.touch_mesh(mesh.hash)
            return existing, False
        meta = {
            "id": mesh.hash,
            "vertices": len(mesh.vertices),
            "faces": len(mesh.faces),
            "components": mesh.components,
            "area": mesh.area,
            "bbox": mesh.bbox,
            "report": mesh.report,
            "filename": filename,
            "created": time.time(),
        }
        with self.redis.pipeline() as pipe:
            pipe.set(self.mesh_key(mesh.hash, "vertices"), mesh.vertices.astype("<f8").tobytes(), ex=self.ttl)
            pipe.set(self.mesh_key(mesh.hash, "faces"), mesh.faces.astype("<i4").tobytes(), ex=self.ttl)
            pipe.set(self.mesh_key(mesh.hash, "meta"), json.dumps(meta), ex=self.ttl)
            # outlives the mesh: an evicted mesh is told apart from one never uploaded
            pipe.set(self.mesh_key(mesh.hash, "seen"), b"1", ex=self.ttl * REQUEST_TTL_FACTOR)
            pipe.execute()
        return meta, True

    def touch_mesh(self, mesh_id: str) -> None:
        with self.redis.pipeline() as pipe:
            for part in ("meta", "vertices", "faces"):
                pipe.expire(self.mesh_key(mesh_id, part), self.ttl)
            pipe.execute()

    def mesh_meta(self, mesh_id: str) -> dict | None:
        raw = self.redis.get(self.mesh_key(mesh_id, "meta"))
        return None if raw is None else json.loads(raw)

    def mesh(self, mesh_id: str) -> ss.Mesh | None:
        """The stored mesh, or ``None`` if any part of it is gone."""
        meta = self.mesh_meta(mesh_id)
        V, F = self.redis.mget(self.mesh_key(mesh_id, "vertices"), self.mesh_key(mesh_id, "faces"))
        if meta is None or V is None or F is None:
            return None
        vertices = np.frombuffer(V, dtype="<f8").reshape(-1, 3).copy()
        faces = np.frombuffer(F, dtype="<i4").reshape(-1, 3).astype(np.int64)
        return ss.Mesh(vertices=vertices, faces=faces, report=meta["report"], hash=mesh_id)

    def mesh_evicted(self, mesh_id: str) -> bool:
        """Whether a mesh once stored here is gone (expired or evicted), as opposed to unknown."""
        return bool(self.redis.exists(self.mesh_key(mesh_id, "seen")))

    def delete_mesh(self, mesh_id: str) -> bool:
        parts = ("meta", "vertices", "faces", "seen")
        return bool(self.redis.delete(*(self.mesh_key(mesh_id, p) for p in parts)))

    # -- decompositions ------------------------------------------------------------------------

    def put_request(self, dec_id: str, request: dict) -> None:
        self.redis.set(self.dec_key(dec_id, "request"), json.dumps(request), ex=self.ttl * REQUEST_TTL_FACTOR)

    def request(self, dec_id: str) -> dict | None:
        raw = self.redis.get(self.dec_key(dec_id, "request"))
        return None if raw is None else json.loads(raw)

    def put_result(self, dec_id: str, dec: ss.Decomposition, band_dtype: str = "float32") -> dict:
        """Store the arrays of a decomposition, then its meta record (the completion marker).

        ``band_dtype="float16"`` halves the bands' size; ``f0`` stays float32, so the all-pass
        result is unchanged; a re-filter errs by about 7e-5 of the mesh size (bench/README.md).
        """
        f0 = dec.residual + dec.bands.sum(axis=0)
        arrays = {"f0": (f0, "<f4"), "residual": (dec.residual, "<f4")}
        arrays.update({f"band:{b}": (band, BAND_DTYPES[band_dtype]) for b, band in enumerate(dec.bands)})
        if dec.base is not None:
            arrays.update(base=(dec.base, "<f4"), direction=(dec.direction, "<f4"))
        encoded = {part: np.ascontiguousarray(a, dtype=dt).tobytes() for part, (a, dt) in arrays.items()}
        energies = dec.band_energies
        meta = {
            "id": dec_id,
            "method": dec.method,
            "params": dec.params,
            "vertices": int(dec.residual.shape[0]),
            "faces": int(len(dec.faces)),
            "channels": int(dec.residual.shape[1]),
            "dtype": "float32",
            "band_dtype": band_dtype,
            "bytes": int(sum(len(blob) for blob in encoded.values())),
            "bands": [
                {"index": b, "t_start": float(t0), "t_end": float(t1), "energy": float(e)}
                for b, ((t0, t1), e) in enumerate(zip(dec.band_times, energies, strict=True))
            ],
            "band_steps": dec.band_steps.tolist(),
            "spectrum": {"t": dec.spectrum_times.tolist(), "S": dec.spectrum.tolist()},
            "normalization": dec.normalization,
            "stop_reason": dec.stop_reason,
            "steps_run": dec.steps_run,
            "has_base": dec.base is not None,
            "finished": time.time(),
        }
        with self.redis.pipeline(transaction=False) as pipe:
            for part, blob in encoded.items():
                pipe.set(self.dec_key(dec_id, part), blob, ex=self.ttl)
            pipe.set(self.dec_key(dec_id, "faces"), dec.faces.astype("<i4").tobytes(), ex=self.ttl)
            pipe.execute()
        self.redis.set(self.dec_key(dec_id, "meta"), json.dumps(meta), ex=self.ttl)
        return meta

    @staticmethod
    def field_parts(meta: dict) -> list[str]:
        """The parts a synthesis reads, in the order of ``GET .../bands``: f0, bands, (base, direction)."""
        parts = ["f0"] + [f"band:{b}" for b in range(len(meta["bands"]))]
        return parts + (["base", "direction"] if meta["has_base"] else [])

    def result_meta(self, dec_id: str) -> dict | None:
        """The meta record if every array of the result is still stored, else ``None``."""
        raw = self.redis.get(self.dec_key(dec_id, "meta"))
        if raw is None:
            return None
        meta = json.loads(raw)
        parts = ["residual", "faces", *self.field_parts(meta)]
        if self.redis.exists(*(self.dec_key(dec_id, p) for p in parts)) != len(parts):
            return None
        return meta

    def result_array(self, dec_id: str, part: str, meta: dict) -> np.ndarray | None:
        """One stored array as float64 ``(n, C)`` (or ``(n, 3)`` for base / direction)."""
        raw = self.redis.get(self.dec_key(dec_id, part))
        if raw is None:
            return None
        columns = 3 if part in ("base", "direction") else meta["channels"]
        dtype = BAND_DTYPES[meta.get("band_dtype", "float32")] if part.startswith("band:") else "<f4"
        return np.frombuffer(raw, dtype=dtype).reshape(meta["vertices"], columns).astype(np.float64)

    def result_bytes(self, dec_id: str, parts: list[str]) -> list[bytes | None]:
        """Raw stored bytes of several parts, in one round trip."""
        return self.redis.mget([self.dec_key(dec_id, part) for part in parts])

    def result_faces(self, dec_id: str) -> np.ndarray | None:
        raw = self.redis.get(self.dec_key(dec_id, "faces"))
        return None if raw is None else np.frombuffer(raw, dtype="<i4").reshape(-1, 3).astype(np.int64)
