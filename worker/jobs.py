"""rq job functions: plain, importable, taking ids.

The job's progress (0..1) goes to ``job.meta["progress"]``; a failure leaves a message a user can
read in ``job.meta["error"]``, and ``job.meta["error_kind"]``: ``"input"`` (the mesh or the
parameters; never retried, since it would fail the same way) or ``"internal"`` (retried).
"""

from __future__ import annotations

from rq import get_current_job

import shapespectra as ss
from store import Store


class JobInputError(Exception):
    """What the job needs is no longer in Redis."""


def decompose_job(decomposition_id: str, layout: dict) -> dict:
    """Run the decomposition ``decomposition_id`` (its request is in the store) and store its bands.

    Parameters
    ----------
    decomposition_id : the decomposition's id
    layout : where its data is, :attr:`store.Store.layout` of the service that queued it
    """
    job = get_current_job()
    store = Store(job.connection, **layout)
    try:
        request = store.request(decomposition_id)
        if request is None:
            raise JobInputError(f"decomposition {decomposition_id} has no stored request")
        mesh = store.mesh(request["mesh_id"])
        if mesh is None:
            raise JobInputError(f"mesh {request['mesh_id']} is no longer stored; upload it again")
        last = [-1.0]

        def progress(step: int, total: int) -> None:
            value = round(step / total, 3)
            if value - last[0] >= 0.01:
                last[0] = value
                job.meta["progress"] = value
                job.save_meta()

        dec = ss.decompose(mesh, method=request["method"], progress=progress, **request["params"])
        meta = store.put_result(decomposition_id, dec, request.get("band_dtype", "float32"))
    except Exception as exc:
        deterministic = isinstance(exc, ss.ShapeSpectraError | JobInputError)
        job.meta["error"] = (
            str(exc) if deterministic else f"internal error in the worker ({type(exc).__name__}: {exc})"
        )
        job.meta["error_kind"] = "input" if deterministic else "internal"
        job.save_meta()
        if deterministic:
            job.retries_left = 0  # the same input fails the same way: no retry
        raise
    job.meta["progress"] = 1.0
    job.save_meta()
    return {"bands": dec.n_bands, "bytes": meta["bytes"]}
