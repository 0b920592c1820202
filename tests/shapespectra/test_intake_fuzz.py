"""A fuzzing harness for the readers (hypothesis): valid files of every format, mutated (bytes
flipped, inserted, cut, slices repeated, numbers made huge or negative), must either read into a
mesh that keeps every invariant of the intake or be refused with a MeshError, within a bounded
time; never any other exception. ``FUZZ_EXAMPLES`` sets the examples per format (CI's default
is bounded so that the harness takes about half a minute)."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import signal
import zipfile
from contextlib import contextmanager

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shapespectra as ss
from shapespectra.intake import ReadLimits
from tests.samples import CUBE_QUADS, CUBE_STRIPS, CUBE_V, gltf_with_buffer_uri, polygon_file, strips_ply

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "60"))
SECONDS_PER_EXAMPLE = 10
LIMITS = ReadLimits(
    max_vertices=20_000, max_gltf_nodes=200, max_gltf_instances=200, max_inflated_bytes=4 << 20
)


def _seeds() -> dict[str, bytes]:
    sphere = trimesh.creation.icosphere(subdivisions=1)
    V, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    mixed = [list(map(int, f)) for f in F[2:]] + [[int(F[0][0]), int(F[0][1]), int(F[0][2]), int(F[1][2])]]
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    indices = np.array([0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2], "<u4").tobytes()
    doc = json.loads(
        gltf_with_buffer_uri(
            "data:application/octet-stream;base64," + base64.b64encode(positions + indices).decode()
        )
    )
    doc["buffers"][0]["byteLength"] = 96
    doc["bufferViews"].append({"buffer": 0, "byteOffset": 48, "byteLength": 48})
    doc["accessors"].append({"bufferView": 1, "componentType": 5125, "count": 12, "type": "SCALAR"})
    doc["meshes"][0]["primitives"][0]["indices"] = 1
    zipped = io.BytesIO()
    with zipfile.ZipFile(zipped, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("cube/cube.obj", polygon_file("obj", CUBE_V, CUBE_QUADS.tolist()))
        archive.writestr("cube/cube.mtl", b"newmtl a\nKd 1 0 0\n")
    scene = trimesh.Scene([sphere, trimesh.creation.box()])
    return {
        "obj": polygon_file("obj", V, mixed),
        "off": polygon_file("off", V, mixed),
        "ply-ascii": polygon_file("ply", V, mixed),
        "ply-binary": polygon_file("ply", V, mixed, binary=True),
        "ply-strips": strips_ply(CUBE_V, CUBE_STRIPS, binary=True),
        "stl-binary": sphere.export(file_type="stl"),
        "stl-ascii": sphere.export(file_type="stl_ascii").encode(),
        "glb": scene.export(file_type="glb"),
        "gltf": json.dumps(doc).encode(),
        "zip": zipped.getvalue(),
    }


SEEDS = _seeds()
FORMAT = {
    "ply-ascii": "ply",
    "ply-binary": "ply",
    "ply-strips": "ply",
    "stl-binary": "stl",
    "stl-ascii": "stl",
}

NUMBER = re.compile(rb"-?\d+(\.\d+)?(e-?\d+)?")
mutation = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(0, 255)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=64)),
    st.tuples(st.just("delete"), st.floats(0, 1), st.integers(1, 256)),
    st.tuples(st.just("truncate"), st.floats(0, 1), st.just(0)),
    st.tuples(st.just("repeat"), st.floats(0, 1), st.integers(1, 512)),
    st.tuples(
        st.just("number"),
        st.floats(0, 1),
        st.sampled_from([b"-1", b"0", b"4294967295", b"1e308", b"nan", b"99999999999"]),
    ),
)


def mutate(data: bytes, steps) -> bytes:
    for kind, where, arg in steps:
        at = int(where * len(data)) if data else 0
        if kind == "flip" and data:
            at = min(at, len(data) - 1)
            data = data[:at] + bytes([arg]) + data[at + 1 :]
        elif kind == "insert":
            data = data[:at] + arg + data[at:]
        elif kind == "delete":
            data = data[:at] + data[at + arg :]
        elif kind == "truncate":
            data = data[:at]
        elif kind == "repeat":
            data = data[:at] + data[at : at + arg] + data[at:]
        elif kind == "number":
            numbers = list(NUMBER.finditer(data))
            if numbers:
                found = numbers[min(int(where * len(numbers)), len(numbers) - 1)]
                data = data[: found.start()] + arg + data[found.end() :]
    return data


@contextmanager
def time_limit(seconds: float):
    """Fail the example when a read takes longer than ``seconds`` (a hang, or work without bound)."""

    def expired(signum, frame):
        raise TimeoutError(f"a read took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def check_read(data: bytes, fmt: str | None) -> None:
    """Either a mesh that keeps the intake's invariants, or a MeshError with a message."""
    with time_limit(SECONDS_PER_EXAMPLE):
        try:
            mesh = ss.load_mesh(data, fmt, limits=LIMITS)
        except ss.MeshError as exc:
            assert str(exc) and "Traceback" not in str(exc)
            return
    V, F = mesh.vertices, mesh.faces
    assert V.dtype == np.float64 and V.ndim == 2 and V.shape[1] == 3 and np.isfinite(V).all()
    assert F.dtype == np.int64 and F.shape[1] == 3 and len(F) > 0
    assert F.min() >= 0 and F.max() < len(V) and len(V) >= 4
    assert np.all(F[:, 0] != F[:, 1]) and np.all(F[:, 1] != F[:, 2]) and np.all(F[:, 0] != F[:, 2])
    assert len(V) <= LIMITS.max_vertices and mesh.report["faces"] == len(F)
    assert re.fullmatch("[0-9a-f]{64}", mesh.hash)


@pytest.mark.slow
@pytest.mark.parametrize("seed", list(SEEDS))
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(steps=st.lists(mutation, min_size=1, max_size=4), named=st.booleans())
def test_mutated_files_read_or_are_refused(seed, steps, named):
    data = mutate(SEEDS[seed], steps)
    check_read(data, FORMAT.get(seed, seed) if named else None)


@settings(max_examples=EXAMPLES, deadline=None, database=None)
@given(data=st.binary(max_size=4096), fmt=st.sampled_from([None, *ss.FORMATS]))
def test_random_bytes_are_refused_or_read(data, fmt):
    check_read(data, fmt)


def test_the_seeds_are_read():
    for name, data in SEEDS.items():
        assert ss.load_mesh(data, FORMAT.get(name, name), limits=LIMITS).faces.size, name
