"""Meshes and uploads in the store (:class:`store.Store`).

A mesh's geometry is shared by everyone who uploads it (its id is its hash); what a client
uploaded (the file's name, its report, the file kept whole, the parts of its scene) is that
client's alone, under a key of its own: another client's upload of the same geometry
neither sees nor replaces it.
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np

import shapespectra as ss

from .errors import MeshEvicted, NotFound
from .records import ANONYMOUS, REQUEST_TTL_FACTOR, Records, raw_bytes


class MeshRecords(Records):
    """A mesh's geometry, shared, and each client's upload of it."""

    def put_mesh(
        self,
        mesh: ss.Mesh,
        filename: str | None = None,
        client: str = ANONYMOUS,
        asset: dict | None = None,
        source: bytes | memoryview | None = None,
        plan: bytes | None = None,
        parts: np.ndarray | None = None,
        summary: dict | None = None,
    ) -> tuple[dict, bool]:
        """Store a cleaned mesh as ``client``'s upload; returns the client's view of it
        (:meth:`mesh_view`) and whether the client had no upload of this geometry before.

        Parameters
        ----------
        mesh : the cleaned mesh; filename : the upload's name
        client : who uploaded it (:func:`service.auth.client_id`)
        asset : what of the file is kept (:func:`shapespectra.assets.examine`); ``source`` its
            bytes, and ``plan`` its writer's :class:`~shapespectra.assets.Plan`, when it is kept
        parts : (n,) the scene mesh of each vertex, for a scene of several (``parts="each"``)
        summary : :meth:`shapespectra.Mesh.summary` when it is known (the upload reader computed it)

        The client's latest upload of a geometry replaces its earlier one (its name, report, kept
        file and parts); the geometry itself is written again every time, whoever uploaded it
        before, so that an upload's work and answer do not depend on other clients.
        """
        k = self.keys
        # new for this client: it had no upload of it, or lost it (evicted); never another's
        new = self.cache.exists(k.upload(mesh.hash, client), k.mesh(mesh.hash, "meta")) < 2
        summary = mesh.summary() if summary is None else summary
        geometry = {
            "id": mesh.hash,
            **{k: summary[k] for k in ("vertices", "faces", "components", "area", "bbox")},
        }
        kept = source is not None and plan is not None and bool(asset and asset.get("kept"))
        parts_id = None
        if parts is not None:
            labels = np.ascontiguousarray(parts, dtype="<i4").tobytes()
            parts_id = hashlib.sha256(labels).hexdigest()[:32]
        record = {
            "filename": filename,
            "report": {**mesh.report, **({"asset": asset} if asset else {})},
            "up_axis": summary["up_axis"],
            "asset_sha256": hashlib.sha256(source).hexdigest() if kept else None,
            "parts": parts_id,
            "created": time.time(),
        }
        # the marker first, with the bookkeeping: it outlives the mesh, so an evicted mesh is told
        # apart from one never uploaded
        self.redis.set(k.mesh(mesh.hash, "seen"), b"1", ex=self.ttl * REQUEST_TTL_FACTOR)
        with self.cache.pipeline() as pipe:
            # (views of arrays already in their stored types are written without a copy)
            pipe.set(k.mesh(mesh.hash, "vertices"), raw_bytes(mesh.vertices, "<f8"), ex=self.ttl)
            pipe.set(k.mesh(mesh.hash, "faces"), raw_bytes(mesh.faces, "<i4"), ex=self.ttl)
            pipe.set(k.mesh(mesh.hash, "meta"), json.dumps(geometry), ex=self.ttl)
            if parts_id is not None:
                pipe.set(k.parts(parts_id), labels, ex=self.ttl)
            if kept:
                pipe.set(k.asset(mesh.hash, client), source, ex=self.ttl)
                pipe.set(k.plan(mesh.hash, client), plan, ex=self.ttl)
            else:
                pipe.delete(k.asset(mesh.hash, client), k.plan(mesh.hash, client))
            pipe.set(k.upload(mesh.hash, client), json.dumps(record), ex=self.ttl)
            pipe.execute()
        return {**geometry, **record}, new

    @staticmethod
    def kept_format(view: dict) -> str | None:
        """The format of the file a client's view of a mesh (:meth:`mesh_view`) says is kept, or ``None``."""
        asset = view.get("report", {}).get("asset") or {}
        return asset.get("format") if asset.get("kept") else None

    @staticmethod
    def scene_meshes(view: dict) -> int:
        """How many meshes the scene a client's view of a mesh came from has (1 but for a kept
        GLB of several)."""
        asset = view.get("report", {}).get("asset") or {}
        return int(asset.get("meshes", 1)) if asset.get("kept") else 1

    def kept_asset(self, mesh_id: str, client: str) -> tuple[str | None, str | None]:
        """The format and SHA-256 of the file ``client`` keeps of a mesh, ``(None, None)`` for
        none (or its upload evicted): one read of the client's record."""
        record = self.upload_record(mesh_id, client) or {}
        own = self.kept_format(record)
        return own, record.get("asset_sha256") if own else None

    def mesh_asset(self, mesh_id: str, client: str) -> tuple[bytes | None, bytes | None]:
        """The file ``client`` uploaded of a mesh, as uploaded, and its writer's plan, or ``(None,
        None)`` (none kept, or evicted)."""
        source, plan = self.cache.mget(self.keys.asset(mesh_id, client), self.keys.plan(mesh_id, client))
        return (source, plan) if source is not None and plan is not None else (None, None)

    def parts(self, parts_id: str) -> np.ndarray | None:
        """``(n,)`` the part of each vertex stored under ``parts_id`` (:meth:`put_mesh`), or ``None``."""
        raw = self.cache.get(self.keys.parts(parts_id))
        return None if raw is None else np.frombuffer(raw, dtype="<i4").astype(np.int64)

    def touch_mesh(self, mesh_id: str, client: str | None = None) -> None:
        """Renew a mesh's lifetime (and ``client``'s upload of it)."""
        keys = [self.keys.mesh(mesh_id, part) for part in ("meta", "vertices", "faces")]
        if client is not None:
            keys += [
                self.keys.upload(mesh_id, client),
                self.keys.asset(mesh_id, client),
                self.keys.plan(mesh_id, client),
            ]
        with self.cache.pipeline() as pipe:
            for key in keys:
                pipe.expire(key, self.ttl)
            pipe.execute()

    def mesh_meta(self, mesh_id: str) -> dict | None:
        """The mesh's geometry record (counts, area, bbox), or ``None``."""
        raw = self.cache.get(self.keys.mesh(mesh_id, "meta"))
        return None if raw is None else json.loads(raw)

    def upload_record(self, mesh_id: str, client: str) -> dict | None:
        """What ``client`` uploaded of a mesh (its name, report, kept file and parts), or ``None``."""
        raw = self.cache.get(self.keys.upload(mesh_id, client))
        return None if raw is None else json.loads(raw)

    def mesh_view(self, mesh_id: str, client: str) -> dict | None:
        """The mesh as ``client`` sees it: its geometry record and the client's upload record in
        one, or ``None`` when either is gone."""
        geometry, record = self.cache.mget(self.keys.mesh(mesh_id, "meta"), self.keys.upload(mesh_id, client))
        if geometry is None or record is None:
            return None
        return {**json.loads(geometry), **json.loads(record)}

    def require_mesh_view(self, mesh_id: str, client: str) -> dict:
        """:meth:`mesh_view`; raises :class:`NotFound` or :class:`MeshEvicted`."""
        view = self.mesh_view(mesh_id, client)
        if view is None:
            raise self.mesh_missing(mesh_id)
        return view

    def require_mesh_meta(self, mesh_id: str) -> dict:
        """The mesh's geometry record; raises :class:`NotFound` or :class:`MeshEvicted`."""
        meta = self.mesh_meta(mesh_id)
        if meta is None:
            raise self.mesh_missing(mesh_id)
        return meta

    def mesh(self, mesh_id: str) -> ss.Mesh | None:
        """The stored geometry, or ``None`` if any part of it is gone."""
        meta, V, F = self.cache.mget(
            self.keys.mesh(mesh_id, "meta"),
            self.keys.mesh(mesh_id, "vertices"),
            self.keys.mesh(mesh_id, "faces"),
        )
        if meta is None or V is None or F is None:
            return None
        vertices = np.frombuffer(V, dtype="<f8").reshape(-1, 3).copy()
        faces = np.frombuffer(F, dtype="<i4").reshape(-1, 3).astype(np.int64)
        return ss.Mesh(vertices=vertices, faces=faces, report={}, hash=mesh_id)

    def require_mesh(self, mesh_id: str) -> ss.Mesh:
        """The stored geometry; raises :class:`NotFound` or :class:`MeshEvicted`."""
        mesh = self.mesh(mesh_id)
        if mesh is None:
            raise self.mesh_missing(mesh_id)
        return mesh

    def mesh_missing(self, mesh_id: str) -> NotFound | MeshEvicted:
        """The error for a mesh that is not here: evicted (it was stored once) or unknown."""
        if self.redis.exists(self.keys.mesh(mesh_id, "seen")):
            return MeshEvicted(mesh_id)
        return NotFound("mesh", mesh_id)

    def delete_upload(self, mesh_id: str, client: str) -> None:
        """Delete ``client``'s upload of a mesh (its record and kept file) and nothing else."""
        self.cache.delete(
            self.keys.upload(mesh_id, client),
            self.keys.asset(mesh_id, client),
            self.keys.plan(mesh_id, client),
        )

    def delete_mesh(self, mesh_id: str, client: str = ANONYMOUS) -> None:
        """Delete a mesh (its geometry, its marker and ``client``'s upload of it; an evicted one
        too); raises :class:`NotFound` if none of it is here. With API keys, the caller deletes
        the geometry only once no other client claims it (:mod:`service.access`)."""
        stored = self.cache.delete(
            *(self.keys.mesh(mesh_id, p) for p in ("meta", "vertices", "faces")),
            self.keys.upload(mesh_id, client),
            self.keys.asset(mesh_id, client),
            self.keys.plan(mesh_id, client),
        )
        if not stored + self.redis.delete(self.keys.mesh(mesh_id, "seen")):
            raise NotFound("mesh", mesh_id)
