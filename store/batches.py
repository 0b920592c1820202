"""Batch records (:mod:`service.batches`)."""

from __future__ import annotations

import json

from .errors import NotFound
from .records import Records


class Batches(Records):
    """A batch's record: its items, filter and format."""

    def put_batch(self, batch_id: str, record: dict) -> None:
        self.redis.set(self.keys.batch(batch_id), json.dumps(record), ex=self.ttl)

    def batch(self, batch_id: str) -> dict:
        """A batch record; raises :class:`NotFound`."""
        raw = self.redis.get(self.keys.batch(batch_id))
        if raw is None:
            raise NotFound("batch", batch_id)
        return json.loads(raw)
