"""The linear baseline: manifold harmonics (the Laplace-Beltrami filtering of the paper's Fig. 6).

The ``k`` smallest generalised eigenpairs ``K(1) phi = lambda M phi`` give the coordinates'
expansion ``u0 = sum_i phi_i c_i + r`` with ``c_i = phi_i^T M u0`` and ``r`` what the ``k``
vectors do not span. The pairs are ordered by time ``t = 1 / lambda`` (fine detail first, as the
flows' bands) and grouped into contiguous bands. ``r`` holds every frequency above the ``k``-th
eigenvalue: it is the finest band, band 0, placed at half the finest eigenvector's time (a
low-pass by eigenfunctions sets it to 0, as any filter of the finest band does). The constant
modes (``lambda ~ 0``, one per component) are the residual. So ``sum_b band_b + R = u0``
exactly, and gains and synthesis work as for the flows.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .errors import FlowError, ParameterError
from .operators import Geometry
from .solver import SPDSolver, available
from .spectral import SpectralBands, band_assignment

if TYPE_CHECKING:
    import scipy.sparse.linalg as spla

ONE_SOLVE = 200
"""Up to this many eigenpairs come from one shift-invert solve; more are found slice by slice
(spectrum slicing), :data:`SLICE` pairs per solve: one solve's cost grows with the square of its
pair count (bench/README.md, "m3 against Laplace-Beltrami filtering")."""

SLICE = 100
"""Pairs per slice: the fastest of the sizes measured (bench/README.md, "m3 against
Laplace-Beltrami filtering")."""


def manifold_harmonics(
    geom: Geometry, k: int, progress: Callable[[int, int], None] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest generalised eigenpairs of ``(K(1), M)``.

    Up to :data:`ONE_SOLVE` pairs come from one shift-invert Lanczos solve; beyond, from a
    sequence of them at rising shifts (Vallet & Levy's band-by-band scheme), since one solve's
    cost grows with the square of its pair count: see :func:`sliced_eigenpairs`.

    ``progress(found, k)`` is called after each slice.

    Returns
    -------
    eigenvalues : (k,) ascending; eigenvectors : (n, k), M-orthonormal
    """
    if k >= geom.n - 1:
        raise ParameterError("k", f"must be below the number of vertices minus one ({geom.n - 1}), got {k}")
    K = geom.cotangent_stiffness()
    M = sp.diags(geom.mass).tocsc()
    if k <= ONE_SOLVE:
        return _nearest(K, M, k, BELOW_ZERO * spectral_scale(K, M))
    return sliced_eigenpairs(K, M, k, progress=progress)


BELOW_ZERO = -1e-5
"""Shift for the smallest pairs, times :func:`spectral_scale`: below 0, as K is only semi-definite
(constants are in its null space, one per component), and close to it, where shift-invert
converges fastest: on 44 components -1e-3 of the scale was slower than -1e-5 or than scipy's
``eigsh(..., sigma=-1e-6)``, which give the same eigenvalues to 1e-8 relative (bench/README.md,
"Real meshes"). Much closer still, as -1e-8 of the (then mean) scale, the null space swamped
shift-invert: with 110 components the first non-zero eigenvalues came out 2.4e-5 off."""


def spectral_scale(K: sp.spmatrix, M: sp.spmatrix) -> float:
    """The median of ``K_ii / M_ii`` (M diagonal): a typical generalised eigenvalue of the mesh.

    The median, not the mean ``trace(M^-1 K) / n``: a sliver (a vertex of tiny mass, a
    near-collinear face with a huge cotangent) has a ratio up to 1e12 times the others', and one
    in a thousand vertices pushed the mean, and with it the shift, 3e9 times further from the
    smallest eigenvalues, where shift-invert converges slowly (bench/README.md, "Real meshes").
    """
    return float(np.median(K.diagonal() / M.diagonal()))


def _nearest(K: sp.spmatrix, M: sp.spmatrix, count: int, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` generalised eigenpairs nearest ``shift``, ascending.

    The Lanczos start vector is fixed (ARPACK's default is random), so the same mesh gives the
    same bands every time.
    """
    import scipy.sparse.linalg as spla  # (0.1-0.2 s to import: only where eigenpairs are wanted)

    start = np.random.default_rng(0).standard_normal(K.shape[0])
    if shift >= 0 or not available("qdldl"):
        values, vectors = spla.eigsh(K, k=count, M=M, sigma=shift, which="LM", v0=start)
    else:
        with _shift_inverse(K, M, shift) as inverse:
            values, vectors = spla.eigsh(K, k=count, M=M, sigma=shift, which="LM", v0=start, OPinv=inverse)
    order = np.argsort(values)
    return values[order], vectors[:, order]


def shift_invert_backend(k: int) -> str:
    """Which factorisations apply ``(K - s M)^-1`` when ``k`` pairs are asked for, in words."""
    if not available("qdldl"):
        return "SuperLU"
    return "qdldl" if k <= ONE_SOLVE else "qdldl below 0, SuperLU for the slices above"


@contextlib.contextmanager
def _shift_inverse(K: sp.spmatrix, M: sp.spmatrix, shift: float) -> Iterator[spla.LinearOperator]:
    """``(K - shift M)^-1`` for ``shift < 0`` (the matrix is then positive definite) as a linear
    operator, by qdldl's LDL^T: ARPACK applies it some 500 times for 200 pairs, and qdldl's
    solves took nefertiti's 200 pairs from 17-19 s (eigsh's own SuperLU) to 14 s (PARDISO's,
    3 ms of overhead per call, took twice as long)."""
    import scipy.sparse.linalg as spla

    upper = sp.triu(K - shift * M, format="csr")
    upper.sort_indices()
    n = K.shape[0]
    with SPDSolver(upper.indptr, upper.indices, n, "qdldl") as solver:
        solver.factor(upper.data)
        yield spla.LinearOperator(
            (n, n), matvec=lambda x: solver.solve(x.reshape(n, 1))[:, 0], dtype=np.float64
        )


TRUSTED = 0.7
"""The part of a slice's radius whose eigenvalues are kept (see :func:`sliced_eigenpairs`)."""


def sliced_eigenpairs(
    K: sp.spmatrix,
    M: sp.spmatrix,
    k: int,
    per_slice: int = SLICE,
    rtol: float = 1e-7,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest eigenpairs of ``K phi = lambda M phi`` by spectrum slicing.

    Each slice takes the ``per_slice`` pairs nearest a shift ``s``: in exact arithmetic every
    eigenvalue within their radius ``r`` of ``s``. Lanczos can miss a copy of a multiple
    eigenvalue near the rim of that window (seen on an icosphere, whose eigenvalues come in
    clusters of 2l + 1), so a slice is trusted only within :data:`TRUSTED` ``r`` of its shift.
    Slices meet at cuts: a slice keeps the eigenvalues from the last cut up to a new cut, placed
    in a gap of at least ``rtol`` times the spectrum's scale inside its trusted part (so a
    cluster of equal eigenvalues is never split; the next slice finds it whole). The next shift
    is placed so its trusted part overlaps the cut; a shift whose trusted part would leave a gap
    is pulled back, and a window with nothing new (one wide cluster) is widened. Eigenvectors of
    distinct eigenvalues are M-orthogonal, so the slices' vectors together are an M-orthonormal
    set (checked to 1e-13 up to k = n - 2). ``progress(found, k)`` is called after each slice.
    """
    n = K.shape[0]
    scale = spectral_scale(K, M)
    tol = rtol * scale
    kept_values, kept_vectors = [], []
    cut = -np.inf  # every eigenvalue below it is kept, every one above it is not yet
    shift = BELOW_ZERO * scale
    size = per_slice
    count = 0
    while count < k:
        values, vectors = _nearest(K, M, size, shift)
        radius = np.abs(values - shift).max()
        if cut > -np.inf and shift - TRUSTED * radius > cut:  # a gap below the trusted part: step back
            shift = max((shift + cut) / 2, cut + tol)
            continue
        # the new cut: in a gap of at least tol, below the window's edge (values are ascending)
        gap_after = (np.diff(values) > tol) & (values[:-1] < shift + TRUSTED * radius - tol)
        last = np.nonzero(gap_after)[0]
        new_cut = (values[last[-1]] + values[last[-1] + 1]) / 2 if len(last) else cut
        new = (values >= cut) & (values < new_cut)
        if not new.any():  # the window is one cluster, cut at its edge: widen it
            if size >= n - 2:
                raise FlowError(f"spectrum slicing found no new eigenpair near {shift:.6g} with {size} pairs")
            size = min(2 * size, n - 2)
            continue
        kept_values.append(values[new])
        kept_vectors.append(vectors[:, new])
        count += int(new.sum())
        if progress is not None:
            progress(min(count, k), k)
        cut = new_cut
        # the next trusted part reaches a tenth of a window below the cut; the shift is never
        # close to it (a shift on an eigenvalue, the null space above all, makes K - s M singular)
        shift = cut + max((TRUSTED - 0.1) * (values.max() - values.min()) / 2, 1e3 * tol)
        size = per_slice
    values = np.concatenate(kept_values)[:k]
    vectors = np.concatenate(kept_vectors, axis=1)[:, :k]
    return values, vectors


def lb_bands(geom: Geometry, k: int, bands: int, progress=None) -> SpectralBands:
    """Manifold-harmonic bands of the coordinates (see the module docstring): ``bands`` groups
    of eigenvectors after the unspanned remainder, ``bands + 1`` in all."""
    # progress in eigenpairs found, then one more unit for the bands
    values, vectors = manifold_harmonics(
        geom, k, None if progress is None else lambda found, _: progress(found, k + 1)
    )
    if progress is not None:
        progress(k, k + 1)
    u0 = geom.V
    coeffs = vectors.T @ (geom.mass[:, None] * u0)  # (k, 3)
    modes = values > 1e-8 * values.max()
    order = np.nonzero(modes)[0][::-1]  # largest eigenvalue = smallest time first
    if bands > len(order):
        raise ParameterError("bands", f"must be at most the {len(order)} non-constant modes, got {bands}")
    band_of = band_assignment(len(order), bands) + 1  # band 0: the remainder
    acc = np.zeros((bands + 1, geom.n, 3))
    spectrum = np.empty(len(order) + 1)
    for j, i in enumerate(order):
        part = np.outer(vectors[:, i], coeffs[i])
        acc[band_of[j]] += part
        spectrum[j + 1] = geom.mass @ np.linalg.norm(part, axis=1)
    residual = vectors[:, ~modes] @ coeffs[~modes]  # each component's constant: the base
    acc[0] = u0 - residual - acc[1:].sum(axis=0)  # what the k vectors do not span
    spectrum[0] = geom.mass @ np.linalg.norm(acc[0], axis=1)
    steps = np.concatenate([[0], band_of])
    first = np.array([np.argmax(steps == b) for b in range(bands + 1)])
    last = np.array([len(steps) - 1 - np.argmax(steps[::-1] == b) for b in range(bands + 1)])
    times = 1.0 / values[order]
    if progress is not None:
        progress(k + 1, k + 1)
    return SpectralBands(
        bands=acc,
        residual=residual,
        band_steps=np.column_stack([first, last]),
        spectrum_times=np.concatenate([[times[0] / 2], times]),
        spectrum=spectrum,
        steps_run=k,
        start=u0,
    )
