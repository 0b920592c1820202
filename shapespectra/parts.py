"""Each part of a shape decomposed on its own: a scene's meshes, for instance.

A decomposition of the whole shape normalises it once (unit total area) and runs one flow over
it, so every part moves on the whole shape's time scale: a small part beside a large one
reaches its coarse scales, and collapses, long before the large one has lost its fine detail.
Decomposed on its own, each part is normalised to unit area by itself and its bands mean the
same relative scales as the other parts'. The flows' schedules are in normalised time, so band
``b`` of every part covers the same times: the parts' bands are put side by side in one band
table, in the whole shape's normalised frame (a part's bands and offsets scaled by its scale over
the whole's, its positions moved into the whole's frame), and synthesis, re-filters and files
work on the result as on any decomposition. The spectrum is the sum of the parts' spectra in
the whole's units. A part whose flow stopped early has no bands past its last (zeros there: its
coarser content is in its residual).

The linear baseline ``lb`` is not offered: its bands are eigenvalue ranges, which differ from
part to part.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .bands import BandTable
from .decomposition import Decomposition
from .errors import ParameterError
from .guards import check_decomposition
from .intake import Mesh
from .methods import METHODS, FlowMethod, Method, Progress
from .operators import Geometry, normalization


def part_labels(faces: np.ndarray, n: int, groups: np.ndarray | None = None) -> np.ndarray:
    """The part of each vertex, ``(n,)`` int from 0: the connected components of the mesh, and
    components joined where ``groups`` ``(n,)`` gives their vertices one label (``-1``: none).

    With ``groups`` the glTF mesh each vertex came from, a part is one mesh of the scene (with
    all of its components), or the meshes that touch, whose seams merged them into one surface.
    """
    F = np.asarray(faces, dtype=np.int64)
    rows, cols = [F.ravel()], [F[:, [1, 2, 0]].ravel()]
    if groups is not None:
        groups = np.asarray(groups)
        for label in np.unique(groups[groups >= 0]):
            members = np.flatnonzero(groups == label)
            rows.append(members[:-1])
            cols.append(members[1:])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    from scipy.sparse.csgraph import connected_components

    return connected_components(graph, directed=False)[1]


def glb_parts(source: bytes, mesh: Mesh) -> np.ndarray:
    """``(n,)`` the part of each vertex of ``mesh``, read from the GLB ``source`` it was cleaned
    from: each mesh of the scene with the meshes that touch it (:func:`part_labels`); raises
    :class:`~shapespectra.assets.AssetError` for a GLB whose layout cannot be read back."""
    from .formats.gltf.keeping import GlbAsset

    groups = GlbAsset(source, mesh.vertices, mesh.faces).mesh_of_vertices()
    return part_labels(mesh.faces, len(mesh.vertices), groups)


def apart(method: Method) -> bool:
    """Whether ``method``'s parts can be decomposed each on its own: the flows' (not ``lb``'s)."""
    return isinstance(method, FlowMethod)


def check_method(method: str) -> FlowMethod:
    """The flow method ``method``; raises :class:`ParameterError` for one whose parts cannot be
    decomposed apart (:func:`apart`)."""
    chosen = METHODS.lookup(method)
    if not apart(chosen):
        why = (
            "its synthesis is a reconstruction of the whole mesh from its face normals"
            if chosen.own_synthesis
            else "its bands are eigenvalue ranges, which differ from part to part"
        )
        raise ParameterError(
            "parts",
            f"each part on its own is for the flows, not {method}: {why} (decompose the parts together)",
        )
    return chosen


def decompose_parts(
    mesh: Mesh,
    parts: np.ndarray,
    method: str = "m1",
    progress: Progress | None = None,
    solver: str | None = None,
    **params,
) -> Decomposition:
    """Decompose each part of ``mesh`` on its own and put the bands together (module docstring).

    Parameters
    ----------
    mesh : a cleaned :class:`~shapespectra.intake.Mesh`
    parts : (n,) int, the part of each vertex (:func:`part_labels`); every face within one part
    method : a flow of :data:`shapespectra.METHODS` (not ``lb``)
    progress : ``progress(step, total)`` over all the parts' steps
    solver, **params : as :func:`shapespectra.decompose`

    Returns
    -------
    Decomposition, in the whole mesh's normalisation; ``info["parts"]`` the number of parts
    """
    chosen = check_method(method)
    V, F = mesh.vertices, mesh.faces
    parts = np.asarray(parts, dtype=np.int64)
    if parts.shape != (len(V),) or np.any(parts[F] != parts[F[:, :1]]):
        raise ParameterError(
            "parts", "needs one part per vertex, and the three corners of a face in one part"
        )
    resolved = chosen.resolve(params)
    count = int(parts.max()) + 1 if len(parts) else 0
    members = [np.flatnonzero(parts == p) for p in range(count)]
    members = [m for m in members if len(m)]
    center, scale = normalization(V, F)
    C = chosen.channels
    results, frames = [], []
    for index, vertices in enumerate(members):
        remap = np.full(len(V), -1)
        remap[vertices] = np.arange(len(vertices))
        faces = remap[F[parts[F[:, 0]] == parts[vertices[0]]]]
        chosen.check_mesh(resolved, len(vertices), int(part_labels(faces, len(vertices)).max()) + 1)
        geom = Geometry.from_mesh(V[vertices], faces)

        def part_progress(step, total, index=index):
            if progress is not None:
                progress(index * total + step, len(members) * total)

        results.append(chosen.decompose(geom, resolved, part_progress, solver))
        frames.append((geom.center, geom.scale))
    longest = max(results, key=lambda r: len(r.band_steps))
    bands = np.zeros((len(longest.band_steps), len(V), C))
    residual = np.zeros((len(V), C))
    spectrum = np.zeros(len(longest.spectrum_times))
    base = np.zeros((len(V), 3)) if chosen.has_base else None
    direction = np.zeros((len(V), 3)) if chosen.has_base else None
    reasons = []
    for vertices, result, (part_center, part_scale) in zip(members, results, frames, strict=True):
        ratio = part_scale / scale
        bands[: len(result.bands), vertices] = ratio * result.bands
        spectrum[: len(result.spectrum)] += ratio**3 * result.spectrum  # mass ~ length^2, |Phi| ~ length
        if chosen.has_base:  # offsets scale; the base is a position
            residual[vertices] = ratio * result.residual
            base[vertices] = (part_center + part_scale * result.base - center) / scale
            direction[vertices] = result.direction
        else:
            residual[vertices] = (part_center + part_scale * result.residual - center) / scale
        if result.stop_reason:
            reasons.append(f"part of {len(vertices)} vertices: {result.stop_reason}")
    table = BandTable(
        method=method,
        params=resolved,
        band_steps=longest.band_steps,
        spectrum_times=longest.spectrum_times,
        spectrum=spectrum,
        center=center,
        scale=scale,
        channels=C,
        has_base=chosen.has_base,
        stop_reason="; ".join(reasons) or None,
        steps_run=max(r.steps_run for r in results),
        solver=", ".join(dict.fromkeys(r.solver for r in results)),
    )
    dec = Decomposition(
        table=table,
        bands=bands,
        residual=residual,
        faces=F,
        base=base,
        direction=direction,
        mesh_hash=mesh.hash,
        info={"parts": len(members)},
    )
    table.checks = check_decomposition(dec, V).to_json()
    return dec
