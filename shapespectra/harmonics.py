"""The linear baseline: manifold harmonics (the Laplace-Beltrami filtering of the paper's Fig. 6).

The ``k`` smallest generalised eigenpairs ``K(1) phi = lambda M phi`` give the coordinates'
expansion ``u0 ~ sum_i phi_i c_i`` with ``c_i = phi_i^T M u0``. The pairs are ordered by time
``t = 1 / lambda`` (fine detail first, as the flows' bands) and grouped into contiguous bands; the
constant modes (``lambda ~ 0``) and everything the ``k`` vectors do not span stay in the residual.
So ``sum_b band_b + R = u0`` exactly, and gains and synthesis work as for the flows.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ParameterError
from .flows import Geometry
from .spectral import SpectralBands, band_assignment

SLICE = 100
"""Eigenpairs per shift-invert solve: more than this are found slice by slice (spectrum slicing).
On 18k vertices, k = 2000 took 35 s in slices of 100, 37 s in slices of 200, 71 s in slices of 400
and 618 s in one solve; k = 200 about the same either way (4.4 s in one solve, 4.6 s in slices)."""


def manifold_harmonics(geom: Geometry, k: int, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest generalised eigenpairs of ``(K(1), M)``.

    Up to :data:`SLICE` pairs come from one shift-invert Lanczos solve; beyond, from a sequence of
    them at rising shifts (Vallet & Levy's band-by-band scheme), since one solve's cost grows with
    the square of its pair count: see :func:`sliced_eigenpairs`.

    ``progress(found, k)`` is called after each slice.

    Returns
    -------
    eigenvalues : (k,) ascending; eigenvectors : (n, k), M-orthonormal
    """
    if k >= geom.n - 1:
        raise ParameterError("k", f"must be below the number of vertices minus one ({geom.n - 1}), got {k}")
    asm = geom.assembler
    K = asm.full_matrix(asm.stiffness_data(np.ones(len(geom.F)))).tocsc()
    M = sp.diags(geom.mass).tocsc()
    if k <= SLICE:
        return _nearest(K, M, k, SHIFT_BELOW_ZERO)
    return sliced_eigenpairs(K, M, k, progress=progress)


SHIFT_BELOW_ZERO = -1e-8
"""Shift for the smallest pairs: just below 0, as K is only semi-definite."""


def _nearest(K: sp.spmatrix, M: sp.spmatrix, count: int, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` generalised eigenpairs nearest ``shift``, ascending."""
    values, vectors = spla.eigsh(K, k=count, M=M, sigma=shift, which="LM")
    order = np.argsort(values)
    return values[order], vectors[:, order]


def sliced_eigenpairs(
    K: sp.spmatrix, M: sp.spmatrix, k: int, per_slice: int = SLICE, rtol: float = 1e-7, progress=None
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest eigenpairs of ``K phi = lambda M phi`` by spectrum slicing.

    Each slice takes the ``per_slice`` pairs nearest a shift ``s``; they are every eigenvalue
    within their radius ``r`` of ``s``, so the slice is complete on ``[s - r, s + r]``. A slice
    keeps the eigenvalues above those already kept and not at its upper edge (a cluster of equal
    eigenvalues, as on a sphere, may be cut there; it is found whole by the next slice), and the
    next shift is placed so its window overlaps the last one's; a shift whose window would leave a
    gap is pulled back. Eigenvectors of distinct eigenvalues are M-orthogonal, so the slices'
    vectors together are an M-orthonormal set.
    """
    kept_values, kept_vectors = [], []
    top = -np.inf  # the largest eigenvalue kept so far
    shift = SHIFT_BELOW_ZERO
    count = 0
    while count < k:
        values, vectors = _nearest(K, M, per_slice, shift)
        radius = np.abs(values - shift).max()
        tol = rtol * np.abs(values).max()
        if top > -np.inf and shift - radius > top + tol:  # a gap below this window: step back
            shift = (shift + top) / 2
            continue
        new = (values > top + tol) & (values < shift + radius - tol)
        if not new.any():  # the window holds one cluster, cut at its edge: widen it
            per_slice = min(2 * per_slice, K.shape[0] - 2)
            continue
        kept_values.append(values[new])
        kept_vectors.append(vectors[:, new])
        count += int(new.sum())
        if progress is not None:
            progress(min(count, k), k)
        top = values[new].max()
        shift = top + 0.8 * (values.max() - values.min()) / 2
    values = np.concatenate(kept_values)[:k]
    vectors = np.concatenate(kept_vectors, axis=1)[:, :k]
    return values, vectors


def lb_bands(geom: Geometry, k: int, bands: int, progress=None) -> SpectralBands:
    """Manifold-harmonic bands of the coordinates (see the module docstring)."""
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
    band_of = band_assignment(len(order), bands)
    acc = np.zeros((bands, geom.n, 3))
    spectrum = np.empty(len(order))
    for j, i in enumerate(order):
        part = np.outer(vectors[:, i], coeffs[i])
        acc[band_of[j]] += part
        spectrum[j] = geom.mass @ np.linalg.norm(part, axis=1)
    first = np.array([np.argmax(band_of == b) for b in range(bands)])
    last = np.array([len(band_of) - 1 - np.argmax(band_of[::-1] == b) for b in range(bands)])
    residual = u0 - acc.sum(axis=0)
    if progress is not None:
        progress(k + 1, k + 1)
    return SpectralBands(
        bands=acc,
        residual=residual,
        band_steps=np.column_stack([first, last]),
        spectrum_times=1.0 / values[order],
        spectrum=spectrum,
        steps_run=k,
    )
