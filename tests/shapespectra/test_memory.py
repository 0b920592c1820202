"""Memory: the exact stored size and the working-memory estimate the service checks."""

import numpy as np
import pytest

from shapespectra.memory import OVERHEAD_BYTES, peak_bytes, stored_bytes


def test_stored_bytes_by_hand():
    # float32 f0 and residual (8 bytes per channel) plus the bands; m3 adds float32 base and directions
    assert stored_bytes("m1", 10, 16, {"bands": 4}) == 10 * 3 * (4 * 4 + 8)
    assert stored_bytes("m1", 10, 16, {"bands": 4}, "float16") == 10 * 3 * (2 * 4 + 8)
    assert stored_bytes("m3", 10, 16, {"bands": 4}) == 10 * (4 * 4 + 8 + 24)
    # ntv's bands live on the faces: 16 faces' normals in 4 bands and the remainder, besides the
    # normalised input per vertex
    assert stored_bytes("ntv", 10, 16, {"bands": 4}) == 16 * 3 * (5 * 4 + 8) + 10 * 12


def test_peak_bytes_reads_each_method_declaration():
    assert peak_bytes("m1", 1000, 2000, {"bands": 8}) == OVERHEAD_BYTES + 1000 * (2000 + 8 * 3 * 8)
    # lb: its 8 groups of eigenvectors and the remainder they do not span
    assert peak_bytes("lb", 1000, 2000, {"bands": 8, "k": 100}) == OVERHEAD_BYTES + 1000 * (
        9000 + 1600 + 8 * 3 * 9
    )
    # ntv's grow with the faces: every component and the remainder kept until the bands are summed
    ntv = {"bands": 4, "components": 8}
    assert (
        peak_bytes("ntv", 1000, 2000, ntv)
        == OVERHEAD_BYTES + 2000 * (800 + 24 * 9) + 1000 * 100 + 2000 * 8 * 3 * 5
    )


@pytest.mark.slow
@pytest.mark.parametrize("method", ["m1", "m3"])
def test_memory_estimate_bounds_the_measured_peak(cow, tmp_path, method):
    """A fresh process decomposing a 46k-vertex mesh stays under the estimate the service checks.

    (Its peak is read from ``VmHWM``, which starts afresh at exec; ``ru_maxrss`` would count the
    test process it was started from.)"""
    import json
    import subprocess
    import sys

    import trimesh

    from shapespectra.memory import peak_bytes

    V, F = cow.vertices, cow.faces
    for _ in range(2):
        V, F = trimesh.remesh.subdivide(V, F)
    np.savez(tmp_path / "mesh.npz", V=V, F=F)
    code = (
        "import json, sys, numpy as np, shapespectra as ss; "
        f"d = np.load({str(tmp_path / 'mesh.npz')!r}); "
        f"dec = ss.decompose(d['V'], d['F'], method={method!r}); "
        "hwm = next(line for line in open('/proc/self/status') if line.startswith('VmHWM')); "
        "print(json.dumps({'params': dec.params, 'peak': int(hwm.split()[1]) * 1024}))"
    )
    out = json.loads(
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    )
    estimate = peak_bytes(method, len(V), len(F), out["params"])
    assert out["peak"] < estimate < 3 * out["peak"], (out["peak"], estimate)
