"""The benchmarks (see README.md here). Run them as modules from the repository root."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
"""The repository root."""

MESH_DIR = ROOT.parent / "shared" / "meshes"
"""Where the real meshes are by default: ``../shared/meshes`` beside the checkout."""

MESHES = [
    "cow.obj",
    "bob.off",
    "fandisk.obj",
    "homer.obj",
    "cheburashka.obj",
    "stanford-bunny.obj",
    "nefertiti.obj",
]
"""The bundled real meshes, smallest first, as the tables list them."""


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Median wall time of ``repeats`` calls of ``fn``, seconds, and the last call's result."""
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), result
