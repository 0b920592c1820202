"""JSON: ``{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}``, for scripts and tests.

Written by orjson from the arrays themselves: ten times faster than ``json.dumps`` of their
lists, which held the interpreter for the whole dump, so
that a service answering JSON re-filters starved its own event loop (its readiness probe
answered a false 503 under that load). Positions are written as float64 (a float32 vertex's
exact value, as ``json`` wrote it).
"""

from __future__ import annotations

import numpy as np
import orjson

from . import FORMATS, ExportFormat, Format, MeshEncoder


def json_encoder(faces: np.ndarray) -> MeshEncoder:
    F = np.ascontiguousarray(faces, dtype=np.int64)

    def encode(V: np.ndarray) -> bytes:
        vertices = np.ascontiguousarray(V, dtype=np.float64)
        return orjson.dumps({"vertices": vertices, "faces": F}, option=orjson.OPT_SERIALIZE_NUMPY)

    return encode


FORMATS.register(
    Format(
        "json",
        rank=7,
        writer=ExportFormat("json", "application/json", "vertices and faces as JSON lists", json_encoder),
    )
)
