"""Who may see what: with API keys, each key is a tenant of its own.

A mesh, a decomposition or a batch belongs to the keys that uploaded, asked for or created it
(:meth:`store.Store.add_owner`); to any other key it is not there (404), and a key's DELETE
removes only its own claim (the data goes when no key claims it). Ids are content hashes, so
two keys that upload the same geometry both claim it; what each uploaded (its file, its report,
its scene's parts) is each one's own (:meth:`store.Store.put_mesh`). Without API keys there is
one tenant and no check.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends

from .auth import ClientDep
from .deps import Resources, ResourcesDep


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


def owned_mesh(mesh_id: str, resources: ResourcesDep, client: ClientDep) -> str:
    """The path's ``mesh_id``, once :func:`check` has passed: a route's access, as a dependency."""
    check(resources, "mesh", mesh_id, client)
    return mesh_id


def owned_decomposition(dec_id: str, resources: ResourcesDep, client: ClientDep) -> str:
    """The path's ``dec_id``, once :func:`check` has passed."""
    check(resources, "decomposition", dec_id, client)
    return dec_id


def owned_batch(batch_id: str, resources: ResourcesDep, client: ClientDep) -> str:
    """The path's ``batch_id``, once :func:`check` has passed."""
    check(resources, "batch", batch_id, client)
    return batch_id


OwnedMesh = Annotated[str, Depends(owned_mesh)]
OwnedDecomposition = Annotated[str, Depends(owned_decomposition)]
OwnedBatch = Annotated[str, Depends(owned_batch)]
