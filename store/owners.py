"""Who may see what (:mod:`service.access`): the clients each mesh, decomposition and batch is visible to."""

from __future__ import annotations

from .errors import NotFound
from .records import REQUEST_TTL_FACTOR, Records


class Owners(Records):
    """The clients that claim a mesh, decomposition or batch."""

    def add_owner(self, kind: str, ident: str, client: str) -> None:
        """Let ``client`` see the ``kind`` (mesh, decomposition, batch) ``ident``."""
        key = self.keys.owners(kind, ident)
        with self.redis.pipeline() as pipe:
            pipe.sadd(key, client)
            pipe.expire(key, self.ttl * REQUEST_TTL_FACTOR)
            pipe.execute()

    def require_owner(self, kind: str, ident: str, client: str) -> None:
        """:class:`NotFound` unless ``client`` may see it (another client's data is not there, for it)."""
        if not self.redis.sismember(self.keys.owners(kind, ident), client):
            raise NotFound(kind, ident)

    def remove_owner(self, kind: str, ident: str, client: str) -> int:
        """``client`` may no longer see it; returns how many clients still may."""
        key = self.keys.owners(kind, ident)
        self.redis.srem(key, client)
        return self.redis.scard(key)
