"""Every Redis key the project writes, built in one place.

Keys, under the deployment's ``key_prefix`` (``P``):

=====================================  ====================================================
``P mesh:{id}:meta``                   JSON: the geometry's counts, area, bbox
``P mesh:{id}:vertices``               float64 ``(n, 3)``, raw little-endian bytes
``P mesh:{id}:faces``                  int32 ``(m, 3)``
``P mesh:{id}:upload:{client}``        JSON: what one client uploaded of it: file name, cleaning
                                       report, what is kept, the SHA-256 of the kept file, parts
``P mesh:{id}:asset:{client}``         that client's file, when its layout is kept (shapespectra.assets)
``P mesh:{id}:plan:{client}``          what its writer learnt reading it (shapespectra.assets.Plan)
``P mesh:{id}:seen``                   a marker that outlives the mesh: evicted, not unknown
``P parts:{id}``                       int32 ``(n,)``: the scene mesh of each vertex (a content hash)
``P dec:{id}:request``                 JSON: mesh id, method, params (defaults filled)
``P dec:{id}:band:{b}``                float32 (or float16 on request) ``(n, C)``, one key per band
``P dec:{id}:f0``, ``:residual``       float32 ``(n, C)``: ``f0 = R + sum_b band_b``
``P dec:{id}:base``, ``:direction``    float32 ``(n, 3)``, methods with a base shape (m3)
``P dec:{id}:faces``                   int32 ``(m, 3)`` of the output mesh
``P dec:{id}:meta``                    JSON: the band table and sizes; written last, so its
                                       presence means the arrays are complete
``P lock:{id}``                        a decomposition's submission lock
``P batch:{id}``                       JSON: a batch's items, filter and format
``P client:{client}:active``           sorted set: a client's queued or running decompositions
``P owners:{kind}:{id}``               set: the clients (API keys) that may see a mesh, a
                                       decomposition or a batch
``P starting:{queue}``                 sorted set: the workers (host:pid) warming up before they
                                       listen, by when they count as dead
=====================================  ====================================================

and rq's own keys for the queue ``Q``: the job of decomposition ``id`` is ``Q-{id}``.
"""

from __future__ import annotations

import re


class Keys:
    """The key names of one deployment (its prefix and queue)."""

    def __init__(self, prefix: str, queue: str):
        self.prefix = prefix
        self.queue = queue

    def mesh(self, mesh_id: str, part: str) -> str:
        return f"{self.prefix}mesh:{mesh_id}:{part}"

    def upload(self, mesh_id: str, client: str) -> str:
        return self.mesh(mesh_id, f"upload:{client}")

    def asset(self, mesh_id: str, client: str) -> str:
        return self.mesh(mesh_id, f"asset:{client}")

    def plan(self, mesh_id: str, client: str) -> str:
        return self.mesh(mesh_id, f"plan:{client}")

    def parts(self, parts_id: str) -> str:
        return f"{self.prefix}parts:{parts_id}"

    def dec(self, dec_id: str, part: str) -> str:
        return f"{self.prefix}dec:{dec_id}:{part}"

    def band(self, dec_id: str, b: int) -> str:
        return self.dec(dec_id, f"band:{b}")

    def lock(self, dec_id: str) -> str:
        return f"{self.prefix}lock:{dec_id}"

    def batch(self, batch_id: str) -> str:
        return f"{self.prefix}batch:{batch_id}"

    def active_jobs(self, client: str) -> str:
        return f"{self.prefix}client:{client}:active"

    def owners(self, kind: str, ident: str) -> str:
        return f"{self.prefix}owners:{kind}:{ident}"

    def starting_workers(self) -> str:
        return f"{self.prefix}starting:{self.queue}"

    def job_id(self, dec_id: str) -> str:
        """The rq job id of a decomposition (rq allows letters, digits, ``_`` and ``-``)."""
        return re.sub(r"[^A-Za-z0-9_-]", "_", f"{self.queue}-{dec_id}")

    def patterns(self) -> list[str]:
        """Glob patterns matching every key of this deployment (ours and rq's for the queue)."""
        return [f"{self.prefix}*", f"rq:*{self.queue}*"]
