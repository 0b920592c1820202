"""A fuzzing harness for the readers (hypothesis): valid files of every format (polygons of every
shape, a glTF's sparse accessors and textures among them), mutated (bytes flipped, inserted, cut,
slices repeated, numbers made huge or negative; a zip's end record and central directory field by
field), must either read into a mesh that keeps every invariant of the intake or be refused with
a MeshError, within a bounded time; never any other exception. Random polygons are cut into their
own corners, and simple ones keep their area. ``FUZZ_EXAMPLES`` sets the examples per format
(CI's default is bounded so that the harness takes about half a minute)."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import signal
import struct
import warnings
import zipfile
from contextlib import contextmanager

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shapespectra as ss
from shapespectra.intake import ReadLimits, triangulate
from shapespectra.intake.polygons import Ragged
from shapespectra.testing import polygon_file, strips_ply
from tests.samples import (
    CUBE_QUADS,
    CUBE_STRIPS,
    CUBE_V,
    gltf_with_buffer_uri,
    l_prism,
    sparse_tetra_gltf,
    textured_glb,
)

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "60"))
SECONDS_PER_EXAMPLE = 10
LIMITS = ReadLimits(
    max_vertices=20_000, max_gltf_nodes=200, max_gltf_instances=200, max_inflated_bytes=4 << 20
)


def odd_polygons() -> tuple[np.ndarray, list[list[int]]]:
    """The L-shaped prism (concave hexagons, one wrong as a fan) with, beside it, a pentagram, a
    bow tie, a non-planar quad, corners in a line, and a polygon that visits a corner twice."""
    V, polygons = l_prism(1, 0)
    star = [[np.cos(a) + 5, np.sin(a), 0] for a in np.pi / 2 + 4 * np.pi / 5 * np.arange(5)]
    bow_tie = [[8, 0, 0], [10, 2, 0], [10, 0, 0], [8, 2, 0]]
    twisted = [[0, 4, 0], [1, 4, 0.5], [1.2, 5, 0], [0, 5, 0.4]]
    in_line = [[3, 4, 0], [4, 4, 0], [5, 4, 0], [6, 4, 0], [7, 4, 0]]
    square = [[8, 4, 0], [9, 4, 0], [9, 5, 0], [8, 5, 0]]
    others = np.array(star + bow_tie + twisted + in_line + square, float)
    n = len(V)
    polygons += [[n + i for i in range(5)], [n + 5, n + 6, n + 7, n + 8], [n + 9, n + 10, n + 11, n + 12]]
    polygons += [[n + 13 + i for i in range(5)], [n + 18, n + 19, n + 20, n + 18, n + 21]]
    return np.vstack([V, others]), polygons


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
    odd = odd_polygons()
    return {
        "obj-polygons": polygon_file("obj", *odd),
        "off-polygons": polygon_file("off", *odd),
        "ply-polygons": polygon_file("ply", *odd),
        "ply-polygons-binary": polygon_file("ply", *odd, binary=True),
        "obj": polygon_file("obj", V, mixed),
        "off": polygon_file("off", V, mixed),
        "ply-ascii": polygon_file("ply", V, mixed),
        "ply-binary": polygon_file("ply", V, mixed, binary=True),
        "ply-strips": strips_ply(CUBE_V, CUBE_STRIPS, binary=True),
        "stl-binary": sphere.export(file_type="stl"),
        "stl-ascii": sphere.export(file_type="stl_ascii").encode(),
        "glb": scene.export(file_type="glb"),
        "glb-sparse": sparse_tetra_gltf(),
        "gltf-sparse": sparse_tetra_gltf(binary=False),
        "glb-textured": textured_glb(),
        "gltf": json.dumps(doc).encode(),
        "zip": zipped.getvalue(),
    }


SEEDS = _seeds()
FORMAT = {
    "glb-sparse": "glb",
    "gltf-sparse": "gltf",
    "glb-textured": "glb",
    "obj-polygons": "obj",
    "off-polygons": "off",
    "ply-polygons": "ply",
    "ply-polygons-binary": "ply",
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


def check_read(data: bytes, fmt: str | None, seconds: float = SECONDS_PER_EXAMPLE) -> None:
    """Either a mesh that keeps the intake's invariants, or a MeshError with a message."""
    with time_limit(seconds):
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
@given(data=st.binary(max_size=4096), fmt=st.sampled_from([None, *ss.READERS]))
def test_random_bytes_are_refused_or_read(data, fmt):
    check_read(data, fmt)


ZIP = SEEDS["zip"]
ZIP_DIRECTORY = struct.unpack_from("<I", ZIP, ZIP.rfind(b"PK\x05\x06") + 16)[0]
"""Where the zip seed's central directory starts: its two records, then its end record."""

directory_edit = st.one_of(
    mutation,
    # a field of the end record (its counts at 8 and 10, the directory's size at 12, its offset at
    # 16) or of the first central record (lengths at 28 to 32, sizes at 20 and 24, offset at 42)
    st.tuples(
        st.sampled_from(["end", "record"]),
        st.sampled_from([8, 10, 12, 16, 20, 24, 28, 30, 32, 42]),
        st.sampled_from([0, 1, 2, 3, 1000, 1001, 0xFFFF, 0xFFFFFFFF, 1 << 24]),
    ),
    # the records repeated (the end record's size kept, or made to hold them all)
    st.tuples(st.just("records"), st.booleans(), st.integers(1, 3000)),
)


def edit_directory(tail: bytes, steps) -> bytes:
    """The zip seed's directory and end record ``tail`` with ``steps`` done to them."""
    for step in steps:
        end = tail.rfind(b"PK\x05\x06")
        if step[0] in ("end", "record"):
            at = (end if step[0] == "end" else 0) + step[1]
            width = 4 if step[1] in (12, 16, 20, 24, 42) else 2
            if end >= 0 and at + width <= len(tail):
                value = step[2] & ((1 << (8 * width)) - 1)
                tail = tail[:at] + value.to_bytes(width, "little") + tail[at + width :]
        elif step[0] == "records":
            if end >= 0 and end + 22 <= len(tail):
                record = bytearray(tail[end:])
                directory = tail[:end] * min(step[2], (1 << 20) // max(end, 1))  # (at most 1 MB)
                if step[1]:
                    struct.pack_into("<I", record, 12, len(directory) & 0xFFFFFFFF)
                tail = directory + bytes(record)
        else:
            tail = mutate(tail, [step])
    return tail


@settings(max_examples=EXAMPLES, deadline=None, database=None)
@given(steps=st.lists(directory_edit, min_size=1, max_size=4), named=st.booleans())
def test_mutated_zip_directories_read_or_are_refused(steps, named):
    """Mutated end records and central directories (counts, sizes, offsets, the records repeated
    past the limit): read or refused with a MeshError, each in a second."""
    data = ZIP[:ZIP_DIRECTORY] + edit_directory(ZIP[ZIP_DIRECTORY:], steps)
    check_read(data, "zip" if named else None, seconds=1)


coordinate = st.one_of(
    st.integers(-3, 3).map(float),  # a small grid: corners in a line, repeated, polygons planar
    st.floats(-1e3, 1e3, allow_nan=False, width=32),
)
polygon_files = st.integers(4, 30).flatmap(
    lambda n: st.tuples(
        st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=n, max_size=n),
        st.lists(st.lists(st.integers(0, n - 1), min_size=3, max_size=12), min_size=1, max_size=12),
    )
)


@settings(max_examples=EXAMPLES, deadline=None, database=None)
@given(mesh=polygon_files, fmt=st.sampled_from(["obj", "off", "ply", "ply-binary"]))
def test_random_polygons_are_cut_into_their_own_corners(mesh, fmt):
    """Polygons of any shape (concave, non-planar, crossing themselves, repeating a corner, of
    corners in a line or at one point): each becomes ``k - 2`` triangles of its own corners, all
    of them used; the file reads or is refused with a MeshError."""
    points, polygons = mesh
    V = np.array(points, float)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (no NumPy warning either: they are silenced where expected)
        F, counts = triangulate(Ragged.of(polygons), V)
    assert F.shape == (sum(len(p) - 2 for p in polygons), 3)
    row = 0
    for p in polygons:
        mine = F[row : row + len(p) - 2]
        assert set(mine.ravel().tolist()) == set(p), (p, mine)
        row += len(p) - 2
    cut = counts["polygons_split_as_concave"] + counts["polygons_split_as_non_planar"]
    fanned = counts["polygons_fanned_as_degenerate"] + counts["polygons_fanned_as_too_large"]
    assert cut + fanned <= counts["polygons_triangulated"] and counts["polygons_fanned_as_too_large"] == 0
    assert counts["polygons_triangulated"] == sum(len(p) > 3 for p in polygons)
    name, binary = fmt.split("-")[0], fmt.endswith("binary")
    check_read(polygon_file(name, V, polygons, binary), name)


@settings(max_examples=EXAMPLES, deadline=None, database=None)
@given(
    radii=st.lists(st.floats(0.05, 1.0), min_size=4, max_size=40),
    start=st.integers(0, 39),
    rotation=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1),
    offset=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
)
def test_random_simple_polygons_keep_their_area(radii, start, rotation, offset):
    """A polygon star-shaped about its centre (simple, mostly concave), turned and moved in space,
    from any corner: its triangles cover its area once, all facing its way."""
    k = len(radii)
    angles = 2 * np.pi * np.arange(k) / k
    flat = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    area = 0.5 * np.sum(flat[:, 0] * np.roll(flat[:, 1], -1) - flat[:, 1] * np.roll(flat[:, 0], -1))
    w, x, y, z = np.asarray(rotation) / np.linalg.norm(rotation)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    V = np.c_[flat, np.zeros(k)] @ R.T + offset
    polygon = np.roll(np.arange(k), -(start % k))
    F, counts = triangulate(polygon[None], V)
    assert counts["polygons_split_as_non_planar"] == counts["polygons_fanned_as_degenerate"] == 0
    normals = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert np.all(normals @ R[:, 2] >= -1e-9)
    assert 0.5 * np.linalg.norm(normals, axis=1).sum() == pytest.approx(area, rel=1e-9)
    assert set(F.ravel().tolist()) == set(range(k))


def test_the_seeds_are_read():
    for name, data in SEEDS.items():
        assert ss.load_mesh(data, FORMAT.get(name, name), limits=LIMITS).faces.size, name
