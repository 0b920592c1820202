"""The readers' table: every format triangulates alike (against trimesh.load on generated files of
every kind), reads nothing outside what it was given, and refuses past its limits before it expands."""

from __future__ import annotations

import base64
import io
import json
import os
import struct
import time
import tracemalloc
import warnings
import zipfile
import zlib

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.formats import READERS
from shapespectra.intake import ReadLimits, read_raw, triangle_areas, triangulate
from shapespectra.intake.polygons import Ragged, strip_triangles
from shapespectra.testing import polygon_file, strips_ply
from tests.samples import (
    CUBE_QUADS,
    CUBE_STRIPS,
    CUBE_V,
    glb_container,
    gltf_with_buffer_uri,
    l_prism,
    sparse_tetra_gltf,
    textured_glb,
)


def trimesh_reference(data: bytes, fmt: str) -> trimesh.Trimesh:
    """What trimesh.load makes of a file (its own triangulation), for comparison."""
    return trimesh.load(io.BytesIO(data), file_type=fmt, process=False, force="mesh")


def signed_volume(mesh: ss.Mesh) -> float:
    V, F = mesh.vertices, mesh.faces
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


CUBE_FILES = [
    ("obj", False),
    ("off", False),
    ("ply", False),
    ("ply", True),
]


@pytest.mark.parametrize("fmt, binary", CUBE_FILES, ids=["obj", "off", "ply-ascii", "ply-binary"])
def test_an_all_quad_cube_is_twelve_triangles_of_area_six(fmt, binary):
    data = polygon_file(fmt, CUBE_V, CUBE_QUADS.tolist(), binary)
    mesh = ss.load_mesh(data, fmt)
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0, rel=1e-12)
    assert mesh.components == 1 and signed_volume(mesh) == pytest.approx(1.0, rel=1e-12)
    assert mesh.report["polygons_triangulated"] == 6
    reference = trimesh_reference(data, fmt)
    assert len(reference.faces) == 12 and reference.area == pytest.approx(mesh.area, rel=1e-12)


def test_a_single_quad_and_an_ngon_are_fans():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1.0]], float)
    for fmt in ("obj", "off", "ply"):
        raw = read_raw(polygon_file(fmt, square, [[0, 1, 2, 3]]), fmt)
        faces, counts = triangulate(raw.faces, raw.vertices)
        assert faces.tolist() == [[0, 1, 2], [0, 2, 3]] and counts["polygons_triangulated"] == 1, fmt
    # a pentagon pyramid's base as one n-gon, its sides as triangles: 3 + 5 triangles
    angles = np.linspace(0, 2 * np.pi, 6)[:-1]
    pyramid = np.vstack([np.c_[np.cos(angles), np.sin(angles), np.zeros(5)], [[0, 0, 1]]])
    polygons = [[4, 3, 2, 1, 0]] + [[i, (i + 1) % 5, 5] for i in range(5)]
    base = 5 / 2 * np.sin(2 * np.pi / 5)
    for fmt in ("obj", "off", "ply"):
        mesh = ss.load_mesh(polygon_file(fmt, pyramid, polygons), fmt)
        sides = trimesh.Trimesh(pyramid, [p for p in polygons[1:]]).area
        assert mesh.faces.shape == (8, 3) and mesh.area == pytest.approx(base + sides, rel=1e-6), fmt
        assert signed_volume(mesh) > 0


def random_polygon_mesh(seed: int) -> tuple[np.ndarray, list[list[int]]]:
    """An icosphere with random pairs of neighbouring triangles merged into quads and some
    triangle fans into pentagons and hexagons: polygons of mixed sizes, in random order."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=2)
    F = np.asarray(sphere.faces)
    used = np.zeros(len(F), bool)
    polygons = []
    for (f, g), edge in zip(sphere.face_adjacency, sphere.face_adjacency_edges, strict=True):
        if used[f] or used[g] or rng.random() < 0.4:
            continue
        a = [v for v in F[f] if v not in edge][0]
        b = [v for v in F[g] if v not in edge][0]
        i = list(F[f]).index(a)
        p, q = F[f][(i + 1) % 3], F[f][(i + 2) % 3]  # f runs a -> p -> q, g runs q -> p -> b
        polygons.append([int(a), int(p), int(b), int(q)])
        used[[f, g]] = True
    polygons += [list(map(int, F[k])) for k in np.flatnonzero(~used)]
    rng.shuffle(polygons)
    return np.asarray(sphere.vertices), polygons


def sphere_triangles(polygons: list[list[int]]) -> list[list[int]]:
    """The icosphere's own triangles of :func:`random_polygon_mesh`'s polygons, in their order:
    each quad ``a -> p -> b -> q`` is the two triangles it was made of, on its diagonal ``p``-``q``."""
    out = []
    for poly in polygons:
        out += [poly] if len(poly) == 3 else [[poly[0], poly[1], poly[3]], [poly[1], poly[2], poly[3]]]
    return out


@pytest.mark.parametrize("seed", range(3))
def test_mixed_polygons_read_as_the_icosphere_they_were_made_of(seed):
    """Each quad is two neighbouring triangles of an icosphere, so not planar: it is cut along the
    diagonal whose two triangles' normals agree best, here always the icosphere's own edge, in
    every format; the fan from its first corner (trimesh.load's) cut them across it."""
    V, polygons = random_polygon_mesh(seed)
    assert {len(p) for p in polygons} == {3, 4}
    quads = sum(len(p) == 4 for p in polygons)
    areas = {}
    for fmt, binary in CUBE_FILES:
        data = polygon_file(fmt, V, polygons, binary)
        mesh = ss.load_mesh(data, fmt)
        areas[fmt, binary] = mesh.area
        expected = ss.load_mesh(polygon_file(fmt, V, sphere_triangles(polygons), binary), fmt)
        assert same_shape(mesh, expected) and mesh.area == pytest.approx(expected.area, rel=1e-12), fmt
        assert mesh.report["polygons_split_as_non_planar"] == mesh.report["polygons_triangulated"] == quads
        assert mesh.report["polygons_split_as_concave"] == mesh.report["polygons_fanned_as_degenerate"] == 0
        assert len(mesh.faces) == sum(len(p) - 2 for p in polygons), fmt
        assert mesh.components == 1 and signed_volume(mesh) > 0
    assert np.ptp(list(areas.values())) < 1e-6 * max(areas.values())
    sphere = trimesh_reference(polygon_file("obj", V, sphere_triangles(polygons)), "obj")
    fanned = trimesh_reference(polygon_file("obj", V, polygons), "obj")
    assert sphere.area == pytest.approx(areas["obj", False], rel=1e-12)
    assert fanned.area > 1.005 * sphere.area  # (the other diagonal of every quad: 0.7% more)


def test_obj_corners_with_uvs_normals_and_negative_indices():
    lines = [f"v {x} {y} {z}" for x, y, z in CUBE_V] + ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    lines += ["vn 0 0 -1", "vn 0 0 1", "vn 0 -1 0", "vn 1 0 0", "vn 0 1 0", "vn -1 0 0"]
    for n, quad in enumerate(CUBE_QUADS):
        # v/vt/vn corners, each face written with negative (relative) indices for half of them
        corners = [
            f"{v - 8}/{t - 4}/{n - 6}" if n % 2 else f"{v + 1}/{t + 1}/{n + 1}"
            for t, v in zip(range(4), quad, strict=True)
        ]
        lines.append("f " + " ".join(corners))
    data = ("\n".join(lines) + "\n").encode()
    mesh = ss.load_mesh(data, "obj")
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0) and len(mesh.vertices) == 8
    # a corner's vt and vn do not split its vertex: nothing to merge
    assert mesh.report.get("merged_vertices", 0) == 0 and signed_volume(mesh) == pytest.approx(1.0)
    reference = trimesh_reference(data, "obj")
    assert len(reference.faces) == 12 and reference.area == pytest.approx(6.0)


@pytest.mark.parametrize("binary", [False, True])
def test_ply_triangle_strips_with_restarts(binary):
    mesh = ss.load_mesh(strips_ply(CUBE_V, CUBE_STRIPS, binary), "ply")
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0, rel=1e-12)
    assert mesh.components == 1 and mesh.report["faces_reoriented"] == 0
    assert signed_volume(mesh) == pytest.approx(1.0, rel=1e-12)


def test_strips_and_fans_by_hand():
    # a strip turns every second triangle to keep its winding; -1 restarts it
    assert strip_triangles(np.array([0, 1, 2, 3, -1, 4, 5, 6])).tolist() == [[0, 1, 2], [2, 1, 3], [4, 5, 6]]
    assert strip_triangles(np.array([0, 1])).shape == (0, 3)
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    V = np.vstack([square, square[:1], square + [0, 0, 1]])
    faces, counts = triangulate(Ragged(np.array([0, 1, 2, 3, 4, 5, 6, 7, 8]), np.array([3, 2, 4])), V)
    assert faces.tolist() == [[0, 1, 2], [5, 6, 7], [5, 7, 8]]
    assert counts == {
        "polygons_triangulated": 1,
        "short_faces_removed": 1,
        "polygons_split_as_concave": 0,
        "polygons_split_as_non_planar": 0,
        "polygons_fanned_as_degenerate": 0,
        "polygons_fanned_as_too_large": 0,
    }


# -- polygons cut by their shape ---------------------------------------------------------------


def fan(polygon: list[int]) -> list[list[int]]:
    """The fan of a polygon from its first corner (what every polygon was cut to before)."""
    return [[polygon[0], polygon[j], polygon[j + 1]] for j in range(1, len(polygon) - 1)]


def triangle_set(F: np.ndarray) -> list[tuple[int, ...]]:
    """Triangles as a sorted list, each from its lowest corner (its winding kept)."""
    F = np.take_along_axis(F, (np.argmin(F, axis=1)[:, None] + np.arange(3)) % 3, axis=1)
    return sorted(map(tuple, F.tolist()))


def polygon_counts(report: dict) -> tuple[int, int, int]:
    return tuple(
        report[name]
        for name in (
            "polygons_split_as_concave",
            "polygons_split_as_non_planar",
            "polygons_fanned_as_degenerate",
        )
    )


@pytest.mark.parametrize("fmt, binary", CUBE_FILES, ids=["obj", "off", "ply-ascii", "ply-binary"])
@pytest.mark.parametrize("starts, wrong_fans", [((0, 0), 1), ((1, 0), 2), ((3, 2), 0)])
def test_an_l_shaped_prism_has_its_area_in_every_format(fmt, binary, starts, wrong_fans):
    """Its L faces as hexagons: their fans from some corners cover 4, not 3 (the prism read 15 or 16)."""
    V, polygons = l_prism(*starts)
    data = polygon_file(fmt, V, polygons, binary)
    mesh = ss.load_mesh(data, fmt)
    assert mesh.area == pytest.approx(14.0, abs=1e-12) and signed_volume(mesh) == pytest.approx(
        3.0, abs=1e-12
    )
    assert mesh.components == 1 and mesh.faces.shape == (20, 3) and mesh.report["faces_reoriented"] == 0
    assert mesh.report["polygons_triangulated"] == 8
    assert polygon_counts(mesh.report) == (wrong_fans, 0, 0)
    assert mesh.cleaned.get("polygons_split_as_concave", 0) == wrong_fans  # (what the service shows)
    fanned = trimesh.Trimesh(V, [t for p in polygons for t in fan(p)], process=False)
    assert fanned.area == pytest.approx(14.0 + wrong_fans, abs=1e-12)


def test_an_l_shaped_prism_has_its_area_from_every_corner():
    for top in range(6):
        for bottom in range(6):
            mesh = ss.load_mesh(polygon_file("obj", *l_prism(top, bottom)), "obj")
            assert mesh.area == pytest.approx(14.0, abs=1e-12), (top, bottom)
            assert signed_volume(mesh) == pytest.approx(3.0, abs=1e-12), (top, bottom)


NON_PLANAR_QUADS = {
    "twisted": np.array([[0, 0, 0], [1, 0, 0.3], [1.2, 1, 0], [0, 1, 0.5]], float),
    "saddle": np.array([[0, 0, 0], [1, 0, 1], [1, 1, 0], [0, 1, 1]], float),  # both diagonals alike
}


@pytest.mark.parametrize("name", list(NON_PLANAR_QUADS))
def test_a_non_planar_quad_is_cut_alike_whichever_corner_comes_first(name):
    V = NON_PLANAR_QUADS[name]
    cuts, areas, fans = [], [], []
    for shift in range(4):
        quad = np.roll(np.arange(4), -shift)
        F, counts = triangulate(quad[None], V)
        assert polygon_counts(counts) == (0, 1, 0)
        cuts.append(triangle_set(F))
        areas.append(ss.load_mesh(polygon_file("obj", V, [quad.tolist()]), "obj").area)
        fans.append(
            (tuple(triangle_set(np.array(fan(quad.tolist())))), trimesh.Trimesh(V, fan(quad.tolist())).area)
        )
    assert cuts[1:] == cuts[:-1] and np.ptp(areas) <= 1e-15 * areas[0]
    # (the fan from the first corner took one diagonal or the other by the corner: of the twisted
    # quad, two areas)
    assert len({cut for cut, _ in fans}) == 2
    spread = np.ptp([area for _, area in fans])
    assert spread > 0.01 * areas[0] if name == "twisted" else spread < 1e-12  # (the saddle's are alike)
    # the cut of the better diagonal: that of the triangles whose normals agree best
    best = []
    for tris in ([[0, 1, 2], [0, 2, 3]], [[0, 1, 3], [1, 2, 3]]):
        n = [np.cross(V[b] - V[a], V[c] - V[a]) for a, b, c in tris]
        best.append((np.dot(*n) / np.linalg.norm(n[0]) / np.linalg.norm(n[1]), tris))
    if name == "twisted":
        assert cuts[0] == triangle_set(np.array(max(best)[1]))
    else:  # a tie, broken by the diagonals' lengths (alike), then by the lowest vertex: 0-2
        assert best[0][0] == pytest.approx(best[1][0]) and cuts[0] == triangle_set(np.array(best[0][1]))


def bent_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A grid of ``n`` x ``n`` quads bent round a cylinder: every quad planar and convex."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    V = np.c_[np.sin(2 * x.ravel()), y.ravel(), np.cos(2 * x.ravel())]
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None]).ravel()
    return V, np.stack([i, i + 1, i + n + 2, i + n + 1], axis=1)


def test_convex_planar_quads_are_their_fans_as_before():
    """The fast path: a cube's quads and 100,489 quads of a bent grid (in float32, as a binary PLY
    holds them) are the fans from their first corners, none cut otherwise."""
    F, counts = triangulate(CUBE_QUADS, CUBE_V)
    assert F.tolist() == [t for quad in CUBE_QUADS.tolist() for t in fan(quad)]
    assert counts["polygons_triangulated"] == 6 and polygon_counts(counts) == (0, 0, 0)
    V, quads = bent_grid(317)
    mesh = ss.load_mesh(polygon_file("ply", V, quads.tolist(), binary=True), "ply")
    assert mesh.report["polygons_triangulated"] == len(quads) == 100_489
    assert polygon_counts(mesh.report) == (0, 0, 0) and mesh.cleaned == {}
    np.testing.assert_array_equal(
        mesh.faces, np.stack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], 1).reshape(-1, 3)
    )
    F, counts = triangulate(Ragged(quads.ravel(), np.full(len(quads), 4)), V.astype(np.float32))
    assert polygon_counts(counts) == (0, 0, 0) and np.array_equal(F, mesh.faces)


def test_degenerate_and_self_crossing_polygons_stay_their_fans_and_say_so():
    V = np.array(
        [
            [0, 0, 0], [2, 2, 0], [2, 0, 0], [0, 2, 0],  # a bow tie
            *[[np.cos(a), np.sin(a), 0] for a in np.pi / 2 + 4 * np.pi / 5 * np.arange(5)],  # a pentagram
            [0, 0, 1], [1, 0, 1], [2, 0, 1], [3, 0, 1], [4, 0, 1],  # corners in a line
            [np.nan, 0, 0],
        ],
        float,
    )  # fmt: skip
    polygons = [[0, 1, 2, 3], [4, 5, 6, 7, 8], [9, 10, 11, 12, 13], [0, 2, 1, 14], [4, 5, 6, 7, 14]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (no NumPy warning of the NaN either)
        F, counts = triangulate(Ragged.of(polygons), V)
    assert F.tolist() == [t for p in polygons for t in fan(p)]
    assert counts["polygons_triangulated"] == 5 and polygon_counts(counts) == (0, 0, 5)
    # in a file: the pentagram on top of a tetrahedron is read, and the report says so
    tetra = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    data = polygon_file(
        "off", np.vstack([tetra, V[4:9] + 3]), [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2], [4, 5, 6, 7, 8]]
    )
    mesh = ss.load_mesh(data, "off")
    assert polygon_counts(mesh.report) == (0, 0, 1) and mesh.cleaned["polygons_fanned_as_degenerate"] == 1


def test_corners_ear_clipping_leaves_out_are_cut_back_in():
    """mapbox_earcut drops a corner repeated at its neighbour's position: it is put back, so the
    polygon's every corner is in its triangles (else the neighbour sharing it would tear open)."""
    import mapbox_earcut

    # the L from corner 1 (a wrong fan), with a corner on its first edge and its corner 2 twice
    L = np.array([[2, 0], [2, 1], [2, 1], [1, 1], [1, 2], [0, 2], [0, 0], [1, 0]], float)
    V = np.c_[L, np.zeros(len(L))]
    dropped = mapbox_earcut.triangulate_float64(L, np.array([len(L)], np.uint32))
    assert len(dropped) < 3 * (len(L) - 2)  # (the library's own answer leaves a corner out)
    F, counts = triangulate(Ragged(np.arange(len(L)), np.array([len(L)])), V)
    assert F.shape == (len(L) - 2, 3) and set(F.ravel().tolist()) == set(range(len(L)))
    assert polygon_counts(counts) == (1, 0, 0)
    assert triangle_areas(V, F).sum() == pytest.approx(3.0, abs=1e-12)
    signed = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2]
    assert np.all(signed >= 0)  # the polygon's winding


def star(corners: int, centre=(0.0, 0.0)) -> np.ndarray:
    """A star of ``corners`` (even) alternately 1 and 0.5 from ``centre``, in z = 0: simple, concave."""
    angles = 2 * np.pi * np.arange(corners) / corners
    radii = np.where(np.arange(corners) % 2, 0.5, 1.0)
    return np.c_[centre[0] + radii * np.cos(angles), centre[1] + radii * np.sin(angles), np.zeros(corners)]


def test_ear_clipping_stops_past_its_budget_and_says_so():
    """Ear clipping costs up to the square of a polygon's corners: two stars of 8,000 (6.4e7 each)
    come to more than EAR_CLIP_WORK (1e8), so the second stays a fan; the L after it is still cut."""
    from shapespectra.intake.polygons import EAR_CLIP_WORK

    assert 8000**2 < EAR_CLIP_WORK < 2 * 8000**2
    L = np.c_[[[2, 0], [2, 1], [1, 1], [1, 2], [0, 2], [0, 0]], np.zeros(6)] + [5, 5, 0]
    V = np.vstack([star(8000), star(8000, (3, 0)), L])
    polygons = Ragged(np.arange(len(V)), np.array([8000, 8000, 6]))
    F, counts = triangulate(polygons, V)
    assert counts["polygons_split_as_concave"] == 2 and counts["polygons_fanned_as_too_large"] == 1
    areas = triangle_areas(V, F)
    shoelace = 0.5 * np.abs(np.cross(star(8000), np.roll(star(8000), -1, axis=0))[:, 2].sum())
    assert areas[:7998].sum() == pytest.approx(shoelace, rel=1e-9)  # the first cut right
    assert areas[7998:15996].sum() > 1.5 * shoelace  # the second's fan, from a tip: wrong, as before
    assert areas[15996:].sum() == pytest.approx(3.0, abs=1e-12)
    np.testing.assert_array_equal(F[7998:15996], np.array(fan(list(range(8000, 16000)))))
    # one polygon of more corners than the whole budget allows
    F, counts = triangulate(Ragged(np.arange(10_002), np.array([10_002])), star(10_002))
    assert counts["polygons_fanned_as_too_large"] == 1 and counts["polygons_split_as_concave"] == 0


def test_a_ply_element_of_more_records_than_its_file_holds_is_refused_before_its_tables():
    """An element of a name the limits do not count ("fAce", as the fuzzing harness mutated it)
    declaring 2^32 - 1 records of lists: its tables (16 bytes a record, 64 GiB) were made first."""
    data = polygon_file("ply", CUBE_V, CUBE_QUADS.tolist() + [[0, 1, 2]], binary=True)
    data = data.replace(b"element face 7", b"element fAce 4294967295")
    tracemalloc.start()
    started = time.perf_counter()
    with pytest.raises(ss.MeshError, match="truncated: it ends inside its 4,294,967,295 fAce records"):
        ss.load_mesh(data, "ply")
    seconds, peak = time.perf_counter() - started, tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 10e6 and seconds < 1, (peak, seconds)


def test_every_format_is_in_the_readers_table():
    assert list(READERS) == [name for name, f in ss.FORMATS.items() if f.reader is not None]
    built_in = ["glb", "gltf", "obj", "ply", "stl", "off", "zip"]
    assert [name for name in READERS if name in built_in] == built_in  # (and any format added after)
    for name, reader in READERS.items():
        assert reader.name == name and reader.description


# -- nothing outside the upload ----------------------------------------------------------------


def planted(tmp_path, name="secret.bin") -> bytes:
    """A file of 36 bytes that, read as vertices, would be a triangle: what must never come back."""
    secret = np.array([[7, 7, 7], [8, 7, 7], [7, 8, 7]], "<f4").tobytes()
    (tmp_path / name).write_bytes(secret)
    return secret


def triangle_gltf(uri: str) -> bytes:
    """A glTF of one triangle whose 36 bytes of positions are in the buffer ``uri``."""
    doc = json.loads(gltf_with_buffer_uri(uri))
    doc["buffers"][0]["byteLength"] = doc["bufferViews"][0]["byteLength"] = 36
    doc["accessors"][0]["count"] = 3
    return json.dumps(doc).encode()


def test_bytes_and_streams_never_read_a_file_beside_them(tmp_path, monkeypatch):
    planted(tmp_path)
    monkeypatch.chdir(tmp_path)  # a relative name would find it in the working folder, or the temp folder
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    gltf = triangle_gltf("secret.bin")
    with pytest.raises(ss.MeshError, match="external resource 'secret.bin'"):
        ss.load_mesh(gltf, "gltf")
    with open(tmp_path / "upload.gltf", "wb") as f:  # a file object, as the service's readers get
        f.write(gltf)
    with (
        open(tmp_path / "upload.gltf", "rb") as stream,
        pytest.raises(ss.MeshError, match="external resource"),
    ):
        ss.load_mesh(stream, "gltf")
    doc = json.loads(gltf)
    doc["buffers"][0].pop("uri")
    glb = glb_container({**doc, "buffers": [{"uri": "secret.bin", "byteLength": 36}]}, b"")
    with pytest.raises(ss.MeshError, match="external resource"):
        ss.load_mesh(glb, "glb")


def test_a_path_reads_the_files_of_its_own_folder_only(tmp_path):
    secret = planted(tmp_path)
    (tmp_path / "scene.gltf").write_bytes(triangle_gltf("secret.bin"))
    raw = read_raw(tmp_path / "scene.gltf")  # the library's own use: a glTF and its .bin beside it
    np.testing.assert_array_equal(raw.vertices, np.frombuffer(secret, "<f4").reshape(-1, 3))
    outside = tmp_path / "outside"
    outside.mkdir()
    planted(outside, "elsewhere.bin")
    inner = tmp_path / "inner"
    inner.mkdir()
    os.symlink(outside / "elsewhere.bin", inner / "link.bin")
    for uri, folder in (("link.bin", inner), ("../secret.bin", inner), ("%2e%2e/secret.bin", inner)):
        (folder / "scene.gltf").write_bytes(triangle_gltf(uri))
        with pytest.raises(ss.MeshError, match="external resource"):
            read_raw(folder / "scene.gltf")


# -- limits checked before anything is expanded ------------------------------------------------


def node_bomb(nodes: int, vertices_per_mesh: int = 4) -> bytes:
    """A glTF placing one small mesh at ``nodes`` nodes (a few MB of JSON)."""
    doc = json.loads(gltf_with_buffer_uri("data:application/octet-stream;base64,"))
    doc["accessors"][0]["count"] = vertices_per_mesh
    doc["nodes"] = [{"mesh": 0, "translation": [i, 0, 0]} for i in range(nodes)]
    doc["scenes"] = [{"nodes": list(range(nodes))}]
    return json.dumps(doc).encode()


def test_a_node_bomb_is_refused_before_it_is_expanded():
    started = time.perf_counter()
    with pytest.raises(
        ss.MeshError, match=r"100,000 nodes, more than this reader's limit of 10,000 \(MAX_GLTF_NODES\)"
    ):
        ss.load_mesh(node_bomb(100_000), "gltf")
    assert time.perf_counter() - started < 5
    limits = ReadLimits(max_vertices=1000, max_gltf_nodes=10**6, max_gltf_instances=10**6)
    with pytest.raises(ss.MeshError, match="places 20,000 vertices, more than 6 x the limit of 1,000"):
        ss.load_mesh(node_bomb(5000), "gltf", limits=limits)
    with pytest.raises(ss.MeshError, match="MAX_GLTF_INSTANCES"):
        ss.load_mesh(node_bomb(5000), "gltf", limits=ReadLimits(max_gltf_instances=4999))


@pytest.mark.parametrize(
    "nodes, message",
    [
        ([{"children": [1]}, {"children": [0], "mesh": 0}], "cycle"),
        ([{"children": [2]}, {"children": [2]}, {"mesh": 0}], "two parents"),
        ([{"children": [0]}], "no other node"),
        ([{"children": [i + 1]} for i in range(300)] + [{"mesh": 0}], "more than 256 levels deep"),
    ],
    ids=["cycle", "two-parents", "own-child", "deep"],
)
def test_a_node_hierarchy_that_is_no_forest_is_refused(nodes, message):
    doc = json.loads(gltf_with_buffer_uri("data:application/octet-stream;base64,"))
    doc["nodes"] = nodes
    doc.pop("scenes"), doc.pop("scene")
    with pytest.raises(ss.MeshError, match=message):
        ss.load_mesh(json.dumps(doc).encode(), "gltf")


def png_header(width: int, height: int) -> bytes:
    """A PNG that declares ``width`` x ``height`` pixels and holds almost none of them."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + chunk(b"IEND", b"")
    )


def zipped(members: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return out.getvalue()


def test_zips_are_read_through_their_members_only(tmp_path, monkeypatch):
    planted(tmp_path)
    monkeypatch.chdir(tmp_path)
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    mesh = ss.load_mesh(zipped({"model/cube.obj": cube, "model/cube.mtl": b"newmtl a\n"}))
    assert mesh.report["format"] == "zip" and mesh.report["zip_member"] == {
        "name": "model/cube.obj",
        "format": "obj",
    }
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0)
    # a zipped glTF finds its buffer among the members, relative to its own folder, and nowhere else
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    indices = np.array([0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2], "<u4").tobytes()
    doc = json.loads(gltf_with_buffer_uri("buffers/tetra.bin"))
    doc["buffers"][0]["byteLength"] = 96
    doc["bufferViews"].append({"buffer": 0, "byteOffset": 48, "byteLength": 48})
    doc["accessors"].append({"bufferView": 1, "componentType": 5125, "count": 12, "type": "SCALAR"})
    doc["meshes"][0]["primitives"][0]["indices"] = 1
    scene = json.dumps(doc).encode()
    tetra = ss.load_mesh(zipped({"scene/tetra.gltf": scene, "scene/buffers/tetra.bin": positions + indices}))
    assert tetra.faces.shape == (4, 3) and tetra.up_axis == "y"
    with pytest.raises(ss.MeshError, match="which is not in the zip"):
        ss.load_mesh(
            zipped(
                {
                    "tetra.gltf": json.dumps(
                        {**doc, "buffers": [{"uri": "secret.bin", "byteLength": 48}]}
                    ).encode()
                }
            )
        )


def test_a_zip_is_checked_before_it_is_unpacked():
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    bomb = zipped({"cube.obj": cube, "texture.raw": b"\0" * (64 << 20)})  # 64 MB of zeros in 65 KB
    assert len(bomb) < 100_000
    started = time.perf_counter()
    with pytest.raises(ss.MeshError, match=r"unpack to 67,108,9\d\d bytes, more than the limit of 1,000,000"):
        ss.load_mesh(bomb, limits=ReadLimits(max_inflated_bytes=1_000_000))
    assert time.perf_counter() - started < 1  # nothing was inflated
    many = zipped({f"m{i}.txt": b"" for i in range(50)} | {"cube.obj": cube}, zipfile.ZIP_STORED)
    with pytest.raises(
        ss.MeshError, match=r"51 zip members, more than this reader's limit of 50 \(MAX_ZIP_MEMBERS\)"
    ):
        ss.load_mesh(many, limits=ReadLimits(max_zip_members=50))
    for members, message in (
        ({"a.obj": cube, "b.ply": cube}, "holds 2: a.obj, b.ply"),
        ({"x.txt": b""}, "holds 0"),
    ):
        with pytest.raises(ss.MeshError, match=message):
            ss.load_mesh(zipped(members))
    with pytest.raises(ss.MeshError, match=r"image tex.png declares 100,000 x 100,000 pixels"):
        ss.load_mesh(zipped({"cube.obj": cube, "tex.png": png_header(100_000, 100_000)}))
    assert ss.load_mesh(zipped({"cube.obj": cube, "tex.png": png_header(64, 64)})).faces.shape == (12, 3)


def test_a_zip_directory_of_more_records_than_its_end_record_declares_is_refused_before_it_is_parsed():
    """An end record declaring 2 members over a central directory of 300,000 records: zipfile
    parses every record, to the directory's size (5 to 10 s and 170 MB before this check)."""
    from tests.samples import lying_directory_zip

    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    members = {"cube.obj": cube, "cube.mtl": b"newmtl a\n"}
    bomb = lying_directory_zip(members, 300_000, declared=2)
    tracemalloc.start()
    started = time.perf_counter()
    with pytest.raises(
        ss.MeshError,
        match=r"declares 2 members in a central directory of 16,200,000 bytes, which holds 46 to 196,651",
    ):
        ss.load_mesh(bomb)
    seconds, peak = time.perf_counter() - started, tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert seconds < 0.5 and peak < 40e6, (seconds, peak)
    # a count the size allows (at the limit): the records are counted, to one past it
    started = time.perf_counter()
    with pytest.raises(ss.MeshError, match="declares 1,000 members, its central directory holds more"):
        ss.load_mesh(lying_directory_zip(members, 300_000, declared=1000))
    assert time.perf_counter() - started < 0.5
    with pytest.raises(ss.MeshError, match=r"65,535 zip members, more than this reader's limit of 1,000"):
        ss.load_mesh(lying_directory_zip(members, 300_000, declared=65_535))
    long_names = {"a" * 100 + ".obj": cube, "b" * 100 + ".mtl": b"newmtl a\n"}  # (records of 146 bytes)
    with pytest.raises(ss.MeshError, match="declares 3 members, its central directory holds 2;"):
        ss.load_mesh(lying_directory_zip(long_names, 2, declared=3))
    honest = lying_directory_zip(members, 2, declared=2)  # (the builder's zip as zipfile wrote it)
    assert ss.load_mesh(honest).faces.shape == (12, 3)


def test_zipfile_reads_no_more_of_a_directory_than_was_checked(monkeypatch):
    """Should a Python's zipfile find another directory than the one checked, its read of more
    than that is refused."""
    from shapespectra.formats import zip as zip_reader
    from tests.samples import lying_directory_zip

    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    bomb = lying_directory_zip({"cube.obj": cube}, 300_000, declared=2)
    monkeypatch.setattr(zip_reader, "check_directory", lambda source, limits: zip_reader.Directory(1, 0, 54))
    with pytest.raises(ss.MeshError, match="zipfile would read more of its central directory than"):
        ss.load_mesh(bomb)


def test_a_large_zipped_obj_is_read():
    """Past the service's 8 MB in-memory threshold, as its uploads are."""
    V, polygons = random_polygon_mesh(0)
    sphere = trimesh.creation.icosphere(subdivisions=6)
    big = ss.export_mesh(sphere.vertices, sphere.faces, "obj") + b"# padding\n" * 600_000
    data = zipped({"sphere.obj": big})
    assert len(big) > 8 << 20
    mesh = ss.load_mesh(data)
    assert mesh.faces.shape == sphere.faces.shape


def test_a_glb_image_past_the_pixel_limit_is_refused():
    doc = json.loads(gltf_with_buffer_uri("data:,"))
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    image = png_header(50_000, 50_000)
    doc["buffers"] = [{"byteLength": len(positions) + len(image)}]
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(positions), "byteLength": len(image)})
    doc["images"] = [{"bufferView": 1, "mimeType": "image/png"}]
    with pytest.raises(ss.MeshError, match="image 0 of the glTF declares 50,000 x 50,000 pixels"):
        ss.load_mesh(glb_container(doc, positions + image), "glb")


def broken_png(width: int, height: int) -> bytes:
    """A PNG whose IHDR declares ``width`` x ``height`` pixels, then a tEXt chunk whose checksum is
    wrong (Pillow refuses the whole file for it; a browser may skip the chunk and decode the rest)."""

    def chunk(kind: bytes, data: bytes, crc: int | None = None) -> bytes:
        crc = zlib.crc32(kind + data) if crc is None else crc
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"tEXt", b"Comment\0broken", crc=0xDEADBEEF)
        + chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + chunk(b"IEND", b"")
    )


def test_a_png_with_a_broken_ancillary_chunk_is_held_to_the_pixel_limit():
    """Its size is read from its IHDR, whatever Pillow makes of its other chunks (Pillow refused
    the file, so the check found no size and let it through)."""
    from PIL import PngImagePlugin

    bad = broken_png(100_000, 100_000)
    with pytest.raises(SyntaxError, match=r"broken PNG file \(bad header checksum in b'tEXt'\)"):
        PngImagePlugin.PngImageFile(io.BytesIO(bad))
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    with pytest.raises(ss.MeshError, match=r"image tex.png declares 100,000 x 100,000 pixels, more than"):
        ss.load_mesh(zipped({"cube.obj": cube, "tex.png": bad}))
    with pytest.raises(
        ss.MeshError, match=r"image 0 of the glTF declares 100,000 x 100,000 pixels, more than"
    ):
        ss.load_mesh(textured_glb(image=bad), "glb")
    # within the limit it is read (its pixels are the page's business)
    assert ss.load_mesh(textured_glb(image=broken_png(64, 64)), "glb").faces.shape == (320, 3)
    assert ss.load_mesh(zipped({"cube.obj": cube, "tex.png": broken_png(64, 64)})).faces.shape == (12, 3)


NOT_IMAGES = {
    "two bytes": (b"\x89P", r"b'\\x89P'"),  # (Pillow's test of a BMP's first 4 bytes raised struct.error)
    "a web page": (b"<html><body>Not Found</body></html>", r"b'<html><b'"),
    "empty": (b"", r"b''"),
}


@pytest.mark.parametrize("kind", list(NOT_IMAGES))
def test_a_texture_that_is_no_image_is_refused_by_its_name(kind):
    data, first = NOT_IMAGES[kind]
    accepted = (
        r"is not a PNG or JPEG \(or WebP, KTX2, AVIF, GIF, BMP, TGA, TIFF, or another format Pillow reads\)"
    )
    with pytest.raises(
        ss.MeshError, match=rf"the image 0 of the glTF {accepted}: its first bytes are {first}"
    ):
        ss.load_mesh(textured_glb(image=data), "glb")
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    with pytest.raises(
        ss.MeshError, match=rf"the image maps/wood.png {accepted}: its first bytes are {first}"
    ):
        ss.load_mesh(zipped({"cube.obj": cube, "maps/wood.png": data}))


def test_a_png_without_its_ihdr_and_a_named_image_are_refused_as_such():
    no_header = b"\x89PNG\r\n\x1a\n" + b"\xff" * 30
    with pytest.raises(
        ss.MeshError, match="image 0 of the glTF is not a readable PNG: its signature is not followed"
    ):
        ss.load_mesh(textured_glb(image=no_header), "glb")
    doc = json.loads(gltf_with_buffer_uri("data:,"))
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    image = b"GIF8" + b"\0" * 12  # (no GIF: its version is missing)
    doc["buffers"] = [{"byteLength": len(positions) + len(image)}]
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(positions), "byteLength": len(image)})
    doc["images"] = [  # a PNG first (a data: URI), then the broken one, by its name
        {"uri": "data:image/png;base64," + base64.b64encode(png_header(4, 4)).decode()},
        {"bufferView": 1, "mimeType": "image/png", "name": "wood"},
    ]
    with pytest.raises(ss.MeshError, match=r"the image 1 \('wood'\) of the glTF is not a PNG or JPEG"):
        ss.load_mesh(glb_container(doc, positions + image), "glb")


@pytest.mark.parametrize("fmt", ["JPEG", "WEBP", "GIF", "BMP", "TIFF"])
def test_textures_of_the_accepted_formats_are_read(fmt):
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(out, format=fmt)
    assert ss.load_mesh(textured_glb(image=out.getvalue()), "glb").faces.shape == (320, 3)


def test_a_zip_member_that_lies_about_its_size_is_unpacked_no_further():
    """A member declaring the cube's size and CRC whose deflate stream carries 1 GB more: zipfile's
    own read unpacks it all before it cuts (2 GB and seconds); the readers stop at the declared size."""
    from tests.samples import lying_zip

    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist()).replace(b"\nf ", b"\nvt 0 0\nf ", 1)
    bomb = lying_zip("cube.obj", cube, 1 << 30)
    assert len(bomb) < 2 << 20
    tracemalloc.start()
    started = time.perf_counter()
    mesh = ss.load_mesh(bomb)
    seconds, peak = time.perf_counter() - started, tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert mesh.faces.shape == (12, 3) and peak < 50e6 and seconds < 2, (peak, seconds)
    entry, plan, _ = ss.formats.examine(io.BytesIO(bomb), mesh.report, mesh.vertices, mesh.faces)
    assert entry["kept"]
    tracemalloc.start()
    writer = ss.formats.asset_from_plan(bomb, plan, mesh.faces)  # as the API makes it
    written = writer.write(mesh.vertices)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50e6, peak
    assert zipfile.ZipFile(io.BytesIO(written)).read("cube.obj").count(b"\nv ") == 7  # (and the first line)
    with pytest.raises(ss.MeshError, match="compressed with other than deflate"):
        ss.load_mesh(lying_zip("cube.obj", cube, 1 << 20, "bzip2"))


def test_copies_of_one_flat_face_cost_no_more_than_other_faces():
    """Was quadratic in the faces on one edge: 100,000 copies of a zero-area face (an 800 KB
    OBJ) held a reader past any deadline. A tetrahedron beside them is what is left."""
    head = (
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 0 5\nv 2 0 5\nv 1 0 5\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    started = time.perf_counter()
    mesh = ss.load_mesh(head + b"f 5 6 7\n" * 100_000, "obj")
    assert time.perf_counter() - started < 20
    assert (
        mesh.faces.shape == (4, 3)
        and mesh.report["degenerate_faces_removed"] + mesh.report["duplicate_faces_removed"] == 100_000
    )


def stride_bomb(view_bytes: int, accessors: int, stride: int = 1) -> bytes:
    """A GLB of a tetrahedron with ``accessors`` more MAT4 float accessors that no mesh uses, all
    on one view of ``view_bytes`` with a byte stride of ``stride``: each would decode to 64 bytes
    per byte of the view at a stride of one."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    indices = np.array([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3], "<u2").tobytes()
    binary = positions + indices + b"\0" * view_bytes
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 24},
            {"buffer": 0, "byteOffset": 72, "byteLength": view_bytes, "byteStride": stride},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 1],
            },
            {"bufferView": 1, "componentType": 5123, "count": 12, "type": "SCALAR"},
        ]
        + [{"bufferView": 2, "componentType": 5126, "count": (view_bytes - 64) // stride + 1, "type": "MAT4"}]
        * accessors,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return glb_container(doc, binary)


def test_glb_accessors_decode_to_no_more_than_the_upload_limit():
    """A byte stride of 1 (the specification's least is 4) made a 1 MB view decode to 64 MB per
    accessor, used or not: 25 of them took a reader to 1.7 GB."""
    with pytest.raises(ss.MeshError, match="byte stride of 1 for elements of 64 bytes"):
        ss.load_mesh(stride_bomb(1 << 20, 25), "glb")
    # within the specification, many accessors over one view: what they decode to is counted
    with pytest.raises(
        ss.MeshError, match=r"accessors decode to [\d,]+ bytes, more than the limit of 10,000,000"
    ):
        ss.load_mesh(
            stride_bomb(1 << 20, 25, stride=64), "glb", limits=ReadLimits(max_inflated_bytes=10_000_000)
        )
    assert ss.load_mesh(stride_bomb(1 << 12, 2, stride=64), "glb").faces.shape == (4, 3)
    doc = json.loads(gltf_with_buffer_uri("data:,"))
    doc["images"] = [{"uri": "data:,"}] * 1001
    with pytest.raises(ss.MeshError, match="1,001 images, more than this reader's limit of 1,000"):
        ss.load_mesh(json.dumps(doc).encode(), "gltf")


SUBSTITUTED = [(0.0, 0.0, 0.0), (0.0, 0.0, 2.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)]
"""The tetrahedron of sparse_tetra_gltf, its vertex 3 moved by the substitution (volume 1/3)."""


@pytest.mark.parametrize("binary", [True, False], ids=["glb", "gltf"])
@pytest.mark.parametrize(
    "base, at, moved, index_type",
    [
        (True, (3,), ((0, 0, 2),), 5123),
        (True, (1, 3), ((1, 0, 0), (0, 0, 2)), 5121),
        (False, (0, 1, 2, 3), tuple(SUBSTITUTED[i] for i in (0, 3, 2, 1)), 5125),  # zeros for a base
    ],
    ids=["one-ushort", "two-ubyte", "all-uint-no-base"],
)
def test_a_sparse_position_accessor_is_substituted(binary, base, at, moved, index_type):
    """trimesh's reader ignores ``sparse``: vertex 3 stayed at (0, 0, 0.5), or with no base view
    every vertex at the origin (refused as such)."""
    data = sparse_tetra_gltf(binary, base, at, moved, index_type)
    mesh = ss.load_mesh(data, "glb" if binary else "gltf")
    assert sorted(map(tuple, mesh.vertices.tolist())) == SUBSTITUTED
    assert abs(signed_volume(mesh)) == pytest.approx(1 / 3, rel=1e-6) and mesh.faces.shape == (4, 3)


@pytest.mark.parametrize(
    "sparse, message",
    [
        ({"count": 0}, "does not count 1 to 4 elements"),
        ({"count": 2}, "runs past the end of its buffer view 2"),
        ({"indices": {"bufferView": 9, "componentType": 5123}}, "names a buffer view 9 that does not exist"),
        (
            {"indices": {"bufferView": 2, "componentType": 5126}},
            "has no indices of unsigned bytes, shorts or ints",
        ),
        ({"values": {"bufferView": 3, "byteOffset": 4}}, "runs past the end of its buffer view 3"),
    ],
    ids=["none", "more-than-stored", "no-view", "float-indices", "values-past"],
)
def test_a_broken_sparse_substitution_is_refused(sparse, message):
    with pytest.raises(
        ss.MeshError, match=rf"accessor 0 of the glTF has a sparse substitution that {message}"
    ):
        ss.load_mesh(sparse_tetra_gltf(sparse=sparse), "glb")


@pytest.mark.parametrize(
    "at, message",
    [((4,), "below its count of 4"), ((3, 1), "not strictly increasing")],
    ids=["past", "unsorted"],
)
def test_sparse_indices_out_of_bounds_or_order_are_refused(at, message):
    with pytest.raises(ss.MeshError, match=message):
        ss.load_mesh(sparse_tetra_gltf(at=at, moved=((0, 0, 2),) * len(at)), "glb")


def test_sparse_accessors_the_geometry_does_not_read_are_left_alone():
    """A morph target's displacements (the sparse accessors tools write most): the reader leaves
    morph targets out, so the base geometry is read."""
    doc = json.loads(sparse_tetra_gltf(binary=False))
    target = dict(doc["accessors"][0])
    del doc["accessors"][0]["sparse"]
    doc["accessors"].append(target)
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": len(doc["accessors"]) - 1}]
    mesh = ss.load_mesh(json.dumps(doc).encode(), "gltf")
    assert sorted(map(tuple, mesh.vertices.tolist())) == [(0, 0, 0), (0, 0, 0.5), (0, 1, 0), (1, 0, 0)]


def test_sparse_indices_of_a_primitive_are_substituted():
    doc = json.loads(sparse_tetra_gltf(binary=False))
    del doc["accessors"][0]["sparse"]
    blob = base64.b64decode(doc["buffers"][0]["uri"].split(",")[1])
    F = np.frombuffer(blob, "<u2", 12, doc["bufferViews"][1]["byteOffset"]).copy()
    F[11] = 3  # the last face (0, 3, 2) written (0, 3, 3): the substitution mends it
    extra = np.array([11], "<u4").tobytes() + np.array([2], "<u2").tobytes()
    blob = (
        blob[: doc["bufferViews"][1]["byteOffset"]]
        + F.tobytes()
        + blob[doc["bufferViews"][1]["byteOffset"] + 24 :]
    )
    doc["buffers"].append(
        {
            "byteLength": len(extra),
            "uri": "data:application/octet-stream;base64," + base64.b64encode(extra).decode(),
        }
    )
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    doc["bufferViews"] += [
        {"buffer": 1, "byteOffset": 0, "byteLength": 4},
        {"buffer": 1, "byteOffset": 4, "byteLength": 2},
    ]
    n = len(doc["bufferViews"])
    doc["accessors"][1]["sparse"] = {
        "count": 1,
        "indices": {"bufferView": n - 2, "componentType": 5125},
        "values": {"bufferView": n - 1},
    }
    mesh = ss.load_mesh(json.dumps(doc).encode(), "gltf")
    assert mesh.faces.shape == (4, 3) and abs(signed_volume(mesh)) == pytest.approx(0.5 / 6, rel=1e-6)
    del doc["accessors"][1]["sparse"]  # (without it, the face repeating vertex 3 goes: an open surface)
    assert ss.load_mesh(json.dumps(doc).encode(), "gltf").faces.shape == (3, 3)


def same_shape(a: ss.Mesh, b: ss.Mesh) -> bool:
    """The same cleaned mesh up to the order of its vertices and faces: the same positions, and
    the same triangles of them, each with its winding."""
    if a.vertices.shape != b.vertices.shape or a.faces.shape != b.faces.shape:
        return False
    keys = []
    for mesh in (a, b):
        _, rank = np.unique(mesh.vertices, axis=0, return_inverse=True)
        F = rank.ravel()[mesh.faces]
        F = np.take_along_axis(F, (np.argmin(F, axis=1)[:, None] + np.arange(3)) % 3, axis=1)  # winding kept
        keys.append((np.sort(mesh.vertices, axis=0), F[np.lexsort(F.T[::-1])]))
    return np.array_equal(keys[0][0], keys[1][0]) and np.array_equal(keys[0][1], keys[1][1])


def obj_kinds(triangles: bool = False) -> dict[str, bytes]:
    """OBJ files of every kind the reader meets: real scans and models, UVs and normals with
    materials, objects and groups sharing the file's vertices, colours after x y z, CR LF, tabs,
    leading spaces, inline comments, points and lines among the faces; with ``triangles``, the
    icosphere's own triangles in place of its quads (:func:`sphere_triangles`)."""
    from tests.conftest import COW, DATA
    from tests.samples import textured_obj

    kinds = {name: (DATA / name).read_bytes() for name in ("homer.obj", "fandisk.obj", "cheburashka.obj")}
    kinds["cow.obj"] = COW.read_bytes()
    kinds["uvs, normals and materials"] = textured_obj()[0]
    V, polygons = random_polygon_mesh(5)
    polygons = sphere_triangles(polygons) if triangles else polygons
    lines = [f"v {x:.9f} {y:.9f} {z:.9f} 0.5 0.25 1" for x, y, z in V]
    half = len(polygons) // 2
    lines += ["o first", "g top"] + ["f " + " ".join(str(i + 1) for i in p) for p in polygons[:half]]
    lines += ["l 1 2 3", "p 4", "o second", "usemtl m"] + [
        "f " + " ".join(str(i + 1) for i in p) for p in polygons[half:]
    ]
    kinds["objects sharing vertices, colours, lines, points"] = ("\n".join(lines) + "\n").encode()
    messy = [f"  v\t{x:.9f} {y:.9f}\t{z:.9f}  # vertex {i}" for i, (x, y, z) in enumerate(V)]
    messy += ["", "# faces"] + [" f " + "\t".join(str(i + 1) for i in p) for p in polygons]
    kinds[MESSY] = "\r\n".join(messy).encode()
    return kinds


MESSY = "CR LF, tabs, leading spaces, comments"
"""(trimesh's reader read none of it: compared with the same file written plainly)"""


@pytest.mark.parametrize("kind", list(obj_kinds()))
def test_obj_reads_as_trimeshs_reader_read_it(kind):
    """The OBJ reader replaced trimesh's (the path before it, here the reference): the same
    cleaned mesh from every kind of file, up to the order of its vertices (the icosphere's quads,
    which are not planar, cut along its own edges: trimesh's fans cut them across; its triangles
    are the reference)."""
    kinds = obj_kinds()
    mesh = ss.load_mesh(kinds[kind], "obj")
    V, polygons = random_polygon_mesh(5)
    plain = polygon_file("obj", V, sphere_triangles(polygons)) if kind == MESSY else obj_kinds(True)[kind]
    reference = trimesh_reference(plain, "obj")
    assert same_shape(mesh, ss.clean_mesh(reference.vertices, reference.faces)), kind
    assert mesh.area == pytest.approx(reference.area, rel=1e-9)


def test_obj_continued_lines_and_empty_faces():
    """A backslash at a line's end continues it (the OBJ specification); an f line with no
    corners is no face."""
    lines = [f"v {x} {y} {z}" for x, y, z in CUBE_V] + ["f"]
    lines += ["f " + " \\\n".join(str(i + 1) for i in quad) for quad in CUBE_QUADS]
    mesh = ss.load_mesh(("\n".join(lines) + "\n").encode(), "obj")
    assert mesh.faces.shape == (12, 3) and mesh.area == pytest.approx(6.0, rel=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("v 0 0 0\nv 1 0\nf 1 2 1\n", "fewer than 3 coordinates"),
        ("v 0 0 0\nv 1 0 x\nf 1 2 1\n", "not a number"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "a whole number from 1"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 inf\n", "a whole number from 1"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 a\n", "not a number"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "names vertex 9, past the 3 the file has"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1e300\n", "past the 3 the file has"),
    ],
)
def test_obj_mistakes_are_named(text, message):
    with pytest.raises(ss.MeshError, match=message):
        ss.load_mesh(text.encode(), "obj")


def face_heavy_ply(vertices: int) -> bytes:
    """Every triangle among ``vertices`` points on a sphere: C(n, 3) distinct faces."""
    from itertools import combinations

    rng = np.random.default_rng(0)
    V = rng.normal(size=(vertices, 3))
    F = np.array(list(combinations(range(vertices), 3)))
    return trimesh.Trimesh(V, F, process=False).export(file_type="ply")


def test_a_mesh_of_more_faces_a_vertex_than_the_limit_is_refused():
    data = face_heavy_ply(40)  # 9,880 faces on 40 vertices (the ntv attack)
    with pytest.raises(
        ss.MeshError, match=r"9,880 faces on 40 vertices \(247.0 a vertex\).*MAX_FACES_PER_VERTEX"
    ):
        ss.load_mesh(data, format="ply")
    assert len(ss.load_mesh(data, format="ply", limits=ss.ReadLimits(max_faces_per_vertex=300)).faces) == 9880
    from tests.conftest import COW

    cow = ss.load_mesh(COW)  # an ordinary mesh: two faces a vertex
    assert len(cow.faces) / len(cow.vertices) < 2.01
