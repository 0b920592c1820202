"""The per-face loops of the flows' operators: areas and lumped mass, hat gradients, squared
gradient norms, and the fixed pattern of ``M + dt K(w)`` with its scatter.

Every kernel is one loop over faces that reads a face's three corners once, written twice: as a
loop compiled by numba (``_{name}_py``, compiled on first use or loaded from numba's cache) and in
NumPy (``_{name}_np``), which gathers the corners into mesh-sized temporaries instead. Both give
the same numbers to the last bit (the sums run in the same order; the operators' tests check it
on every bundled mesh). Once loaded, the compiled loops are the faster for every kernel (the
scatter alone is about even on large meshes) and need no sparse gradient ``G`` (240 MB at 1M
vertices);
loading them (numba's import, then each loop from its cache) costs a fresh process more than the
NumPy loops cost a small mesh's whole flow (bench/README.md, "Kernels" and "Cold start"). So
:func:`compiled_for` gives a process that has not loaded numba (a command line, a notebook, a
script of one small mesh) the NumPy loops on meshes of fewer than :data:`COMPILED_FROM_FACES`
faces, until its NumPy flows have cost what the load does (:func:`count_numpy_flow`), and the
compiled loops otherwise (a worker, after :func:`shapespectra.warm_up`).

numba keeps its cache in ``NUMBA_CACHE_DIR`` when that is set, else beside this file
(``__pycache__``), else, where that is not writable (a site-packages the user cannot write), in
the user's cache folder (``~/.cache/numba``, where the container image keeps it); where none is
writable the loops compile in each process that loads them.
"""

from __future__ import annotations

import os
import sys
import threading

import numpy as np

UPPER_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
"""The six entries ``(i, j)`` of a face's symmetric 3 x 3 local matrix that the upper triangle holds."""


def _areas_py(V, F, out):
    for f in range(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        ux, uy, uz = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
        vx, vy, vz = V[c, 0] - V[a, 0], V[c, 1] - V[a, 1], V[c, 2] - V[a, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        out[f] = 0.5 * np.sqrt(nx * nx + ny * ny + nz * nz)
    return out


def _mass_py(F, areas, out):
    out[:] = 0.0
    for f in range(F.shape[0]):
        third = areas[f] / 3.0
        out[F[f, 0]] += third
        out[F[f, 1]] += third
        out[F[f, 2]] += third
    return out


def _hat_py(V, F, out):
    for f in range(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        ux, uy, uz = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
        vx, vy, vz = V[c, 0] - V[a, 0], V[c, 1] - V[a, 1], V[c, 2] - V[a, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        twice_area2 = nx * nx + ny * ny + nz * nz
        if twice_area2 == 0.0:
            out[f] = 0.0
            continue
        # n x e / (2A)^2 with n the unnormalised normal (|n| = 2A) is unit(n) x e / 2A
        s = 1.0 / twice_area2
        for i in range(3):
            p, q = F[f, (i + 1) % 3], F[f, (i + 2) % 3]  # the edge opposite corner i, from p to q
            ex, ey, ez = V[q, 0] - V[p, 0], V[q, 1] - V[p, 1], V[q, 2] - V[p, 2]
            out[f, i, 0] = (ny * ez - nz * ey) * s
            out[f, i, 1] = (nz * ex - nx * ez) * s
            out[f, i, 2] = (nx * ey - ny * ex) * s
    return out


def _norms2_py(hat, F, u, out):
    for f in range(F.shape[0]):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        for c in range(u.shape[1]):
            ui, uj, uk = u[i, c], u[j, c], u[k, c]
            gx = hat[f, 0, 0] * ui + hat[f, 1, 0] * uj + hat[f, 2, 0] * uk
            gy = hat[f, 0, 1] * ui + hat[f, 1, 1] * uj + hat[f, 2, 1] * uk
            gz = hat[f, 0, 2] * ui + hat[f, 1, 2] * uj + hat[f, 2, 2] * uk
            out[f, c] = gx * gx + gy * gy + gz * gz
    return out


def _pattern_py(F, n, pairs):
    m = F.shape[0]
    # every row's candidate columns: its diagonal, then the larger end of each edge it starts
    count = np.ones(n + 1, dtype=np.int64)
    for f in range(m):
        for e in range(3, 6):
            r = min(F[f, pairs[e, 0]], F[f, pairs[e, 1]])
            count[r + 1] += 1
    count[0] = 0
    start = np.cumsum(count)
    fill = start[:-1].copy()
    columns = np.empty(start[n], dtype=np.int64)
    for r in range(n):
        columns[fill[r]] = r
        fill[r] += 1
    for f in range(m):
        for e in range(3, 6):
            p, q = F[f, pairs[e, 0]], F[f, pairs[e, 1]]
            columns[fill[min(p, q)]] = max(p, q)
            fill[min(p, q)] += 1
    # sort each row (a handful of entries) and keep each column once
    indptr = np.zeros(n + 1, dtype=np.int64)
    indices = np.empty(start[n], dtype=np.int32)
    nnz = 0
    for r in range(n):
        lo, hi = start[r], start[r + 1]
        for k in range(lo + 1, hi):  # insertion sort, in place
            value = columns[k]
            j = k - 1
            while j >= lo and columns[j] > value:
                columns[j + 1] = columns[j]
                j -= 1
            columns[j + 1] = value
        for k in range(lo, hi):
            if k == lo or columns[k] != columns[k - 1]:
                indices[nnz] = columns[k]
                nnz += 1
        indptr[r + 1] = nnz
    # where each face's six upper entries go
    slots = np.empty((m, 6), dtype=np.int64)
    for f in range(m):
        for e in range(6):
            p, q = F[f, pairs[e, 0]], F[f, pairs[e, 1]]
            r, c = min(p, q), max(p, q)
            k = indptr[r]
            while indices[k] != c:
                k += 1
            slots[f, e] = k
    diagonal = indptr[:-1].copy()  # every row starts with its diagonal
    return indptr.astype(np.int32), indices[:nnz].copy(), slots, diagonal


def _local_stiffness_py(hat, areas, pairs, out):
    for f in range(hat.shape[0]):
        for e in range(6):
            i, j = pairs[e, 0], pairs[e, 1]
            out[f, e] = areas[f] * (
                hat[f, i, 0] * hat[f, j, 0] + hat[f, i, 1] * hat[f, j, 1] + hat[f, i, 2] * hat[f, j, 2]
            )
    return out


def _scatter_py(slots, local, w, out):
    out[:] = 0.0
    for f in range(slots.shape[0]):
        for e in range(6):
            out[slots[f, e]] += local[f, e] * w[f]
    return out


COMPILED_FROM_FACES = 200_000
"""Meshes of this many faces or more use the compiled kernels even in a process that has not
loaded numba yet; smaller ones, there, the NumPy ones: about where a fresh process's first m1
flow takes as long on the NumPy kernels as on the compiled ones, numba's load counted
(bench/README.md, "Cold start")."""


def compiled_for(faces: int, numpy_seconds: float = 0.0) -> bool:
    """Whether a mesh of ``faces`` faces takes the compiled kernels here: a large one, or any once
    this process has loaded numba (a worker after :func:`shapespectra.warm_up`), or has spent
    :data:`NUMBA_LOAD_SECONDS` on the NumPy ones (:func:`count_numpy_flow`), or whose work would
    take the NumPy kernels ``numpy_seconds`` (an estimate) beyond that;
    ``SHAPESPECTRA_KERNELS=numpy`` or ``compiled`` decides for every mesh."""
    chosen = os.environ.get("SHAPESPECTRA_KERNELS", "auto")
    if chosen in ("numpy", "compiled"):
        return chosen == "compiled"
    return (
        faces >= COMPILED_FROM_FACES
        or "numba" in sys.modules
        or max(_numpy_seconds[0], numpy_seconds) >= NUMBA_LOAD_SECONDS
    )


_kernels: dict[str, object] = {}
_kernels_lock = threading.Lock()


def _compiled(name: str):
    """The kernel ``_{name}_py`` compiled (or loaded from numba's cache): numba is imported on the
    first use, not at import (bench/README.md, "Kernels"); when numba's cache holds
    no compiled kernel yet (a fresh install), a line on stderr says that it compiles; where numba
    can write no cache folder (module docstring), it compiles in this process without one. Safe
    to call from several threads."""
    kernel = _kernels.get(name)
    if kernel is None:
        with _kernels_lock:
            kernel = _kernels.get(name)
            if kernel is None:
                kernel = _kernels[name] = compile_loop(globals()[f"_{name}_py"])
    return kernel


def compile_loop(function, **options):
    """``function`` compiled by numba (``nogil``, and ``options``), loaded from numba's cache where
    it has it, and cached there, where numba can write a cache folder (module docstring); where it
    can write none, compiled in this process alone. The first compile of a process that finds
    nothing cached says so on stderr (:func:`announce_compiling`). Every compiled loop of the
    package is made here."""
    import numba

    announce_compiling(function)
    try:
        return numba.njit(cache=True, nogil=True, **options)(function)
    except RuntimeError:  # ("no locator available": no cache folder numba can write)
        return numba.njit(nogil=True, **options)(function)


NUMBA_LOAD_SECONDS = 0.9
"""About what importing numba and loading the kernels from its cache costs a process (numba's
import, and its first kernel, whose typing registries import scipy.linalg among them);
``python -m bench.cold_start`` measures it (bench/README.md, "Cold start")."""

_numpy_seconds = [0.0]


def count_numpy_flow(seconds: float) -> None:
    """A flow of ``seconds`` ran on the NumPy kernels. Once such flows have taken
    :data:`NUMBA_LOAD_SECONDS` in all, the next kernel a process needs loads the compiled ones (in
    the caller's thread, no thread of its own: a process may fork): it has spent on the slower
    kernels what loading the faster ones costs, and goes on. A process of one short flow (a
    command on one mesh) never pays for them."""
    _numpy_seconds[0] += seconds


_announced = False


def announce_compiling(function) -> None:
    """Say on stderr, once a process, that numba is about to compile (seconds, on a fresh install)
    when its cache has nothing for ``function``."""
    global _announced
    if _announced:
        return
    try:
        from numba.core.caching import FunctionCache

        cached = os.path.exists(FunctionCache(function)._cache_file._index_path)
    except Exception:  # numba's cache layout is its own: when it cannot be read, say nothing
        return
    if not cached:
        _announced = True
        print(
            "shapespectra: compiling its kernels for this machine (numba; once, a few seconds: the next "
            "runs load them from its cache)",
            file=sys.stderr,
            flush=True,
        )


# -- the same loops in NumPy, for small meshes in a process without numba ----------------------


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m, 3)`` each face's ``(b - a) x (c - a)``, unnormalised (its length twice the area), in
    ``V``'s type, computed as the compiled loops do."""
    return np.stack(_cross_components(V, F), axis=1)


def _columns(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``V``'s coordinates ``(3, n)`` and ``F``'s corners ``(3, m)``, each row contiguous."""
    return np.ascontiguousarray(V.T), np.ascontiguousarray(F.T)


def _cross_components(
    V: np.ndarray, F: np.ndarray, columns=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three components of each face's ``(b - a) x (c - a)``, ``(m,)`` each. Coordinates and
    corners are gathered as contiguous columns (``columns``, :func:`_columns`, when the caller has
    them), faster than ``np.cross`` on gathered rows, and a fresh process touches fewer new pages."""
    (X, Y, Z), (A, B, C) = _columns(V, F) if columns is None else columns
    xa, ya, za = X[A], Y[A], Z[A]
    ux, uy, uz = X[B], Y[B], Z[B]
    ux -= xa
    uy -= ya
    uz -= za
    vx, vy, vz = X[C], Y[C], Z[C]
    vx -= xa
    vy -= ya
    vz -= za
    nx, ny, nz = uy * vz, uz * vx, ux * vy
    nx -= uz * vy
    ny -= ux * vz
    nz -= uy * vx
    return nx, ny, nz


def _areas_np(V, F, out):
    nx, ny, nz = _cross_components(V, F)
    nx *= nx
    ny *= ny
    nz *= nz
    nx += ny
    nx += nz
    np.sqrt(nx, out=out)
    out *= 0.5
    return out


def _mass_np(F, areas, out):
    out[:] = np.bincount(F.ravel(), weights=np.repeat(areas / 3.0, 3), minlength=len(out))
    return out


def _hat_np(V, F, out):
    columns = _columns(V, F)
    nx, ny, nz = _cross_components(V, F, columns)
    twice_area2 = nx * nx
    twice_area2 += ny * ny
    twice_area2 += nz * nz
    s = np.divide(1.0, twice_area2, out=np.zeros_like(twice_area2), where=twice_area2 != 0)
    (X, Y, Z), corners = columns
    for i in range(3):
        p, q = corners[(i + 1) % 3], corners[(i + 2) % 3]  # the edge opposite corner i
        ex, ey, ez = X[q] - X[p], Y[q] - Y[p], Z[q] - Z[p]
        out[:, i, 0] = (ny * ez - nz * ey) * s
        out[:, i, 1] = (nz * ex - nx * ez) * s
        out[:, i, 2] = (nx * ey - ny * ex) * s
    return out


def hat_matrix(hat: np.ndarray, F: np.ndarray, n: int):
    """The hat gradients ``(m, 3, 3)`` as the sparse gradient ``(3m, n)``: row ``3f + d`` holds
    component ``d`` of face ``f``'s three hat gradients at its three vertices, in corner order."""
    import scipy.sparse as sp

    m = len(F)
    indices = np.repeat(F[:, None, :], 3, axis=1).ravel()
    data = np.ascontiguousarray(hat.transpose(0, 2, 1)).ravel()
    return sp.csr_matrix((data, indices, np.arange(0, 9 * m + 1, 3)), shape=(3 * m, n))


def hat_columns(hat: np.ndarray) -> np.ndarray:
    """The hat gradients ``(m, 3, 3)`` as ``(3, 3, m)``: ``[i, d]`` is one contiguous column of
    every face's component ``d`` at corner ``i``, for the NumPy kernels' products."""
    return np.ascontiguousarray(hat.transpose(1, 2, 0))


def _norms2_np(hat, F, u, out, columns=None):
    # per channel, the corners' values gathered as three contiguous columns: faster than the
    # sparse gradient's product (csr_matvecs) for a fresh process (bench/README.md, "Cold start")
    H = hat_columns(hat) if columns is None else columns
    corners = np.ascontiguousarray(F.T)
    for c in range(u.shape[1]):
        uc = np.ascontiguousarray(u[:, c])
        ui, uj, uk = uc[corners[0]], uc[corners[1]], uc[corners[2]]
        for d in range(3):
            g = H[0, d] * ui
            g += H[1, d] * uj
            g += H[2, d] * uk
            g *= g
            if d == 0:
                out[:, c] = g
            else:
                out[:, c] += g
    return out


def _pattern_np(F, n, pairs):
    m = len(F)
    p, q = F[:, pairs[:, 0]], F[:, pairs[:, 1]]  # (m, 6)
    keys = np.empty(n + 6 * m, dtype=np.int64)  # every diagonal, then the faces' entries
    keys[:n] = np.arange(n, dtype=np.int64) * (n + 1)
    face_keys = keys[n:].reshape(m, 6)
    np.minimum(p, q, out=face_keys)
    face_keys *= n
    face_keys += np.maximum(p, q)
    unique, inverse = _unique_inverse(keys, n * (n + 1))
    indices = (unique % n).astype(np.int32)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(unique // n, minlength=n))]).astype(np.int32)
    return indptr, indices, inverse[n:].reshape(m, 6), indptr[:-1].astype(np.int64)


def _unique_inverse(keys: np.ndarray, bound: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(keys, return_inverse=True)`` for non-negative ``keys`` below ``bound``; ``keys``
    is overwritten. Each key's position packed into its low bits, one sort of the values does
    what an argsort does, and faster (bench/README.md, "Cold start")."""
    bits = len(keys).bit_length()
    if bound.bit_length() + bits > 63:
        return np.unique(keys, return_inverse=True)
    keys <<= bits
    keys |= np.arange(len(keys), dtype=np.int64)
    keys.sort()
    where = keys & ((1 << bits) - 1)
    keys >>= bits
    first = np.empty(len(keys), dtype=bool)
    first[:1] = True
    np.not_equal(keys[1:], keys[:-1], out=first[1:])
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[where] = np.cumsum(first) - 1
    return keys[first], inverse


def _local_stiffness_np(hat, areas, pairs, out):
    for e, (i, j) in enumerate(pairs):
        out[:, e] = areas * (
            hat[:, i, 0] * hat[:, j, 0] + hat[:, i, 1] * hat[:, j, 1] + hat[:, i, 2] * hat[:, j, 2]
        )
    return out


def scatter_matrix(slots: np.ndarray, local: np.ndarray, nnz: int):
    """The scatter of :func:`scatter` as a sparse ``(nnz, m)`` matrix, column ``f`` holding face
    ``f``'s six local entries at their slots: its product with ``w`` runs the compiled loop's
    sums in its order (scipy's ``csc_matvec``), for the NumPy kernels."""
    import scipy.sparse as sp

    m = len(slots)
    return sp.csc_matrix((local.ravel(), slots.ravel(), np.arange(0, 6 * m + 1, 6)), shape=(nnz, m))


def _scatter_np(slots, local, w, out, matrix=None):
    np.copyto(out, (scatter_matrix(slots, local, len(out)) if matrix is None else matrix) @ w)
    return out


def _kernel(name: str, faces: int):
    """The kernel ``name`` for a mesh of ``faces`` faces: compiled or NumPy (:func:`compiled_for`)."""
    return _compiled(name) if compiled_for(faces) else globals()[f"_{name}_np"]


def _pairs() -> np.ndarray:
    return np.array(UPPER_PAIRS, dtype=np.int64)


def _vf(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas ``(m,)`` of vertices ``V`` ``(n, 3)`` and faces ``F`` ``(m, 3)``."""
    V, F = _vf(V, F)
    return _kernel("areas", len(F))(V, F, np.empty(len(F)))


def lumped_mass(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Diagonal of the lumped barycentric mass matrix ``(n,)``: a third of each incident area."""
    return _kernel("mass", len(F))(_vf(V, F)[1], face_areas(V, F), np.empty(len(V)))


def hat_gradients(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The gradients of the three hat functions of every face, ``(m, 3, 3)``: ``[f, i, d]`` is
    component ``d`` of the gradient of vertex ``F[f, i]``'s hat function on face ``f``
    (``n x e_i / 2A``, ``e_i`` the edge opposite corner ``i``; zero on a face without area)."""
    V, F = _vf(V, F)
    return _kernel("hat", len(F))(V, F, np.empty((len(F), 3, 3)))


def squared_gradient_norms(hat: np.ndarray, F: np.ndarray, u: np.ndarray, columns=None) -> np.ndarray:
    """``|grad u_c|^2`` per face and channel ``(m, C)`` of ``u`` ``(n, C)`` from ``hat``
    ``(m, 3, 3)`` (:func:`hat_gradients`) and faces ``F`` ``(m, 3)``; ``columns``, the NumPy path's
    :func:`hat_columns` of them, when the caller keeps them across steps."""
    u = np.ascontiguousarray(u, dtype=np.float64)
    out = np.empty((len(F), u.shape[1]))
    F = np.ascontiguousarray(F, dtype=np.int64)
    if compiled_for(len(F)):
        return _compiled("norms2")(np.ascontiguousarray(hat), F, u, out)
    return _norms2_np(hat, F, u, out, columns)


def upper_pattern(F: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The upper triangle of ``M + dt K``'s pattern: every edge once and the diagonal.

    Returns
    -------
    indptr : (n + 1,) int32 and indices : (nnz,) int32, CSR with sorted columns, each row's
        diagonal first
    slots : (m, 6) int64, where each face's entries :data:`UPPER_PAIRS` go in the data array
    diagonal : (n,) int64, where each row's diagonal is
    """
    return _kernel("pattern", len(F))(np.ascontiguousarray(F, dtype=np.int64), int(n), _pairs())


def local_stiffness(hat: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """``a_f grad_i . grad_j`` for each face's :data:`UPPER_PAIRS`, ``(m, 6)``."""
    return _kernel("local_stiffness", len(hat))(
        np.ascontiguousarray(hat), np.ascontiguousarray(areas), _pairs(), np.empty((len(hat), 6))
    )


def scatter(slots: np.ndarray, local: np.ndarray, w: np.ndarray, nnz: int, matrix=None) -> np.ndarray:
    """The data array ``(nnz,)`` of ``sum_f w_f local_f`` in the pattern of :func:`upper_pattern`;
    ``matrix``, the NumPy path's :func:`scatter_matrix`, when the caller keeps it across steps."""
    w = np.ascontiguousarray(w, dtype=np.float64)
    if compiled_for(len(slots)):
        return _compiled("scatter")(slots, local, w, np.empty(nnz))
    return _scatter_np(slots, local, w, np.empty(nnz), matrix)


def warm_up() -> None:
    """Compile every kernel (or load it from numba's cache) on a two-face mesh: from then on this
    process takes the compiled kernels for every mesh."""
    import numba  # noqa: F401  (loaded: compiled_for says yes from now on)

    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    areas, hat = face_areas(V, F), hat_gradients(V, F)
    lumped_mass(V, F)
    squared_gradient_norms(hat, F, V[:, :1])
    indptr, indices, slots, _ = upper_pattern(F, len(V))
    scatter(slots, local_stiffness(hat, areas), np.ones(len(F)), len(indices))
