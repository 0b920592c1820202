"""What can go wrong with stored data, as domain errors; the service maps each to a status once.

Each message says what to do about it.
"""

from __future__ import annotations


class StoreError(Exception):
    """Base class of the store's errors a client can act on."""


class NotFound(StoreError):
    """No such mesh, decomposition, batch or batch item (never stored here, or deleted)."""

    def __init__(self, kind: str, ident: str):
        self.kind, self.ident = kind, ident
        super().__init__(f"no {kind} with id {ident!r}")


class MeshEvicted(StoreError):
    """A mesh that was stored here is gone (its TTL passed, or Redis evicted it)."""

    def __init__(self, mesh_id: str):
        self.mesh_id = mesh_id
        super().__init__(f"mesh {mesh_id} is no longer stored (expired or evicted); upload it again")


class NotFinished(StoreError):
    """A decomposition's result was asked for before it finished."""

    def __init__(self, dec_id: str, status: str):
        self.dec_id, self.status = dec_id, status
        hint = " POST it again to recompute." if status == "expired" else ""
        super().__init__(f"decomposition {dec_id} is {status}, not finished.{hint}")


class ResultExpired(StoreError):
    """A finished decomposition's arrays are gone (TTL or eviction) while it was being read."""

    def __init__(self, dec_id: str):
        self.dec_id = dec_id
        super().__init__(f"decomposition {dec_id} has expired; POST it again to recompute")


class QuotaExceeded(StoreError):
    """A client already has as many queued or running decompositions as it may."""

    retry_after_seconds = 10

    def __init__(self, active: int):
        self.active = active
        super().__init__(
            f"{active} decompositions of yours are queued or running, the most this service allows; "
            "wait for some to finish"
        )
