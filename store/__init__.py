"""The Redis layer of the service and its workers: settings, the key layout, the store and the queue.

Both ``service/`` (which reads and enqueues) and ``worker/`` (which computes and writes) import
this package; it imports only the library. Every Redis key the project writes is built here
(:class:`~store.keys.Keys`), and every failure a client can act on is a domain error of
:mod:`store.errors`, mapped to HTTP by the service.
"""

import importlib

_EXPORTS = {
    "ANONYMOUS": "store",
    "Jobs": "jobs",
    "Keys": "keys",
    "MeshEvicted": "errors",
    "NotFinished": "errors",
    "NotFound": "errors",
    "QuotaExceeded": "errors",
    "ResultExpired": "errors",
    "Settings": "config",
    "Store": "store",
    "StoreError": "errors",
    "get_settings": "config",
    "redis_client": "connection",
}
"""What ``from store import X`` finds, by the module it is in: imported on first use (PEP 562),
so that a process needing one module (an upload reader, the supervisor: :mod:`store.processes`)
loads neither Redis nor the library's methods."""

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'store' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value
