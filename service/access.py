"""Who may see what: with API keys, each key is a tenant of its own.

A mesh, a decomposition or a batch belongs to the keys that uploaded, asked for or created it
(:meth:`store.Store.add_owner`); to any other key it is not there (404), and a key's DELETE
removes only its own claim (the data goes when no key claims it). Ids are content hashes, so
two keys that upload the same geometry both claim it; what each uploaded (its file, its report,
its scene's parts) is each one's own (:meth:`store.Store.put_mesh`). Without API keys there is
one tenant and no check.
"""

from __future__ import annotations

from .deps import Resources


def claim(resources: Resources, kind: str, ident: str, client: str) -> None:
    """``client`` owns ``kind`` ``ident`` from now on."""
    if resources.settings.api_keys:
        resources.store.add_owner(kind, ident, client)


def check(resources: Resources, kind: str, ident: str, client: str) -> None:
    """:class:`~store.errors.NotFound` unless ``client`` owns it (always passes without keys)."""
    if resources.settings.api_keys:
        resources.store.require_owner(kind, ident, client)


def release(resources: Resources, kind: str, ident: str, client: str) -> bool:
    """Drop ``client``'s claim; whether anyone still claims it (always ``False`` without keys)."""
    if not resources.settings.api_keys:
        return False
    return resources.store.remove_owner(kind, ident, client) > 0
