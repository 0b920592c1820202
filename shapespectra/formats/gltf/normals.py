"""Area-weighted unit vertex normals and the bounding box for the writers, compiled (numba).

The GLB of every re-filter carries the normals and the position bounds of the filtered shape, so
they are computed per request: one pass over the faces (cross products summed into their
corners) and one over the vertices, where NumPy would gather the corners and take a sparse
product and a column-wise min and max (what a re-filter's GLB costs: bench/README.md, "Re-filter
over HTTP"). The normals are the same to the last bit: the sums run in the same order, in
float32.
"""

from __future__ import annotations

import functools

import numpy as np


def _normals_and_bounds_py(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    N = np.zeros((V.shape[0], 3), np.float32)
    low = np.full(3, np.inf, np.float32)
    high = np.full(3, -np.inf, np.float32)
    for f in range(F.shape[0]):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        ax, ay, az = V[j, 0] - V[i, 0], V[j, 1] - V[i, 1], V[j, 2] - V[i, 2]
        bx, by, bz = V[k, 0] - V[i, 0], V[k, 1] - V[i, 1], V[k, 2] - V[i, 2]
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        for v in (i, j, k):
            N[v, 0] += nx
            N[v, 1] += ny
            N[v, 2] += nz
    for v in range(V.shape[0]):
        for c in range(3):
            low[c] = min(low[c], V[v, c])
            high[c] = max(high[c], V[v, c])
        length = np.sqrt(N[v, 0] * N[v, 0] + N[v, 1] * N[v, 1] + N[v, 2] * N[v, 2])
        if length < 1e-30:  # a vertex of only degenerate faces, or of none: any unit vector
            N[v, 0], N[v, 1], N[v, 2] = 0.0, 0.0, 1.0
        else:
            N[v, 0] /= length
            N[v, 1] /= length
            N[v, 2] /= length
    return N, low, high


def _normals_and_bounds_np(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same in NumPy, the sums in the same order (face by face, corner by corner), in float32."""
    from ...face_kernels import face_normals

    n = face_normals(V, F)
    N = np.zeros((V.shape[0], 3), np.float32)
    np.add.at(N, F.ravel(), np.repeat(n, 3, axis=0))
    length = np.sqrt(N[:, 0] * N[:, 0] + N[:, 1] * N[:, 1] + N[:, 2] * N[:, 2])
    flat = length < 1e-30
    N[~flat] /= length[~flat, None]
    N[flat] = (0.0, 0.0, 1.0)
    empty = np.full(3, np.inf, np.float32)
    low = V.min(axis=0) if len(V) else empty
    high = V.max(axis=0) if len(V) else -empty
    return N, low.astype(np.float32), high.astype(np.float32)


@functools.cache
def _kernel():
    """The compiled kernel, built (or loaded from numba's cache) on first use: importing numba
    costs a process 0.3 s and 80 MB, which only the writers need."""
    from ...face_kernels import compile_loop

    return compile_loop(_normals_and_bounds_py)


def normals_and_bounds(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of float32 vertices ``V`` ``(n, 3)`` and int32 faces ``F`` ``(m, 3)`` (both C-contiguous):
    the area-weighted unit normals ``(n, 3)`` float32, ``(0, 0, 1)`` at a vertex whose faces have
    no area (or that has none), and the per-axis minimum and maximum ``(3,)`` of ``V``; compiled,
    or in NumPy for a small mesh in a process without numba (:func:`..face_kernels.compiled_for`)."""
    from ...face_kernels import compiled_for

    return _kernel()(V, F) if compiled_for(len(F)) else _normals_and_bounds_np(V, F)


def compile_now() -> None:
    """Compile the kernel (or load it from numba's cache) now rather than in the first request
    (from then on this process takes it for every mesh)."""
    _kernel()(np.eye(3, dtype=np.float32), np.array([[0, 1, 2]], np.int32))
