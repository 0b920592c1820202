"""What a decomposition costs in memory: stored, exactly, and while it runs, an upper estimate.

``stored_bytes(method, n, params, band_dtype)`` is the size of its cached parts: float32 ``f0``
and residual, the bands in ``band_dtype``, and for m3 the float32 base surface and directions.

``peak_bytes(method, n, params)`` is a fixed overhead (the interpreter, NumPy, SciPy and MKL
loaded) plus a cost per vertex: the operators, the factorisation and the flow's state (measured
per method), the float64 band sums (``bands x channels x 8`` bytes) and, for ``lb``, the
eigenvectors and the Lanczos basis (``16 k`` bytes). Calibrated on nefertiti at 200k, 1M and 2M
vertices (``bench/scaling.py``) and lb at 10k and 50k (plus the growth of its LU factor to 186k):
it lies 5-30 % above every measured peak RSS of the flows (m1 at 1M: measured 2.78 GB, estimated
3.1 GB), and is most uncertain for lb on large meshes.
"""

from __future__ import annotations

OVERHEAD_BYTES = 400 * 1024**2
"""Before any mesh: the process with its libraries loaded (about 0.1-0.15 GB) and some margin."""

PER_VERTEX_BYTES = {"naive": 2000, "m1": 2000, "m2": 2000, "m3": 1900, "lb": 9000}
"""Working memory per vertex besides the bands (measured peak RSS per vertex, rounded up). lb's
was measured at 6.5 kB up to 50k vertices; its shift-invert LU factor grows faster than n (548 to
1,667 bytes per vertex from 2.9k to 186k vertices, about n^0.27 per vertex), so 2.5 kB more
cover it to about 2M vertices."""


def channels(method: str) -> int:
    """Values per vertex of a method's bands: m3's are scalar offsets, the others x, y, z."""
    return 1 if method == "m3" else 3


def stored_bytes(method: str, vertices: int, params: dict, band_dtype: str = "float32") -> int:
    """Bytes a decomposition takes in the cache (``params``: the resolved parameters)."""
    band_bytes = 2 if band_dtype == "float16" else 4
    base_and_directions = 24 if method == "m3" else 0  # two (n, 3) float32 arrays
    return vertices * (channels(method) * (band_bytes * params["bands"] + 8) + base_and_directions)


def peak_bytes(method: str, vertices: int, params: dict) -> int:
    """Estimated peak memory of one decomposition, bytes.

    Parameters
    ----------
    method : one of :data:`shapespectra.METHODS`
    vertices : the mesh's vertex count
    params : the resolved parameters (``bands``; ``k`` for lb)
    """
    per_vertex = PER_VERTEX_BYTES[method] + 8 * channels(method) * params["bands"]
    if method == "lb":
        per_vertex += 16 * params["k"]
    return OVERHEAD_BYTES + vertices * per_vertex
