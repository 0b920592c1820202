"""Cleaning a triangle mesh (method.md section 8), in this order, each step counted in the report:

1. vertices merged by position (texture and normal seams split one surface point into several;
   unmerged, a flow tears the seam open);
2. faces that repeat a vertex dropped; faces of zero area flipped into their neighbour (a
   closed surface stays closed), or dropped where they cannot be;
3. duplicate faces (the same three vertices) dropped;
4. unreferenced vertices dropped;
5. faces re-oriented consistently per orientable patch (libigl ``bfs_orient``, when any face
   needs it); ``m3``'s sign depends on it.

The readers (:mod:`.formats`) have triangulated every polygon before this (:mod:`.polygons`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import MeshError
from .limits import check_faces_per_vertex, check_unmerged_count, max_vertices_default
from .mesh import Mesh, geometry_hash, triangle_areas

_ZERO_AREA = 1e-14
"""A face has zero area below this fraction of the squared bounding-box diagonal."""

FLAT = 1e-6
"""A face is flat when its height over its longest edge is below this fraction of that edge:
its third vertex lies on the edge to the 6 to 8 significant digits a mesh file keeps."""


def clean_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    max_vertices: int | None = None,
    report: dict | None = None,
    max_faces_per_vertex: float | None = None,
) -> Mesh:
    """Check and clean raw arrays in the steps of the module docstring; raises :class:`MeshError`.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
    max_vertices : refuse more vertices after merging (default :data:`DEFAULT_MAX_VERTICES`)
    report : entries to start the report with (the reader puts the format there)
    max_faces_per_vertex : refuse more faces a vertex once merged and without duplicates, before
        the faces are oriented (default: no limit; :func:`check_faces_per_vertex`)
    """
    limit = max_vertices_default() if max_vertices is None else int(max_vertices)
    report = dict(report or {})
    V, F = _checked_arrays(vertices, faces, limit, report)
    V, F, unreferenced = _drop_unreferenced(V, F)
    V, F = _merge_by_position(V, F, report)  # 1
    if len(V) > limit:
        raise MeshError(
            f"the mesh has {len(V):,} vertices, more than the limit of {limit:,}; decimate it first"
        )
    F = _repair_degenerate_faces(V, F, report)  # 2
    F = _drop_duplicate_faces(F, report)  # 3
    V, F, dropped = _drop_unreferenced(V, F)  # 4
    report["unreferenced_vertices_removed"] = unreferenced + dropped
    if len(V) < 4:
        raise MeshError(f"the mesh has {len(V)} vertices after cleaning; at least 4 are needed")
    if max_faces_per_vertex is not None:
        check_faces_per_vertex(len(V), len(F), max_faces_per_vertex)
    oriented, components = _orient(F, len(V))  # 5
    report["faces_reoriented"] = int(np.any(oriented != F, axis=1).sum())
    report["components"] = components
    F = np.ascontiguousarray(oriented, dtype=np.int64)
    report.update(vertices=len(V), faces=len(F))
    V = np.ascontiguousarray(V, dtype=np.float64) + 0.0  # a signed zero stored as the zero it is
    return Mesh(vertices=V, faces=F, report=report, hash=geometry_hash(V, F))


def as_mesh(vertices, faces=None) -> Mesh:
    """A :class:`Mesh` as given, or one of checked raw arrays ``(n, 3)``, ``(m, 3)``.

    Raw arrays are checked like a loaded file; arrays that would need vertices merged or dropped
    are refused (the output must keep the caller's vertex order): clean them with
    :func:`clean_mesh` first.
    """
    if faces is None:
        if not isinstance(vertices, Mesh):
            raise MeshError("give faces, or pass a Mesh as the first argument")
        return vertices
    V = np.asarray(vertices, dtype=np.float64)
    mesh = clean_mesh(V, faces)
    if mesh.vertices.shape != V.shape:
        raise MeshError(
            f"the arrays need cleaning ({mesh.report}); pass shapespectra.clean_mesh(V, F) instead"
        )
    return Mesh(vertices=V, faces=mesh.faces, report=mesh.report, hash=mesh.hash)


def _checked_arrays(vertices, faces, limit: int, report: dict) -> tuple[np.ndarray, np.ndarray]:
    """Arrays of the right shapes and types, finite coordinates, indices in range."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"vertices must be an (n, 3) array, got shape {V.shape}")
    if F.size == 0 and len(V) == 0:
        fmt = report.get("format", "mesh").upper()
        raise MeshError(
            f"no vertices and no faces were found: not a readable {fmt} file, or an empty or truncated one"
        )
    if F.size == 0:
        raise MeshError(
            "the file has no faces (a point cloud?): spectral processing needs a triangle mesh; "
            "reconstruct a surface first"
        )
    if F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(f"faces must be an (m, 3) array of triangles, got shape {F.shape}")
    if not np.issubdtype(F.dtype, np.integer):
        if not np.all(np.isfinite(F)) or np.any(F != np.round(F)):
            raise MeshError("face indices must be integers")
    F = F.astype(np.int64)
    report.update(input_vertices=len(V), input_faces=len(F))
    check_unmerged_count("the file has", len(V), limit)
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{int(bad.sum())} vertices have NaN or infinite coordinates (first: vertex {int(np.argmax(bad))})"
        )
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"face indices must lie in [0, {len(V) - 1}], found {int(F.min())}..{int(F.max())}")
    return V, F


MERGE_RESOLUTION = 1e-10
"""Vertices closer than this fraction of the mesh's extent (per coordinate) are one point."""

MAX_EXTENT = 1e150
"""Largest span of coordinates: areas (its square) stay finite in float64."""


def position_keys(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The merge grid's cell of each of ``points`` ``(k, 3)``, as ``(k,)`` comparable keys: the
    grid of :data:`MERGE_RESOLUTION` of the extent of the box ``lo``..``hi``, centred on it."""
    extent = float((np.asarray(hi) - np.asarray(lo)).max())
    grid = np.rint((points - (lo + hi) / 2) / (extent * MERGE_RESOLUTION)).astype(np.int64)  # |grid| <= 5e9
    return np.ascontiguousarray(grid).view(np.dtype((np.void, grid.dtype.itemsize * 3))).ravel()


def _merge_by_position(V: np.ndarray, F: np.ndarray, report: dict) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: vertices at one position (to :data:`MERGE_RESOLUTION` of the mesh's extent) become one.

    Positions are compared on a grid of the normalised mesh (centred on its bounding box, divided
    by its extent), so the rounding never overflows, whatever the units or the offset; the first
    vertex of each position is kept, in the original order, with its original coordinates.
    """
    lo, hi = V.min(axis=0), V.max(axis=0)
    extent = float((hi - lo).max())
    if not np.isfinite(extent) or extent > MAX_EXTENT:
        raise MeshError(
            f"the coordinates span {extent:.3g} units, too large to compute with; rescale the mesh"
        )
    if extent == 0:
        raise MeshError("every vertex is at the same position: nothing is left to process")
    rows = position_keys(V, lo, hi)
    _, first, group = np.unique(rows, return_index=True, return_inverse=True)
    order = np.argsort(first)  # positions by first appearance
    new_index = np.empty(len(order), dtype=np.int64)
    new_index[order] = np.arange(len(order))
    report["merged_vertices"] = len(V) - len(first)
    return V[first[order]], new_index[group.ravel()][F]


def _repair_degenerate_faces(V: np.ndarray, F: np.ndarray, report: dict) -> np.ndarray:
    """Step 2: faces that repeat a vertex go; flat faces are flipped into their neighbours.

    A flat face (zero area to :data:`_ZERO_AREA`, or a height over its longest edge ``(p, q)``
    below :data:`FLAT` of that edge: collinear to the digits a file keeps) has its third vertex
    ``r`` on that edge, a T-junction closed by a sliver, common in scans and CAD exports.
    Dropping it would leave three boundary edges on a closed surface; instead the neighbour
    across ``(p, q)`` is split at ``r`` (the edge flip ``pq -> rs``), which keeps the surface (to
    the face's height), its boundary and its area, and leaves no flat face. A flat face that cannot
    be flipped (its long edge is on the boundary or shared by more than two faces, or ``rs`` is
    already an edge) stays, unless its area is zero: then it goes, counted in
    ``degenerate_faces_removed`` with the faces that repeat a vertex.
    """
    diag2 = float(np.sum((V.max(axis=0) - V.min(axis=0)) ** 2))
    zero = _ZERO_AREA * diag2
    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    F = F[~repeated]
    areas = triangle_areas(V, F)
    if np.all(areas <= zero):
        merged = report.get("merged_vertices", 0)
        why = (
            f" once the {merged:,} vertices closer than {MERGE_RESOLUTION:g} of the mesh's size "
            f"({np.sqrt(diag2):.3g} units) are merged: its detail is too small for its size"
            if merged
            else ""
        )
        raise MeshError(f"every face has zero area{why}: nothing is left to process")
    flat = np.nonzero((areas <= zero) | _caps(V, F, areas))[0]
    F, flipped, dropped = _flip_flat_faces(V, F, flat, zero, areas) if len(flat) else (F, 0, 0)
    report["degenerate_faces_flipped"] = flipped
    report["degenerate_faces_removed"] = int(repeated.sum()) + dropped
    return F


def _caps(V: np.ndarray, F: np.ndarray, areas: np.ndarray, chunk: int = 1 << 18) -> np.ndarray:
    """``(m,)`` bool: which faces are caps (:func:`_is_cap`), a chunk of faces at a time (the
    corners of all faces at once would be 72 bytes a face)."""
    out = np.zeros(len(F), dtype=bool)
    for start in range(0, len(F), chunk):
        corners = V[F[start : start + chunk]]  # (c, 3, 3)
        lengths = np.sum((np.roll(corners, -1, axis=1) - corners) ** 2, axis=2)  # edge i: i -> i + 1
        i = np.argmax(lengths, axis=1)
        rows = np.arange(len(corners))
        p, q, r = corners[rows, i], corners[rows, (i + 1) % 3], corners[rows, (i + 2) % 3]
        out[start : start + chunk] = _is_cap(p, q, r, areas[start : start + chunk])
    return out


def _is_cap(p: np.ndarray, q: np.ndarray, r: np.ndarray, area):
    """Whether triangles with longest edges ``p -> q`` ``(..., 3)`` and third corners ``r`` are
    caps: ``r`` on the edge (height below :data:`FLAT` of it) and not at its ends (farther than
    ``sqrt(FLAT)`` of it from both, or the face is a needle, which a flip only moves round)."""
    edge2 = np.sum((q - p) ** 2, axis=-1)
    along = np.sum((r - p) * (q - p), axis=-1)  # |pq| times the distance from p to r's foot
    margin = np.sqrt(FLAT) * edge2
    return (2 * area <= FLAT * edge2) & (along >= margin) & (along <= edge2 - margin)


class _EdgeFaces:
    """Faces around each undirected edge of a mesh under edits: a sorted table plus the edited edges.

    An edge of more than two faces (non-manifold: a flip never crosses it) is answered as
    :data:`CROWDED` and never edited: with thousands of faces on one edge (copies of one flat
    face, a fan of slivers), sets of all of them built and copied at every edit made the repair
    quadratic in them.
    """

    CROWDED = frozenset({-1, -2, -3})
    """The faces of an edge of more than two: three that are no faces."""

    def __init__(self, F: np.ndarray, n: int):
        self.n = n
        keys = self._keys(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2))
        self._order = np.argsort(keys, kind="stable")
        self._sorted = keys[self._order]
        self._edited: dict[int, set[int]] = {}

    def _keys(self, pairs: np.ndarray) -> np.ndarray:
        return np.minimum(pairs[:, 0], pairs[:, 1]) * self.n + np.maximum(pairs[:, 0], pairs[:, 1])

    def key(self, a: int, b: int) -> int:
        return min(a, b) * self.n + max(a, b)

    def sharing(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """How many faces of the unedited mesh share each edge ``a[i] - b[i]``."""
        keys = self._keys(np.stack([a, b], axis=1))
        return np.searchsorted(self._sorted, keys + 1) - np.searchsorted(self._sorted, keys)

    def faces(self, a: int, b: int) -> set[int] | frozenset[int]:
        k = self.key(a, b)
        if k in self._edited:
            return self._edited[k]
        lo, hi = np.searchsorted(self._sorted, [k, k + 1])
        if hi - lo > 2:
            return self.CROWDED
        return set((self._order[lo:hi] // 3).tolist())

    def replace(self, face: int, old: np.ndarray, new: np.ndarray | None) -> None:
        """Face ``face`` changes from the triangle ``old`` to ``new`` (``None``: it goes)."""
        for a, b in ((old[0], old[1]), (old[1], old[2]), (old[2], old[0])):
            around = self.faces(a, b)
            if around is not self.CROWDED:
                self._edited[self.key(a, b)] = around - {face}
        for a, b in () if new is None else ((new[0], new[1]), (new[1], new[2]), (new[2], new[0])):
            around = self.faces(a, b)
            if around is not self.CROWDED:
                self._edited[self.key(a, b)] = around | {face}


def _flip_flat_faces(
    V: np.ndarray, F: np.ndarray, flat: np.ndarray, zero: float, areas: np.ndarray
) -> tuple[np.ndarray, int, int]:
    """Flip away the flat faces ``flat`` of ``F`` (see :func:`_repair_degenerate_faces`; ``areas``
    ``(m,)`` those of ``F``).

    Returns the new faces and how many were flipped and dropped.
    """
    F = F.copy()
    edges = _EdgeFaces(F, len(V))
    alive = np.ones(len(F), dtype=bool)
    # a face of zero area whose longest edge is not shared by exactly two faces can never be
    # flipped: such faces go at once, without a step of the loop each (thousands of copies of one
    # flat face, a fan of slivers on one edge)
    corners = V[F[flat]]
    longest = np.argmax(np.sum((np.roll(corners, -1, axis=1) - corners) ** 2, axis=2), axis=1)
    p, q = F[flat, longest], F[flat, (longest + 1) % 3]
    hopeless = (areas[flat] <= zero) & (edges.sharing(p, q) != 2)
    for f in flat[hopeless].tolist():
        alive[f] = False
        edges.replace(f, F[f], None)
    flat = flat[~hopeless]

    def area_and_longest(k: int) -> tuple[float, int]:
        corners = V[F[k]]
        lengths = np.sum((np.roll(corners, -1, axis=0) - corners) ** 2, axis=1)  # edge i: i -> i + 1
        return float(triangle_areas(corners, np.array([[0, 1, 2]]))[0]), int(np.argmax(lengths))

    def is_flat(k: int) -> bool:
        area, i = area_and_longest(k)
        return area <= zero or _is_cap(V[F[k, i]], V[F[k, (i + 1) % 3]], V[F[k, (i + 2) % 3]], area)

    def give_up(f: int) -> None:  # a face of zero area goes, another stays
        if area_and_longest(f)[0] <= zero:
            alive[f] = False
            edges.replace(f, F[f], None)

    queue = [int(f) for f in flat]
    flipped = 0
    budget = 10 * len(queue) + 10  # flips can cascade along a run of collinear points; never forever
    while queue and budget:
        budget -= 1
        f = queue.pop()
        if not alive[f] or not is_flat(f):
            continue
        tri = F[f].copy()
        i = area_and_longest(f)[1]
        p, q, r = tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]  # r lies on the longest edge p -> q
        around = edges.faces(p, q) - {f}
        if len(around) != 1:  # a boundary edge, or a non-manifold one
            give_up(f)
            continue
        g = around.pop()
        nb = F[g].copy()
        j = int(np.nonzero((nb != p) & (nb != q))[0][0])
        s, g0, g1 = nb[j], nb[(j + 1) % 3], nb[(j + 2) % 3]  # the neighbour runs g0 -> g1 -> s
        if s == r or edges.faces(r, s):
            give_up(f)
            continue
        first, second = np.array([g0, r, s]), np.array([r, g1, s])  # the neighbour, split at r
        edges.replace(f, tri, first)
        edges.replace(g, nb, second)
        F[f], F[g] = first, second
        flipped += 1
        queue.extend(k for k in (f, g) if is_flat(k))
    for f in queue:  # left when the budget ran out
        if alive[f] and is_flat(f):
            give_up(f)
    return F[alive], flipped, int((~alive).sum())


def _drop_duplicate_faces(F: np.ndarray, report: dict) -> np.ndarray:
    """Step 3: of faces on the same three vertices, the first stays."""
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    report["duplicate_faces_removed"] = len(F) - len(first)
    return F[np.sort(first)]


def _orient(F: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """Faces oriented consistently per edge-connected patch, and the number of patches.

    Most meshes already are: no two faces run along a shared edge in the same direction. That is
    checked with a sort of the half-edges and the patches counted from the shared edges, in a
    fraction of the memory and time of libigl's ``bfs_orient`` (cleaning's share of an upload:
    bench/README.md, "Uploads"); only a mesh that needs flipping goes through ``bfs_orient``.
    """
    tails = F.ravel()
    heads = np.roll(F, -1, axis=1).ravel()  # half-edge 3f + i runs F[f, i] -> F[f, i + 1]
    keys = tails * n
    keys += heads
    keys.sort()
    if np.any(keys[1:] == keys[:-1]):
        import igl  # (only for a mesh that needs faces flipped)

        oriented, component = igl.bfs_orient(F)
        return oriented, int(component.max()) + 1 if len(component) else 0
    # the same buffer, now undirected: min * n + max (each computed in place, one temporary)
    np.minimum(tails, heads, out=keys)
    keys *= n
    keys += np.maximum(tails, heads)
    del heads
    order = np.argsort(keys)
    keys = keys[order]
    shared = np.nonzero(keys[1:] == keys[:-1])[0]
    del keys
    order //= 3  # half-edge h belongs to face h // 3
    m = len(F)
    graph = sp.coo_matrix((np.ones(len(shared), np.int8), (order[shared], order[shared + 1])), shape=(m, m))
    from scipy.sparse.csgraph import connected_components  # (with scipy.linalg: a fifth of the import)

    count, _ = connected_components(graph, directed=False)
    return F, int(count)


def _drop_unreferenced(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    used = np.zeros(len(V), dtype=bool)
    used[F] = True
    remap = np.cumsum(used) - 1
    return V[used], remap[F], int((~used).sum())
