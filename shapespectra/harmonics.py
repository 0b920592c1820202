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


def manifold_harmonics(geom: Geometry, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest generalised eigenpairs of ``(K(1), M)``.

    Returns
    -------
    eigenvalues : (k,) ascending; eigenvectors : (n, k), M-orthonormal
    """
    if k >= geom.n - 1:
        raise ParameterError("k", f"must be below the number of vertices minus one ({geom.n - 1}), got {k}")
    asm = geom.assembler
    K = asm.full_matrix(asm.stiffness_data(np.ones(len(geom.F)))).tocsc()
    M = sp.diags(geom.mass).tocsc()
    # Shift-invert just below 0: K is only semi-definite.
    values, vectors = spla.eigsh(K, k=k, M=M, sigma=-1e-8, which="LM")
    order = np.argsort(values)
    return values[order], vectors[:, order]


def lb_bands(geom: Geometry, k: int, bands: int, progress=None) -> SpectralBands:
    """Manifold-harmonic bands of the coordinates (see the module docstring)."""
    values, vectors = manifold_harmonics(geom, k)
    if progress is not None:
        progress(1, 2)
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
        progress(2, 2)
    return SpectralBands(
        bands=acc,
        residual=residual,
        band_steps=np.column_stack([first, last]),
        spectrum_times=1.0 / values[order],
        spectrum=spectrum,
        steps_run=k,
    )
