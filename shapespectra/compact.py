"""Compact bands for a client that recombines them itself (the web page).

A client that moves gains recombines ``V = allpass + sum_b (g_b - 1) D_b``. Sent as float32,
nefertiti's 32 bands are 19 MB. Here each band ``D_b`` is sent as int16 with a scale of its own
where that keeps the recombined mesh within ``tolerance`` of the float32 one for *every* gain in
:data:`GAIN_RANGE` at once, and as float32 where it would not (a coarse band that moves the
whole shape by many edge lengths): the guarantee is a bound, not a measurement.

A band stored as int16 with scale ``s`` is off by at most ``s / 2`` per value; with gains ``g_b``
the recombined mesh is off by at most ``sum_b |g_b - 1| s_b / 2``. Each of the ``B`` bands gets
an equal share of the tolerance: ``s_b <= 2 tolerance / (B span)``, ``span`` the largest
``|g - 1|`` over the gain range.

Layout of :func:`encode` (little-endian, offsets in bytes multiples of 4):

* the all-pass vertices, float32 ``(n, 3)``;
* the scales, float32 ``(B,)``: ``s_b > 0`` for an int16 band, ``0`` for a float32 one;
* each band in order: int16 ``(n, 3)`` padded to a multiple of 4 bytes, or float32 ``(n, 3)``;
* the faces, uint32 ``(m, 3)``.
"""

from __future__ import annotations

import numpy as np

GAIN_RANGE = (0.0, 3.0)
"""The gains a client offers (the web page's sliders); compact bands keep their bound over it."""
TOLERANCE_EDGES = 1e-3
"""The default tolerance, in mean edge lengths of the mesh."""
INT16_MAX = 32767


def mean_edge_length(V: np.ndarray, F: np.ndarray) -> float:
    """Mean length of the edges of faces ``F`` ``(m, 3)`` on vertices ``V`` ``(n, 3)`` (each
    interior edge counted twice, as every face's three)."""
    V = np.asarray(V, dtype=np.float64)
    lengths = [np.linalg.norm(V[F[:, i]] - V[F[:, (i + 1) % 3]], axis=1) for i in range(3)]
    return float(np.mean(np.concatenate(lengths))) if len(F) else 0.0


def band_scales(
    maxima: np.ndarray, tolerance: float, gain_range: tuple[float, float] = GAIN_RANGE
) -> np.ndarray:
    """Per-band int16 scales ``(B,)`` float32 for bands whose largest ``|D_b|`` is ``maxima``
    ``(B,)``; ``0`` where a band must stay float32 to keep the bound (see the module)."""
    maxima = np.asarray(maxima, dtype=np.float64)
    span = max(abs(gain_range[0] - 1.0), abs(gain_range[1] - 1.0))
    largest_step = 2.0 * tolerance / (max(len(maxima), 1) * span)
    scales = maxima / INT16_MAX
    # float32 rounding of the scale itself must not push a band over its share
    fits = (scales * (1 + 1e-6) <= largest_step) & (maxima > 0)
    return np.where(fits, scales, 0.0).astype("<f4")


def encode(
    allpass: np.ndarray, displacements: list[np.ndarray], faces: np.ndarray, tolerance: float
) -> bytes:
    """The payload of the module's layout.

    Parameters
    ----------
    allpass : (n, 3) the all-pass vertices
    displacements : B arrays (n, 3), ``D_b``
    faces : (m, 3) int
    tolerance : the bound on the recombined mesh's error, in the vertices' units
    """
    maxima = np.array([float(np.abs(D).max()) if D.size else 0.0 for D in displacements])
    scales = band_scales(maxima, tolerance)
    parts = [np.asarray(allpass, "<f4"), scales]
    for D, scale in zip(displacements, scales, strict=True):
        if scale > 0:
            q = np.rint(np.asarray(D, np.float64) / float(scale)).astype("<i2")
            parts.append(q)
            if q.nbytes % 4:
                parts.append(np.zeros(1, "<i2"))
        else:
            parts.append(np.asarray(D, "<f4"))
    parts.append(np.asarray(faces, "<u4"))
    return b"".join(memoryview(np.ascontiguousarray(p)).cast("B") for p in parts)


def decode(
    payload: bytes, vertices: int, faces: int, bands: int
) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """The all-pass vertices ``(n, 3)`` float32, the displacements (B arrays ``(n, 3)`` float32)
    and the faces ``(m, 3)`` uint32 of an :func:`encode` payload."""
    size = 3 * vertices
    offset = 4 * size
    allpass = np.frombuffer(payload, "<f4", size, 0).reshape(vertices, 3)
    scales = np.frombuffer(payload, "<f4", bands, offset)
    offset += 4 * bands
    displacements = []
    for scale in scales:
        if scale > 0:
            q = np.frombuffer(payload, "<i2", size, offset)
            displacements.append((q * np.float32(scale)).reshape(vertices, 3))
            offset += 2 * size + (2 * size) % 4
        else:
            displacements.append(np.frombuffer(payload, "<f4", size, offset).reshape(vertices, 3))
            offset += 4 * size
    F = np.frombuffer(payload, "<u4", 3 * faces, offset).reshape(faces, 3)
    if offset + F.nbytes != len(payload):
        raise ValueError(f"payload has {len(payload)} bytes, the layout {offset + F.nbytes}")
    return allpass, displacements, F
