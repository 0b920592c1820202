"""Shared fixtures: the bundled meshes and a unit icosphere."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

import shapespectra as ss

DATA = Path(__file__).parent / "data"
COW = Path(ss.__file__).parent / "data" / "cow.obj"
REAL_MESHES = [COW, DATA / "bob.off", DATA / "fandisk.obj"]


@pytest.fixture(scope="session")
def cow() -> ss.Mesh:
    return ss.load_mesh(COW)


@pytest.fixture(scope="session")
def icosphere() -> tuple[np.ndarray, np.ndarray]:
    """A 4-times subdivided icosphere (2,562 vertices)."""
    sphere = trimesh.creation.icosphere(subdivisions=4)
    return np.asarray(sphere.vertices), np.asarray(sphere.faces)


def random_similarity(seed: int) -> tuple[float, np.ndarray, np.ndarray]:
    """A random scale, rotation (3, 3) and translation (3,)."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.diag(r))
    if np.linalg.det(R) < 0:
        R[:, 0] *= -1
    return float(rng.uniform(0.2, 5.0)), R, rng.normal(size=3) * 10
