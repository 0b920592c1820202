"""Meshes as scans and CAD exports make them, for tests and benchmarks: slivers, T-junctions,
near-collinear caps, dust; the extremes a cost estimate must hold on (:func:`cost_extremes`),
a decomposition's measured cost (:func:`measured_cost`); and files of polygons of any size, as
exporters write them (:func:`polygon_file`, :func:`strips_ply`).

Each generator edits a clean triangulation without changing the surface it describes (up to the
``lift`` it is asked for), so a test can tell what the operators do with bad triangles from
what the shape is. The project's tests (``tests/shapespectra/test_imperfect.py``) and the
bench's "real meshes" table (``bench/real_meshes.py``) use them.
"""

from __future__ import annotations

import struct

import numpy as np
import trimesh


def _edge_faces(F: np.ndarray) -> dict[tuple[int, int], list[int]]:
    around: dict[tuple[int, int], list[int]] = {}
    for f, tri in enumerate(F.tolist()):
        for i in range(3):
            a, b = tri[i], tri[(i + 1) % 3]
            around.setdefault((min(a, b), max(a, b)), []).append(f)
    return around


def _disjoint_edges(F: np.ndarray, count: int, rng: np.random.Generator):
    """Up to ``count`` interior edges ``(f, a, b, c, g, d)`` whose faces ``f = (a, b, c)`` and
    ``g = (b, a, d)`` are touched by no other chosen edge."""
    around = _edge_faces(F)
    used = np.zeros(len(F), dtype=bool)
    chosen = []
    for f in rng.permutation(len(F)):
        if len(chosen) == count:
            break
        tri = F[f].tolist()
        i = int(rng.integers(3))
        a, b, c = tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]
        faces = around[(min(a, b), max(a, b))]
        if len(faces) != 2 or used[faces].any():
            continue
        g = faces[0] if faces[1] == f else faces[1]
        d = next(v for v in F[g].tolist() if v not in (a, b))
        used[[f, g]] = True
        chosen.append((int(f), a, b, c, int(g), d))
    return chosen


def with_slivers(V, F, count: int, seed: int = 0, at: float = 1e-4):
    """Split ``count`` edges at ``at`` of their length from one end: each split makes two needle
    triangles on each side and a vertex of tiny lumped mass (a scan's over-tessellated spots).
    The surface is unchanged."""
    V, F = np.array(V, dtype=np.float64), np.array(F, dtype=np.int64)
    new_V, keep, new_F = [], np.ones(len(F), dtype=bool), []
    for f, a, b, c, g, d in _disjoint_edges(F, count, np.random.default_rng(seed)):
        p = len(V) + len(new_V)
        new_V.append(V[a] + at * (V[b] - V[a]))
        keep[[f, g]] = False
        new_F += [[a, p, c], [p, b, c], [b, p, d], [p, a, d]]
    return np.vstack([V, new_V]), np.vstack([F[keep], new_F])


def with_t_junctions(V, F, count: int, seed: int = 0, lift: float = 0.0):
    """Split ``count`` edges at their midpoint on one side only and close each T-junction with a
    cap triangle ``(a, m, b)``: of zero area for ``lift = 0`` (the face intake must not drop, or
    the surface opens), else ``m`` is lifted ``lift`` of the edge's length off the edge towards ``d``, a near-collinear face with an angle close to 180 degrees. Closed in, closed out."""
    V, F = np.array(V, dtype=np.float64), np.array(F, dtype=np.int64)
    normals = trimesh.Trimesh(V, F, process=False).face_normals
    new_V, keep, new_F = [], np.ones(len(F), dtype=bool), []
    for f, a, b, _c, g, d in _disjoint_edges(F, count, np.random.default_rng(seed)):
        m = len(V) + len(new_V)
        edge = V[b] - V[a]
        outward = np.cross(edge, normals[f] + normals[g])  # in the surface, into face g
        outward *= lift * np.linalg.norm(edge) / max(np.linalg.norm(outward), 1e-300)
        new_V.append((V[a] + V[b]) / 2 + outward)
        keep[g] = False
        new_F += [[b, m, d], [m, a, d], [a, m, b]]
    return np.vstack([V, new_V]), np.vstack([F[keep], new_F])


def scanned(mesh, seed: int = 0):
    """``mesh`` (a :class:`~shapespectra.Mesh`) as a scan makes it, cleaned: one edge in 20 split
    1e-6 of its length from an end (vertices of a millionth of the usual mass) and one in 50
    closed by a near-collinear cap (lifted 1e-3 of its edge)."""
    from .intake import clean_mesh

    V, F = with_slivers(mesh.vertices, mesh.faces, len(mesh.faces) // 20, seed=seed, at=1e-6)
    V, F = with_t_junctions(V, F, len(mesh.faces) // 50, seed=seed + 1, lift=1e-3)
    return clean_mesh(V, F)


def dust(count: int = 44, smallest: float = 1e-4, seed: int = 1):
    """``count`` icospheres, their areas log-spaced from ``smallest`` to 1 (a game model of many
    parts, or a scan with specks): ``(V, F)``."""
    rng = np.random.default_rng(seed)
    parts = []
    for area in np.geomspace(smallest, 1.0, count):
        sphere = trimesh.creation.icosphere(subdivisions=3 if area > 1e-2 else 2)
        sphere.apply_scale(np.sqrt(area / sphere.area))
        sphere.apply_translation(rng.uniform(-3, 3, 3))
        parts.append(sphere)
    mesh = trimesh.util.concatenate(parts)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def with_specks(V, F, count: int = 3, share: float = 3e-4, subdivisions: int = 2):
    """``(V, F)`` with ``count`` small icospheres beside it, each ``share`` of its area (a model's
    tiny parts: rivets, a scan's specks), placed off one corner of its bounding box. Under m2 and
    m3's base smoothing each collapses in a time ``share`` of the shape's: the case of a guard that
    looked at the whole shape only."""
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    area = trimesh.Trimesh(V, F, process=False).area
    low, high = V.min(axis=0), V.max(axis=0)
    parts = [trimesh.Trimesh(V, F, process=False)]
    for i in range(count):
        speck = trimesh.creation.icosphere(subdivisions=subdivisions + i % 2)
        speck.apply_scale(np.sqrt(share * area / speck.area))
        speck.apply_translation(high + (i + 1) * 0.1 * (high - low))
        parts.append(speck)
    mesh = trimesh.util.concatenate(parts)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def robustness_corpus(meshes: dict | None = None) -> dict:
    """The failure classes a solver setting or a kernel must pass, each a cleaned
    :class:`~shapespectra.Mesh` by name: a mesh with tiny parts (:func:`with_specks`), slivers and
    near-collinear caps (:func:`scanned`), many components (:func:`dust`) and thin parts
    (:func:`hand`), built on ``meshes`` (name: Mesh; the bundled cow by default), which are in it
    too."""
    from .intake import clean_mesh, load_mesh

    if meshes is None:
        from pathlib import Path

        meshes = {"cow": load_mesh(Path(__file__).parent / "data" / "cow.obj")}
    corpus = dict(meshes)
    for name, mesh in meshes.items():
        corpus[f"{name} with 3 specks of 0.03 %"] = clean_mesh(*with_specks(mesh.vertices, mesh.faces))
        corpus[f"{name} as scanned"] = scanned(mesh)
    corpus["dust: 44 spheres, areas 1e-4..1"] = clean_mesh(*dust())
    corpus["hand: 4 thin fingers on a palm"] = clean_mesh(*hand())
    return corpus


def face_heavy(vertices: int = 3000, faces_per_vertex: int = 8, seed: int = 0):
    """A triangle soup of ``faces_per_vertex`` faces a vertex, each among a vertex's 11 nearest
    neighbours on a sphere (an upload at the faces-per-vertex bound): ``(V, F)``."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    V = rng.normal(size=(vertices, 3))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    _, near = cKDTree(V).query(V, 12)
    corners = np.argsort(rng.random((vertices, faces_per_vertex, 11)), axis=2)[..., :2] + 1
    others = np.take_along_axis(near[:, None, :], corners, axis=2)
    F = np.concatenate(
        [np.repeat(np.arange(vertices), faces_per_vertex)[:, None], others.reshape(-1, 2)], axis=1
    )
    return V, F


def ribbon(vertices: int = 40000):
    """A long wavy strip, one face a vertex (a vertex-heavy mesh): ``(V, F)``."""
    n = vertices // 2
    x = np.arange(n, dtype=np.float64)
    V = np.concatenate([np.c_[x, np.zeros(n), np.sin(x / 50)], np.c_[x, np.ones(n), np.cos(x / 50)]]) / 100
    F = np.concatenate([np.c_[x[:-1], x[1:], n + x[:-1]], np.c_[x[1:], n + x[1:], n + x[:-1]]]).astype(
        np.int64
    )
    return V, F


def many_parts(count: int = 500, subdivisions: int = 1, seed: int = 0):
    """``count`` small icospheres apart (a model of many parts): ``(V, F)``."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    V = (0.1 * sphere.vertices[None] + rng.uniform(0, 10, (count, 1, 3))).reshape(-1, 3)
    F = (sphere.faces[None] + len(sphere.vertices) * np.arange(count)[:, None, None]).reshape(-1, 3)
    return V, F


def cost_extremes(scale: float = 1.0) -> dict:
    """The meshes a cost estimate is checked on, ``(V, F)`` by name, ``40,000 * scale`` faces
    each (the sphere twice that): a sphere (two faces a vertex), a face-heavy soup (eight), a
    ribbon (one), and 500 parts."""
    sphere = trimesh.creation.icosphere(subdivisions=int(round(6 + np.log2(scale) / 2)))
    return {
        "sphere": (np.asarray(sphere.vertices), np.asarray(sphere.faces)),
        "face-heavy": face_heavy(int(5000 * scale)),
        "ribbon": ribbon(int(40000 * scale)),
        "many parts": many_parts(int(500 * scale)),
    }


def measured_cost(V: np.ndarray, F: np.ndarray, method: str, params: dict) -> tuple[float, int, str | None]:
    """A decomposition of ``(V, F)`` run in a child process forked from this one (as a worker
    forks its work horse): its seconds, the memory it added to the process (peak resident bytes
    past those at its start), and the error it raised, if any (Linux: ``/proc``).

    The seconds are the smaller of its wall time and its CPU time (every thread's): what the
    work takes with the cores it asks for. A machine busy with other work (a second test process)
    stretches the wall time and not the CPU time; threads on idle cores add CPU time and not
    wall time."""
    import multiprocessing
    import time

    from .decomposition import decompose
    from .intake import clean_mesh

    def resident(field: str) -> int:
        with open("/proc/self/status") as status:
            return next(int(line.split()[1]) * 1024 for line in status if line.startswith(field))

    def run(conn) -> None:
        with open("/proc/self/clear_refs", "w") as refs:
            refs.write("5")  # the peak starts from here
        start = resident("VmRSS")
        mesh = clean_mesh(V, F)
        began, began_cpu = time.perf_counter(), time.process_time()
        error = None
        try:
            decompose(mesh, method=method, **params)
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
        seconds = min(time.perf_counter() - began, time.process_time() - began_cpu)
        conn.send((seconds, resident("VmHWM") - start, error))

    ours, theirs = multiprocessing.Pipe()
    child = multiprocessing.get_context("fork").Process(target=run, args=(theirs,))
    child.start()
    result = ours.recv()
    child.join()
    return result


def boundary_edges(F: np.ndarray) -> int:
    """How many edges have one face only."""
    return sum(len(faces) == 1 for faces in _edge_faces(np.asarray(F)).values())


def hand(fingers: int = 4, length: float = 8.0, thickness: int = 6, height: int = 16, subdivisions: int = 2):
    """A coarse hand: a palm ``(2 fingers + 1) x thickness x height`` unit cells with ``fingers``
    square fingers of one cell and ``length`` extruded from every other top cell, Loop-subdivided.

    The fingers are thin against the whole (after normalisation to unit area, their half width is
    about 0.02, which three cMCF steps of 1e-3 pull in at the tips): the shape on which m3 grew
    needles at fingertips, as on scanned bodies. Returns ``(V, F)``.
    """
    index: dict[tuple, int] = {}
    quads: list[list[int]] = []

    def vertex(p) -> int:
        return index.setdefault(tuple(float(c) for c in p), len(index))

    def quad(*corners) -> None:
        quads.append([vertex(c) for c in corners])

    nx, ny, nz = 2 * fingers + 1, thickness, height
    tops = {2 * f + 1 for f in range(fingers)}
    for i in range(nx):
        for j in range(ny):
            quad((i, j, 0), (i, j + 1, 0), (i + 1, j + 1, 0), (i + 1, j, 0))
            if not (i in tops and j == 0):
                quad((i, j, nz), (i + 1, j, nz), (i + 1, j + 1, nz), (i, j + 1, nz))
        for k in range(nz):
            quad((i, 0, k), (i + 1, 0, k), (i + 1, 0, k + 1), (i, 0, k + 1))
            quad((i, ny, k), (i, ny, k + 1), (i + 1, ny, k + 1), (i + 1, ny, k))
    for j in range(ny):
        for k in range(nz):
            quad((0, j, k), (0, j, k + 1), (0, j + 1, k + 1), (0, j + 1, k))
            quad((nx, j, k), (nx, j + 1, k), (nx, j + 1, k + 1), (nx, j, k + 1))
    segments = int(round(length))
    for i in tops:
        for s in range(segments):
            z0, z1 = nz + s * length / segments, nz + (s + 1) * length / segments
            quad((i, 0, z0), (i + 1, 0, z0), (i + 1, 0, z1), (i, 0, z1))
            quad((i + 1, 0, z0), (i + 1, 1, z0), (i + 1, 1, z1), (i + 1, 0, z1))
            quad((i + 1, 1, z0), (i, 1, z0), (i, 1, z1), (i + 1, 1, z1))
            quad((i, 1, z0), (i, 0, z0), (i, 0, z1), (i, 1, z1))
        quad((i, 0, nz + length), (i + 1, 0, nz + length), (i + 1, 1, nz + length), (i, 1, nz + length))
    V = np.array(list(index), dtype=np.float64)
    Q = np.array(quads)
    F = np.concatenate([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]])
    for _ in range(subdivisions):
        V, F = trimesh.remesh.subdivide_loop(V, F)
    return V, F


def noisy_icosphere(subdivisions: int = 4, noise: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere with ``noise`` radial noise (normal, seeded): ``(V, F)``."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    V, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    return V * (1 + noise * np.random.default_rng(0).standard_normal(len(V)))[:, None], F


def normal_error(V: np.ndarray, F: np.ndarray) -> float:
    """Mean angle in degrees between the face normals of ``V`` and of the unit sphere they lie on."""
    from .face_kernels import face_normals

    def unit(X):
        N = face_normals(X, F)
        return N / np.linalg.norm(N, axis=1)[:, None]

    clean = V / np.linalg.norm(V, axis=1)[:, None]
    cos = np.einsum("ij,ij->i", unit(V), unit(clean))
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())


# -- polygon files, as exporters write them ------------------------------------------------


def polygon_file(fmt: str, vertices: np.ndarray, polygons: list, binary: bool = False) -> bytes:
    """An OBJ, OFF or PLY (ASCII or binary little-endian) of ``vertices`` ``(n, 3)`` and polygons of
    any size (lists of vertex indices), as exporters write them (trimesh writes triangles alone)."""
    if fmt == "obj":
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
        lines += ["f " + " ".join(str(i + 1) for i in p) for p in polygons]
        return ("\n".join(lines) + "\n").encode()
    if fmt == "off":
        lines = ["OFF", f"{len(vertices)} {len(polygons)} 0"]
        lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
        lines += [f"{len(p)} " + " ".join(map(str, p)) for p in polygons]
        return ("\n".join(lines) + "\n").encode()
    encoding = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {encoding} 1.0\nelement vertex {len(vertices)}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {len(polygons)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    if binary:
        body = np.asarray(vertices, "<f4").tobytes()
        body += b"".join(struct.pack(f"<B{len(p)}i", len(p), *p) for p in polygons)
        return header + body
    lines = [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices] + [
        f"{len(p)} " + " ".join(map(str, p)) for p in polygons
    ]
    return header + ("\n".join(lines) + "\n").encode()


def strips_ply(vertices: np.ndarray, strips: list[list[int]], binary: bool = False) -> bytes:
    """A PLY whose surface is one ``tristrips`` list: the strips (lists of indices into ``vertices``
    ``(n, 3)``) one after the other, ``-1`` between."""
    flat = [i for k, strip in enumerate(strips) for i in ([-1] if k else []) + list(strip)]
    encoding = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {encoding} 1.0\nelement vertex {len(vertices)}\nproperty float x\nproperty float y\n"
        "property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n"
    ).encode()
    if binary:
        return (
            header
            + np.asarray(vertices, "<f4").tobytes()
            + struct.pack("<i", len(flat))
            + np.array(flat, "<i4").tobytes()
        )
    lines = [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices] + [
        f"{len(flat)} " + " ".join(map(str, flat))
    ]
    return header + ("\n".join(lines) + "\n").encode()
