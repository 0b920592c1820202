"""The spectral transform of a flow, exact in floating point (method.md section 4).

For states ``u_0 .. u_N`` at times ``0 = t_0 < ... < t_N``, velocities
``v_k = (u_k - u_{k-1}) / (t_k - t_{k-1})``, components ``Phi_k = t_k (v_{k+1} - v_k)``
(``k = 1..N-1``; this is ``phi(t_k) dt``, Eq. (6) of the paper) and residual
``R = u_{N-1} - t_{N-1} v_N``. Summation by parts gives ``sum_k Phi_k + R = u_0`` exactly, whatever
the flow did. Components are summed into contiguous bands as they stream in, so memory is
``bands x n x C``, not ``steps x n x C``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .errors import FlowError
from .flows import FlowState


@dataclass
class SpectralBands:
    """Bands of a spectral transform.

    Attributes
    ----------
    bands : (B, n, C) sum of the components of each band
    residual : (n, C)
    band_steps : (B, 2) int, first and last component index (into ``spectrum_times``) per band
    spectrum_times : (K,) time ``t_k`` of each component
    spectrum : (K,) ``S_k = sum_v m_v |Phi_k(v)|``
    steps_run : flow steps actually taken
    base, direction : (n, 3) for a method whose state is an offset from a base shape (m3)
    stop_reason : why the flow stopped early, or ``None``
    solver : the sparse solver backend(s) used (:attr:`SPDSolver.description`)
    part_stops : the parts held before the flow ended (:class:`~shapespectra.flows.PartCollapse`)
    start : (n, C) the state the flow started from, which the bands and the residual sum to
    """

    bands: np.ndarray
    residual: np.ndarray
    band_steps: np.ndarray
    spectrum_times: np.ndarray
    spectrum: np.ndarray
    steps_run: int
    base: np.ndarray | None = None
    direction: np.ndarray | None = None
    stop_reason: str | None = None
    solver: str = ""
    part_stops: list = field(default_factory=list)
    start: np.ndarray | None = None


def band_assignment(components: int, bands: int) -> np.ndarray:
    """Band index of each of ``components`` components, ``(components,)``: contiguous, as equal as can be."""
    return np.concatenate(
        [np.full(len(chunk), b) for b, chunk in enumerate(np.array_split(np.arange(components), bands))]
    )


def spectral_bands(
    states: Iterable[FlowState], mass: np.ndarray, planned_steps: int, bands: int, progress=None
) -> SpectralBands:
    """Stream a flow's states into bands, residual and spectrum.

    Parameters
    ----------
    states : the flow, starting with the state at ``t = 0``
    mass : (n,) lumped mass of the fixed metric, for the spectrum
    planned_steps : ``N``; the bands are planned for ``N - 1`` components and, if the flow stops
        early, the bands it did not reach are dropped
    bands : number of bands ``B <= N - 1``
    progress : optional ``progress(step, planned_steps)`` callback
    """
    band_of = band_assignment(planned_steps - 1, bands)
    it = iter(states)
    first = next(it)
    u_prev, t_prev = first.u, first.t
    n, C = u_prev.shape
    acc = np.zeros((bands, n, C))
    first_step = np.full(bands, -1)
    last_step = np.full(bands, -1)
    spectrum, spectrum_times = [], []
    # v_k and v_{k-1} in two buffers that trade places each step, and a scratch for phi: no fresh
    # (n, C) array a step (on 1M vertices each is 24 MB of new pages to fault in)
    v, v_prev, scratch = np.empty((n, C)), np.empty((n, C)), np.empty((n, C))
    u_before_prev, t_before_prev = u_prev, t_prev
    steps_run = 0
    for index, state in enumerate(it):
        np.subtract(state.u, u_prev, out=v)
        v /= state.t - t_prev
        if index > 0:  # (v_prev holds a velocity from the second state on)
            k = index - 1
            b = band_of[k]
            opens = first_step[b] < 0  # a band's first component is written into it, a later one added
            phi = acc[b] if opens else scratch
            np.subtract(v, v_prev, out=phi)
            phi *= t_prev
            if opens:
                first_step[b] = k
            else:
                acc[b] += phi
            last_step[b] = k
            spectrum.append(float(mass @ np.sqrt(np.einsum("ij,ij->i", phi, phi))))
            spectrum_times.append(t_prev)
        u_before_prev, t_before_prev = u_prev, t_prev
        v, v_prev = v_prev, v
        u_prev, t_prev = state.u, state.t
        steps_run = state.step
        if progress is not None:
            progress(state.step, planned_steps)
    if steps_run < 2:
        raise FlowError(
            f"the flow stopped after {steps_run} step(s); at least 2 are needed for a spectrum. "
            "Use a smaller dt (or t_end)"
        )
    residual = u_before_prev - t_before_prev * v_prev  # R = u_{N-1} - t_{N-1} v_N
    reached = first_step >= 0
    return SpectralBands(
        bands=acc if reached.all() else acc[reached],  # (a copy only of the bands reached)
        residual=residual,
        band_steps=np.column_stack([first_step[reached], last_step[reached]]),
        spectrum_times=np.asarray(spectrum_times),
        spectrum=np.asarray(spectrum),
        steps_run=steps_run,
    )
