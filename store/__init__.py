"""The Redis layer of the service and its workers: settings, the key layout, the store and the queue.

Both ``service/`` (which reads and enqueues) and ``worker/`` (which computes and writes) import
this package; it imports only the library. Every Redis key the project writes is built here
(:class:`~store.keys.Keys`), and every failure a client can act on is a domain error of
:mod:`store.errors`, mapped to HTTP by the service.
"""

from .config import Settings, get_settings
from .connection import redis_client
from .errors import MeshEvicted, NotFinished, NotFound, QuotaExceeded, ResultExpired, StoreError
from .jobs import Jobs
from .keys import Keys
from .store import ANONYMOUS, Store

__all__ = [
    "ANONYMOUS",
    "Jobs",
    "Keys",
    "MeshEvicted",
    "NotFinished",
    "NotFound",
    "QuotaExceeded",
    "ResultExpired",
    "Settings",
    "Store",
    "StoreError",
    "get_settings",
    "redis_client",
]
