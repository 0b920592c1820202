"""JSON: ``{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}``, for scripts and tests."""

from __future__ import annotations

import json

import numpy as np

from . import EXPORT_FORMATS, ExportFormat, MeshEncoder


def json_encoder(faces: np.ndarray) -> MeshEncoder:
    face_list = np.asarray(faces).tolist()

    def encode(V: np.ndarray) -> bytes:
        return json.dumps({"vertices": np.asarray(V).tolist(), "faces": face_list}).encode()

    return encode


EXPORT_FORMATS.register(
    ExportFormat("json", "application/json", "vertices and faces as JSON lists", json_encoder, rank=4)
)
