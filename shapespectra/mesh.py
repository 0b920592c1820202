"""Mesh intake: read OBJ, PLY, STL, OFF, GLB and glTF, clean the geometry, hash it.

Cleaning (method.md section 8), in this order, each step counted in :attr:`Mesh.report`:

1. vertices merged by position (texture and normal seams split one surface point into several;
   unmerged, a flow tears the seam open);
2. faces that repeat a vertex dropped; faces of zero area flipped into their neighbour (a
   closed surface stays closed), or dropped where they cannot be;
3. duplicate faces (the same three vertices) dropped;
4. unreferenced vertices dropped;
5. faces re-oriented consistently per orientable patch (libigl ``bfs_orient``, when any face
   needs it); ``m3``'s sign depends on it.

Polygons are triangulated by the readers (fans). The hash depends only on the cleaned geometry:
vertex positions at float32 precision and the faces, in order (:func:`geometry_hash`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import BinaryIO

import igl
import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components

from .errors import MeshError

FORMATS = ("obj", "ply", "stl", "off", "glb", "gltf")
DEFAULT_MAX_VERTICES = 5_000_000
"""Vertex limit when none is given; ``SHAPESPECTRA_MAX_VERTICES`` overrides it."""

SOUP_CORNERS = 6
"""A triangle soup (STL) stores each corner: about 6 per vertex of a closed mesh. The vertex limit
applies after merging; before it, files with more than this many times the limit are refused."""

FACES_PER_VERTEX = 4
"""A closed mesh has about 2 faces per vertex; files with more faces than this many times the
vertex limit are refused before they are parsed."""

HEAD_BYTES = 1 << 20
"""How much of a file is read to tell its format and check its header."""

_ZERO_AREA = 1e-14
"""A face has zero area below this fraction of the squared bounding-box diagonal."""

FLAT = 1e-6
"""A face is flat when its height over its longest edge is below this fraction of that edge:
its third vertex lies on the edge to the 6 to 8 significant digits a mesh file keeps."""


@dataclass(frozen=True)
class Mesh:
    """A cleaned triangle mesh.

    Attributes
    ----------
    vertices : (n, 3) float64 array
    faces : (m, 3) int64 array
    report : what the intake found and cleaned (counts; see the module docstring)
    hash : hex SHA-256 of the cleaned geometry
    """

    vertices: np.ndarray
    faces: np.ndarray
    report: dict = field(default_factory=dict)
    hash: str = ""

    @property
    def area(self) -> float:
        """Total surface area, in input units squared."""
        return float(triangle_areas(self.vertices, self.faces).sum())

    @property
    def bbox(self) -> list[list[float]]:
        """Axis-aligned bounding box ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``."""
        return [self.vertices.min(axis=0).tolist(), self.vertices.max(axis=0).tolist()]

    @property
    def components(self) -> int:
        """Number of face-connected components."""
        return int(self.report.get("components", 0))

    @property
    def up_axis(self) -> str:
        """The axis that is most likely up, ``"y"`` or ``"z"`` (:func:`guess_up_axis`)."""
        return guess_up_axis(self.vertices, self.faces, self.report.get("format"))

    @property
    def cleaned(self) -> dict[str, int]:
        """What cleaning changed: the non-zero counts of :data:`CLEANING_STEPS`."""
        return cleaned_counts(self.report)


CLEANING_STEPS = (
    "merged_vertices",
    "degenerate_faces_flipped",
    "degenerate_faces_removed",
    "duplicate_faces_removed",
    "unreferenced_vertices_removed",
    "faces_reoriented",
)
"""The counts of a cleaning report that say something was changed, in the order of the steps."""


def cleaned_counts(report: dict) -> dict[str, int]:
    """The non-zero counts of :data:`CLEANING_STEPS` in a cleaning ``report``."""
    return {step: int(report[step]) for step in CLEANING_STEPS if report.get(step)}


_CHUNK = 1 << 16
"""Faces per chunk of :func:`triangle_areas`, whose temporaries would otherwise be mesh-sized."""


def triangle_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas ``(m,)`` of vertices ``V`` ``(n, 3)`` and faces ``F`` ``(m, 3)``, in NumPy.

    The intake's: an upload's reader process cleans a mesh without loading numba (half a second
    and 100 MB in each reader); the flows use the compiled :func:`.face_kernels.face_areas`.
    """
    areas = np.empty(len(F))
    for start in range(0, len(F), _CHUNK):
        f = F[start : start + _CHUNK]
        e1 = V[f[:, 1]] - V[f[:, 0]]
        e2 = V[f[:, 2]] - V[f[:, 0]]
        areas[start : start + len(f)] = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return areas


def geometry_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Hex SHA-256 of the vertex positions at float32 precision and the faces, in order.

    Positions are rounded to float32, so a mesh keeps its id through a float32 file (PLY, STL,
    GLB) or a text one that prints float32 digits. Coordinates below the float32 resolution of the
    mesh's largest one (``2^-24 max |V|``) count as 0: near zero float32 keeps digits no file
    agrees on (``-0.0`` against ``0.0``, ``1e-16`` against ``0`` after a round trip through
    arithmetic).
    """
    V = np.asarray(vertices, dtype=np.float64)
    resolution = float(np.abs(V).max()) * 2.0**-24 if V.size else 0.0
    V = np.where(np.abs(V) <= resolution, 0.0, V)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(V, dtype="<f4").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()


def max_vertices_default() -> int:
    return int(os.environ.get("SHAPESPECTRA_MAX_VERTICES", DEFAULT_MAX_VERTICES))


def load_mesh(
    source: str | os.PathLike | bytes | BinaryIO,
    format: str | None = None,
    max_vertices: int | None = None,
) -> Mesh:
    """Read, check and clean a mesh.

    Binary PLY, binary STL and GLB are read from the file straight into arrays, so reading a
    large file costs about the size of its arrays in memory, not the size of the file on top;
    the text formats (OBJ, OFF, ASCII PLY and STL, glTF) are read whole.

    Parameters
    ----------
    source : a path, the file's bytes, or a seekable binary file object (read from its start)
    format : one of :data:`FORMATS`; default from the path's suffix, or sniffed from the content
    max_vertices : refuse meshes with more vertices (default :data:`DEFAULT_MAX_VERTICES`)

    Returns
    -------
    Mesh

    Raises
    ------
    MeshError
        unreadable file, unknown format, no faces, non-finite coordinates, face indices out of
        range, fewer than 4 vertices, more than ``max_vertices``.
    """
    limit = max_vertices_default() if max_vertices is None else int(max_vertices)
    V, F, fmt = read_arrays(source, format, limit)
    return clean_mesh(V, F, max_vertices=limit, report={"format": fmt})


def read_arrays(
    source: str | os.PathLike | bytes | BinaryIO, format: str | None = None, max_vertices: int | None = None
) -> tuple[np.ndarray, np.ndarray, str]:
    """The vertices ``(n, 3)`` and faces ``(m, 3)`` a file holds, before any cleaning, and its format.

    The reading half of :func:`load_mesh` (same parameters and errors); files declaring more
    than :data:`SOUP_CORNERS` times ``max_vertices`` vertices are refused before they are read.
    """
    limit = max_vertices_default() if max_vertices is None else int(max_vertices)
    if isinstance(source, (bytes, bytearray, memoryview)):
        return _read_stream(io.BytesIO(source), format, limit, None)
    if hasattr(source, "read"):
        source.seek(0)
        return _read_stream(source, format, limit, None)
    path = Path(source)
    if format is None:
        format = path.suffix.lstrip(".").lower()
    try:
        with path.open("rb") as stream:
            return _read_stream(stream, format, limit, path.resolve().parent)
    except OSError as exc:
        raise MeshError(f"cannot read {path}: {exc.strerror}") from exc


def _read_stream(stream: BinaryIO, format: str | None, limit: int, base_dir: Path | None):
    head = stream.read(HEAD_BYTES)
    size = stream.seek(0, io.SEEK_END)
    stream.seek(0)
    fmt = _resolve_format(format, head, size)
    V, F = _read(stream, head, size, fmt, limit, base_dir)
    return V, F, fmt


def clean_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    max_vertices: int | None = None,
    report: dict | None = None,
) -> Mesh:
    """Check and clean raw arrays in the steps of the module docstring; raises :class:`MeshError`.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
    max_vertices : refuse more vertices after merging (default :data:`DEFAULT_MAX_VERTICES`)
    report : entries to start the report with (the reader puts the format there)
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
    oriented, components = _orient(F, len(V))  # 5
    report["faces_reoriented"] = int(np.any(oriented != F, axis=1).sum())
    report["components"] = components
    F = np.ascontiguousarray(oriented, dtype=np.int64)
    report.update(vertices=len(V), faces=len(F))
    V = np.ascontiguousarray(V)
    return Mesh(vertices=V, faces=F, report=report, hash=geometry_hash(V, F))


FLAT_BASE_SHARE = 0.02
"""A flat base: faces facing straight down (within 2.5 degrees) of at least this share of the area."""


def guess_up_axis(V: np.ndarray, F: np.ndarray, format: str | None = None) -> str:
    """The axis that is most likely up for a viewer, ``"y"`` or ``"z"``.

    glTF is Y-up by its specification. Other files follow no rule: scans (busts, statues on a
    cut base) are often Z-up, models from modelling tools Y-up. A mesh with a flat base facing
    -Z (faces within 2.5 degrees of straight down covering :data:`FLAT_BASE_SHARE` of the area,
    more than face -Y) is taken as Z-up, any other as Y-up.

    Parameters
    ----------
    V : (n, 3) vertices; F : (m, 3) faces; format : the file's format (``"glb"``, ``"obj"``, ...)
    """
    if format in ("glb", "gltf"):
        return "y"
    normals = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    areas = np.linalg.norm(normals, axis=1)
    total = areas.sum()
    if not total > 0:
        return "y"
    facing = normals / np.maximum(areas, np.finfo(float).tiny)[:, None]
    down_z = areas[facing[:, 2] < -0.999].sum() / total
    down_y = areas[facing[:, 1] < -0.999].sum() / total
    return "z" if down_z >= FLAT_BASE_SHARE and down_z > down_y else "y"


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
    _check_unmerged_count("the file has", len(V), limit)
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
    F, flipped, dropped = _flip_flat_faces(V, F, flat, zero) if len(flat) else (F, 0, 0)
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
    """Faces around each undirected edge of a mesh under edits: a sorted table plus the edited edges."""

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

    def faces(self, a: int, b: int) -> set[int]:
        k = self.key(a, b)
        if k in self._edited:
            return self._edited[k]
        lo, hi = np.searchsorted(self._sorted, [k, k + 1])
        return set((self._order[lo:hi] // 3).tolist())

    def replace(self, face: int, old: np.ndarray, new: np.ndarray | None) -> None:
        """Face ``face`` changes from the triangle ``old`` to ``new`` (``None``: it goes)."""
        for a, b in ((old[0], old[1]), (old[1], old[2]), (old[2], old[0])):
            self._edited[self.key(a, b)] = self.faces(a, b) - {face}
        for a, b in () if new is None else ((new[0], new[1]), (new[1], new[2]), (new[2], new[0])):
            self._edited[self.key(a, b)] = self.faces(a, b) | {face}


def _flip_flat_faces(
    V: np.ndarray, F: np.ndarray, flat: np.ndarray, zero: float
) -> tuple[np.ndarray, int, int]:
    """Flip away the flat faces ``flat`` of ``F`` (see :func:`_repair_degenerate_faces`).

    Returns the new faces and how many were flipped and dropped.
    """
    F = F.copy()
    edges = _EdgeFaces(F, len(V))
    alive = np.ones(len(F), dtype=bool)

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
    fraction of the memory and time of libigl's ``bfs_orient`` (bench/README.md, "Uploads");
    only a mesh that needs flipping goes through ``bfs_orient``.
    """
    tails = F.ravel()
    heads = np.roll(F, -1, axis=1).ravel()  # half-edge 3f + i runs F[f, i] -> F[f, i + 1]
    keys = tails * n
    keys += heads
    keys.sort()
    if np.any(keys[1:] == keys[:-1]):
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
    count, _ = connected_components(graph, directed=False)
    return F, int(count)


def _check_unmerged_count(subject: str, count: int, limit: int, faces: int = 0) -> None:
    """Refuse more than :data:`SOUP_CORNERS` x the vertex limit before merging (the limit applies
    after), or more than :data:`FACES_PER_VERTEX` x the limit of faces."""
    if count > SOUP_CORNERS * limit:
        raise MeshError(
            f"{subject} {count:,} vertices, more than {SOUP_CORNERS} x the limit of {limit:,} even "
            "before merging; decimate it first"
        )
    if faces > FACES_PER_VERTEX * limit:
        raise MeshError(
            f"{subject} {faces:,} faces, more than {FACES_PER_VERTEX} x the vertex limit of {limit:,}; "
            "decimate it first"
        )


def _check_text_counts(data: bytes, fmt: str, limit: int) -> None:
    """Count a text file's vertices and faces before it is parsed, and refuse past the limits."""
    if fmt == "obj":
        lines = lambda tag: data.count(b"\n" + tag) + data.startswith(tag)  # noqa: E731
        _check_unmerged_count("the file has", lines(b"v "), limit, faces=lines(b"f "))
    elif fmt == "stl":
        faces = data.count(b"facet normal")
        _check_unmerged_count("the file has", 3 * faces, limit, faces=faces)
    elif (declared := _declared_counts(data, fmt)) is not None:
        _check_unmerged_count("the header declares", declared[0], limit, faces=declared[1])


def _drop_unreferenced(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    used = np.zeros(len(V), dtype=bool)
    used[F] = True
    remap = np.cumsum(used) - 1
    return V[used], remap[F], int((~used).sum())


def _resolve_format(format: str | None, head: bytes, size: int) -> str:
    if format:
        fmt = format.lower().lstrip(".")
        if fmt not in FORMATS:
            raise MeshError(f"unknown mesh format {format!r}; use one of {', '.join(FORMATS)}")
        return fmt
    fmt = sniff_format(head, size)
    if fmt is None:
        raise MeshError(f"cannot tell the mesh format from the content; name it, one of {', '.join(FORMATS)}")
    return fmt


def sniff_format(data: bytes, size: int | None = None) -> str | None:
    """Guess the format from the first bytes of a file of ``size`` bytes (default ``len(data)``), or ``None``."""
    size = len(data) if size is None else size
    head = data[:512]
    if head.startswith(b"glTF"):
        return "glb"
    if head.startswith(b"ply"):
        return "ply"
    if head.lstrip().startswith(b"OFF") or head.lstrip().startswith(b"COFF"):
        return "off"
    if head.lstrip().startswith(b"{"):
        return "gltf"
    if _is_binary_stl(data, size):
        return "stl"
    if head.lstrip().startswith(b"solid"):
        return "stl"
    if re.search(rb"(^|\n)\s*v\s", head):
        return "obj"
    return None


def _is_binary_stl(head: bytes, size: int) -> bool:
    return len(head) >= 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little")


def _is_binary(fmt: str, head: bytes, size: int) -> bool:
    """Whether trimesh reads this file's arrays from the stream (no text to decode)."""
    if fmt == "ply":
        return b"format binary" in (_ply_header(head) or b"")
    return fmt == "glb" or (fmt == "stl" and _is_binary_stl(head, size))


class _UploadOnlyResolver(trimesh.resolvers.Resolver):
    """Lets a glTF read only its embedded data, or files beside it when it came from a path.

    Absolute paths, ``..``, ``file://`` and network URLs are refused: a mesh file must never make
    the reader open or fetch anything outside itself.
    """

    def __init__(self, base_dir: Path | None):
        self.base_dir = base_dir

    def get(self, name: str) -> bytes:
        pure = PurePosixPath(name.replace("\\", "/"))
        if self.base_dir is None or ":" in name or pure.is_absolute() or ".." in pure.parts:
            raise MeshError(
                f"the glTF refers to an external resource {name!r}; only embedded buffers "
                "(GLB, or data: URIs) are accepted"
            )
        try:
            return (self.base_dir / pure).read_bytes()
        except OSError as exc:
            raise MeshError(f"the glTF refers to {name!r}, which cannot be read") from exc

    def get_base(self) -> _UploadOnlyResolver:
        return self

    def write(self, name: str, data) -> None:
        raise MeshError("writing through a mesh resolver is not allowed")

    def namespaced(self, namespace: str) -> _UploadOnlyResolver:
        return self

    def keys(self):
        return iter(())


TRIMESH_LOCK = threading.Lock()
"""trimesh's readers are not thread-safe (concurrent PLY reads in one process raised
"AST constructor recursion depth mismatch" in the service's soak test): one read or write at a
time (:mod:`shapespectra.export` takes it too)."""

_PLY_ELEMENT = re.compile(rb"^element\s+(\w+)\s+(\d+)", re.MULTILINE)


def _ply_header(data: bytes) -> bytes | None:
    """A PLY file's header, up to ``end_header``; ``None`` without one."""
    end = data.find(b"end_header")
    return None if end < 0 else data[:end]


def _ply_elements(header: bytes) -> dict[str, int]:
    """Element counts a PLY header declares: ``{"vertex": n, "face": m, ...}``."""
    return {name.decode(): int(count) for name, count in _PLY_ELEMENT.findall(header)}


def _declared_counts(data: bytes, fmt: str) -> tuple[int, int] | None:
    """(vertices, faces) an ASCII PLY or OFF header declares, to detect truncated files."""
    if fmt == "ply":
        header = _ply_header(data)
        if header is None or b"format ascii" not in header:
            return None
        elements = _ply_elements(header)
        return elements.get("vertex", 0), elements.get("face", 0)
    if fmt == "off":
        numbers = re.findall(rb"^\s*(\d+)\s+(\d+)", data[:4096].split(b"OFF", 1)[-1], re.MULTILINE)
        return (int(numbers[0][0]), int(numbers[0][1])) if numbers else None
    return None


def _check_ply_header(data: bytes, limit: int) -> None:
    header = _ply_header(data)
    if header is None:
        raise MeshError("not a PLY file: no end_header line")
    elements = _ply_elements(header)
    _check_unmerged_count(
        "the PLY header declares", elements.get("vertex", 0), limit, faces=elements.get("face", 0)
    )
    if elements.get("tristrips", 0) and not elements.get("face", 0):
        raise MeshError(
            "the PLY stores its surface as triangle strips (element tristrips), which are not "
            "supported; re-export it with a face list"
        )


def _trimesh_arrays(
    stream: BinaryIO, fmt: str, resolver: trimesh.resolvers.Resolver
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces from trimesh's reader for ``fmt``.

    The format's own loader is called, not ``trimesh.load``: that builds a Trimesh (and for
    ``force="mesh"`` a scene and deep copies of it, raw PLY elements included), which took 8x the
    memory of the arrays on a 1M-vertex PLY. A scene that is not one geometry placed once, with no
    transform on any node (instancing, node or parent transforms), still goes through
    ``trimesh.load`` to be flattened.
    """
    start = stream.tell()
    kwargs = trimesh.exchange.load.mesh_loaders[fmt](stream, resolver=resolver, skip_materials=True)
    if "geometry" in kwargs:  # a scene: OBJ, glTF, GLB
        geometry = list(kwargs["geometry"].values())
        graph = list(kwargs.get("graph") or ())
        placements = [edge for edge in graph if edge.get("geometry") is not None]
        single = len(geometry) == 1 and isinstance(geometry[0], dict) and len(placements) <= 1
        if single and all(np.allclose(edge.get("matrix", np.eye(4)), np.eye(4)) for edge in graph):
            kwargs = geometry[0]
        else:
            stream.seek(start)
            loaded = trimesh.load(stream, file_type=fmt, process=False, force="mesh", resolver=resolver)
            kwargs = {"vertices": getattr(loaded, "vertices", None), "faces": getattr(loaded, "faces", None)}
    empty = np.zeros((0, 3))
    V, F = kwargs.get("vertices"), kwargs.get("faces")
    return (empty if V is None else V), (empty if F is None else F)


def _read(
    stream: BinaryIO, head: bytes, size: int, fmt: str, limit: int, base_dir: Path | None
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces as the reader gives them; ``head`` is the file's first bytes."""
    if size <= len(head) and not head.strip():
        raise MeshError("the file is empty")
    if fmt == "ply":
        _check_ply_header(head, limit)
    if fmt == "stl" and _is_binary_stl(head, size):
        faces = int.from_bytes(head[80:84], "little")
        _check_unmerged_count("the file has", 3 * faces, limit, faces=faces)
    declared = None
    if not _is_binary(fmt, head, size):
        data = stream.read()
        if fmt == "obj":
            # trimesh's OBJ reader splits on single spaces: tabs and CR would lose every face.
            data = data.replace(b"\t", b" ").replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        elif fmt == "gltf":
            try:
                json.loads(data)
            except ValueError as exc:
                raise MeshError(f"not a glTF file: its JSON does not parse ({exc})") from None
            except RecursionError:
                raise MeshError(
                    "not a usable glTF file: its JSON nests deeper than a reader can follow"
                ) from None
        _check_text_counts(data, fmt, limit)
        declared = _declared_counts(data, fmt)
        stream = io.BytesIO(data)
    try:
        with TRIMESH_LOCK:
            V, F = _trimesh_arrays(stream, fmt, _UploadOnlyResolver(base_dir))
        V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
        F = np.asarray(F)
    except MeshError:
        raise
    except Exception as exc:  # the readers raise anything from KeyError to struct.error
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, MeshError):
            raise cause from None
        reason = str(exc) or type(exc).__name__  # RecursionError and friends say nothing
        if declared is not None:
            reason = (
                f"it is truncated or malformed (its header declares {declared[0]:,} vertices and "
                f"{declared[1]:,} faces; the reader said: {reason})"
            )
        raise MeshError(f"cannot read the file as {fmt.upper()}: {reason}") from exc
    # (a file without faces is a point cloud, refused as such by clean_mesh)
    if declared is not None and F.size and (len(V) < declared[0] or len(F) < declared[1]):
        raise MeshError(
            f"the file is truncated: its header declares {declared[0]:,} vertices and {declared[1]:,} faces, "
            f"it holds {len(V):,} and {len(F):,} (triangles)"
        )
    return V, F.reshape(-1, 3) if F.size else np.zeros((0, 3), dtype=np.int64)
