"""Small meshes written out by hand, for the library's and the service's tests."""

from __future__ import annotations

import json

import numpy as np

TETRA_V = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
TETRA_F = "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"
TETRA_OBJ = (TETRA_V + TETRA_F).encode()
"""A tetrahedron with outward faces, as OBJ."""


def gltf_with_buffer_uri(uri: str) -> bytes:
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype="<f4")
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": positions.nbytes}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": positions.nbytes}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 1],
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 4}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return json.dumps(doc).encode()


def needle_obj() -> bytes:
    """A thin closed cylinder (radius 0.02, length 10): under m2 it collapses far sooner than a
    sphere of its area, so a step the service accepts can leave it no second step."""
    import trimesh

    needle = trimesh.creation.cylinder(radius=0.02, height=10, sections=16)
    return needle.export(file_type="obj").encode()


NEEDLE_FAILING_M2 = {"method": "m2", "params": {"schedule": "uniform", "dt": 0.5, "steps": 3}}
"""A request the service accepts for any mesh and the needle fails at its first step."""


def glb_container(gltf: dict, binary: bytes) -> bytes:
    """A GLB file of a glTF JSON document and its binary chunk (4-byte aligned)."""
    import struct

    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    return b"".join(
        [
            struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(binary)),
            struct.pack("<II", len(text), 0x4E4F534A),
            text,
            struct.pack("<II", len(binary), 0x004E4942),
            binary,
        ]
    )


class GlbBuffers:
    """The binary chunk, buffer views and accessors of a GLB being written by hand."""

    def __init__(self):
        self.blobs: list[bytes] = []
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(
        self, array: np.ndarray, kind: str, component: int, target: int | None = None, bounds=False
    ) -> int:
        """An accessor of ``array`` (4-byte aligned in its own view); returns its index."""
        data = np.ascontiguousarray(array).tobytes()
        offset = sum(len(b) for b in self.blobs)
        self.blobs.append(data + b"\0" * (-len(data) % 4))
        self.views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data)})
        if target:
            self.views[-1]["target"] = target
        accessor = {
            "bufferView": len(self.views) - 1,
            "componentType": component,
            "count": len(array),
            "type": kind,
        }
        if bounds:
            accessor.update(min=array.min(axis=0).tolist(), max=array.max(axis=0).tolist())
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def glb(self, gltf: dict) -> bytes:
        """The file: ``gltf`` with these buffers, views and accessors."""
        binary = b"".join(self.blobs)
        gltf = {
            **gltf,
            "buffers": [{"byteLength": len(binary)}],
            "bufferViews": self.views,
            "accessors": self.accessors,
        }
        return glb_container(gltf, binary)


def textured_glb(texture: np.ndarray | None = None, image: bytes | None = None) -> bytes:
    """A GLB as an artist's tool writes it: two primitives of one mesh, each with TEXCOORD_0 and
    normals, the first split at every face (a UV seam along every edge), the second welded with a
    COLOR_0 and TANGENT; an embedded PNG texture (4x4, or ``texture`` ``(h, w, 3)`` uint8) with its sampler; the mesh under a child node of a
    translated, rotated and scaled root. Together the primitives close a bumpy icosphere.
    ``image``: the bytes embedded as the texture instead of the PNG (whatever they are)."""
    import io

    import numpy as np
    import trimesh
    from PIL import Image

    sphere = trimesh.creation.icosphere(subdivisions=2)
    bumps = 1 + 0.1 * np.sin(3 * sphere.vertices[:, 0]) * np.cos(
        2 * sphere.vertices[:, 1]
    )  # something to filter
    V, F = np.asarray(sphere.vertices * bumps[:, None], np.float32), np.asarray(sphere.faces)
    upper = V[F].mean(axis=1)[:, 2] > 0
    blobs, views, accessors = [], [], []

    def add(array: np.ndarray, target: int | None, kind: str, component: int) -> int:
        data = np.ascontiguousarray(array).tobytes()
        offset = sum(len(b) for b in blobs)
        blobs.append(data + b"\0" * (-len(data) % 4))
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target:
            view["target"] = target
        views.append(view)
        accessor = {
            "bufferView": len(views) - 1,
            "componentType": component,
            "count": len(array),
            "type": kind,
        }
        if kind == "VEC3" and component == 5126:
            accessor.update(min=array.min(axis=0).tolist(), max=array.max(axis=0).tolist())
        accessors.append(accessor)
        return len(accessors) - 1

    def tangents_of(points):  # some unit tangent with its handedness, as a tool would have it
        normal = points / np.linalg.norm(points, axis=1, keepdims=True)
        t = np.cross([0.0, 0.0, 1.0], normal) + [1e-3, 0, 0]
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        return np.hstack([t, np.ones((len(t), 1))]).astype(np.float32)

    def uv_of(points):  # in the unit square, as a tool's unwrap is
        height = 0.5 / np.abs(V[:, 2]).max()
        return np.stack(
            [np.arctan2(points[:, 1], points[:, 0]) / (2 * np.pi) + 0.5, points[:, 2] * height + 0.5], 1
        )

    primitives = []
    # 1: every face with vertices of its own
    split_V = V[F[upper]].reshape(-1, 3)
    split_F = np.arange(len(split_V), dtype=np.uint32)
    normals = split_V / np.linalg.norm(split_V, axis=1, keepdims=True)
    primitives.append(
        {
            "attributes": {
                "POSITION": add(split_V, 34962, "VEC3", 5126),
                "NORMAL": add(normals.astype(np.float32), 34962, "VEC3", 5126),
                "TEXCOORD_0": add(uv_of(split_V).astype(np.float32), 34962, "VEC2", 5126),
            },
            "indices": add(split_F, 34963, "SCALAR", 5125),
            "material": 0,
        }
    )
    # 2: the lower half welded, with vertex colours
    used = np.unique(F[~upper])
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    low_V = V[used]
    primitives.append(
        {
            "attributes": {
                "POSITION": add(low_V, 34962, "VEC3", 5126),
                "NORMAL": add(
                    (low_V / np.linalg.norm(low_V, axis=1, keepdims=True)).astype(np.float32),
                    34962,
                    "VEC3",
                    5126,
                ),
                "TEXCOORD_0": add(uv_of(low_V).astype(np.float32), 34962, "VEC2", 5126),
                "COLOR_0": add(np.clip(np.abs(low_V), 0, 1).astype(np.float32), 34962, "VEC3", 5126),
                "TANGENT": add(tangents_of(low_V), 34962, "VEC4", 5126),
            },
            "indices": add(remap[F[~upper]].astype(np.uint32).ravel(), 34963, "SCALAR", 5125),
            "material": 0,
        }
    )
    png = io.BytesIO()
    pixels = np.arange(48, dtype=np.uint8).reshape(4, 4, 3) * 5 if texture is None else texture
    Image.fromarray(pixels).save(png, format="PNG")
    png_bytes = png.getvalue() if image is None else image
    offset = sum(len(b) for b in blobs)
    blobs.append(png_bytes + b"\0" * (-len(png_bytes) % 4))
    views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(png_bytes)})
    binary = b"".join(blobs)
    gltf = {
        "asset": {"version": "2.0", "generator": "ShapeSpectra tests"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {
                "name": "root",
                "children": [1],
                "translation": [2.0, -1.0, 0.5],
                "rotation": [0.0, 0.3826834, 0.0, 0.9238795],
                "scale": [2.0, 2.0, 2.0],
            },
            {"name": "ball", "mesh": 0, "translation": [0.0, 0.5, 0.0]},
        ],
        "meshes": [{"name": "ball", "primitives": primitives}],
        "materials": [
            {
                "name": "painted",
                "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
            }
        ],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}],
        "images": [{"bufferView": len(views) - 1, "mimeType": "image/png"}],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    return glb_container(gltf, binary)


def textured_obj() -> tuple[bytes, bytes, bytes]:
    """An OBJ with UVs (a seam: corners of one vertex with different vt), normals, a material
    library and two materials, and its MTL and a 2x2 PNG texture: (obj, mtl, png)."""
    import io

    import trimesh
    from PIL import Image

    sphere = trimesh.creation.icosphere(subdivisions=2)
    V = sphere.vertices * (1 + 0.1 * np.sin(3 * sphere.vertices[:, [0]]))
    lines = ["# made by the ShapeSpectra tests", "mtllib ball.mtl", "o ball"]
    lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in V]
    lines += [f"vt {u:.4f} {v:.4f}" for u, v in ((0, 0), (1, 0), (0, 1), (1, 1))]
    lines += [f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in sphere.vertices]
    for half, name in (
        (sphere.faces[: len(sphere.faces) // 2], "red"),
        (sphere.faces[len(sphere.faces) // 2 :], "blue"),
    ):
        lines.append(f"usemtl {name}")
        for k, (a, b, c) in enumerate(half):
            t = (k % 2) * 2  # alternate vt: every vertex gets corners with different UVs
            lines.append(f"f {a + 1}/{t + 1}/{a + 1} {b + 1}/{t + 2}/{b + 1} {c + 1}/{4 - t}/{c + 1}")
    mtl = b"newmtl red\nKd 1 0 0\nmap_Kd ball.png\nnewmtl blue\nKd 0 0 1\n"
    png = io.BytesIO()
    Image.fromarray(np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)).save(
        png, format="PNG"
    )
    return ("\n".join(lines) + "\n").encode(), mtl, png.getvalue()


def coloured_ply(binary: bool = True) -> bytes:
    """A PLY whose vertices have colours and a quality value besides x y z (float32), its faces
    after; binary little-endian or ASCII."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    V = (sphere.vertices * (1 + 0.1 * np.sin(3 * sphere.vertices[:, [1]]))).astype(np.float32)
    n, m = len(V), len(sphere.faces)
    colours = (np.abs(sphere.vertices) * 255).astype(np.uint8)
    quality = np.linspace(0, 1, n, dtype=np.float32)
    header = (
        f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\ncomment ShapeSpectra tests\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty float quality\n"
        f"element face {m}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    if not binary:
        rows = [
            f"{x:.7g} {y:.7g} {z:.7g} {r} {g} {b} {q:.4g}"
            for (x, y, z), (r, g, b), q in zip(V, colours, quality, strict=True)
        ]
        rows += [f"3 {a} {b} {c}" for a, b, c in sphere.faces]
        return header + ("\n".join(rows) + "\n").encode()
    vertex = np.zeros(
        n, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1"), ("q", "<f4")]
    )
    vertex["x"], vertex["y"], vertex["z"] = V.T
    vertex["r"], vertex["g"], vertex["b"] = colours.T
    vertex["q"] = quality
    face = np.zeros(m, [("k", "u1"), ("i", "<i4", 3)])
    face["k"], face["i"] = 3, sphere.faces
    return header + vertex.tobytes() + face.tobytes()


def skinned_morphed_glb() -> bytes:
    """A GLB of a character's kind: one welded primitive (a bumpy icosphere) skinned to a chain of
    two joints (JOINTS_0 as bytes, WEIGHTS_0 summing to 1, inverse bind matrices) with one morph
    target (a POSITION displacement) and its default weight; the skinned node at the origin, as
    glTF wants it (its own transform would be ignored), the joints under a translated root."""

    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    V = sphere.vertices * (
        1 + 0.1 * np.sin(3 * sphere.vertices[:, [0]]) * np.cos(2 * sphere.vertices[:, [1]])
    )
    V, F = V.astype("<f4"), np.asarray(sphere.faces, "<u4")
    upper = np.clip(0.5 + V[:, 1], 0.0, 1.0)
    joints = np.zeros((len(V), 4), "<u1")
    joints[:, 1] = 1
    weights = np.zeros((len(V), 4), "<f4")
    weights[:, 0], weights[:, 1] = 1 - upper, upper
    weights[:, 1] = 1 - weights[:, 0]  # a sum of exactly 1 in float32
    joints[weights[:, 1] == 0, 1] = 0  # no joint named with no weight
    bulge = (0.2 * V * (V[:, [2]] > 0)).astype("<f4")
    inverse_bind = np.stack([np.eye(4), np.eye(4)]).astype("<f4")
    inverse_bind[1, 3, 1] = -0.5  # column-major: the second joint sits 0.5 up
    buffers = GlbBuffers()
    add = buffers.add

    primitive = {
        "attributes": {
            "POSITION": add(V, "VEC3", 5126, 34962, bounds=True),
            "JOINTS_0": add(joints, "VEC4", 5121, 34962),
            "WEIGHTS_0": add(weights, "VEC4", 5126, 34962),
        },
        "indices": add(F.ravel(), "SCALAR", 5125, 34963),
        "targets": [{"POSITION": add(bulge, "VEC3", 5126, 34962, bounds=True)}],
    }
    bind = add(inverse_bind.reshape(2, 16), "MAT4", 5126)
    gltf = {
        "asset": {"version": "2.0", "generator": "ShapeSpectra tests"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "body", "mesh": 0, "skin": 0},
            {"name": "rig", "translation": [0.0, -0.25, 0.0], "children": [2]},
            {"name": "hip", "children": [3]},
            {"name": "chest", "translation": [0.0, 0.5, 0.0], "rotation": [0.0, 0.0, 0.0998334, 0.9950042]},
        ],
        "skins": [{"joints": [2, 3], "skeleton": 2, "inverseBindMatrices": bind}],
        "meshes": [{"name": "body", "primitives": [primitive], "weights": [0.5]}],
    }
    return buffers.glb(gltf)


def scene_glb() -> bytes:
    """A GLB scene of two meshes apart: a bumpy unit ball (mesh 0, at the origin) and a bumpy ball
    a tenth its size (mesh 1, under a node translated and scaled by 0.1), positions and indices."""

    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3)
    buffers, meshes = GlbBuffers(), []

    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        V = (sphere.vertices * (1 + 0.05 * rng.standard_normal((len(sphere.vertices), 1)))).astype("<f4")
        primitive = {
            "attributes": {"POSITION": buffers.add(V, "VEC3", 5126, 34962, bounds=True)},
            "indices": buffers.add(np.asarray(sphere.faces, "<u4").ravel(), "SCALAR", 5125, 34963),
        }
        meshes.append({"name": f"ball {seed}", "primitives": [primitive]})
    gltf = {
        "asset": {"version": "2.0", "generator": "ShapeSpectra tests"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "big", "mesh": 0},
            {"name": "small", "mesh": 1, "translation": [3.0, 0.5, 0.0], "scale": [0.1, 0.1, 0.1]},
        ],
        "meshes": meshes,
    }
    return buffers.glb(gltf)


# -- polygons of every kind, for the readers' triangulation -----------------------------------

CUBE_V = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float
)
CUBE_QUADS = np.array([(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)])
"""A unit cube of six outward quads (Blender's default cube): 12 triangles, area 6."""


CUBE_STRIPS = [[1, 0, 2, 3, 6, 7, 5, 4, 1, 0], [3, 0, 7, 4], [2, 6, 1, 5]]
"""The unit cube as three triangle strips (a band of four faces around it, then the two ends)."""


def instanced_gltf(nodes: int, subdivisions: int = 0, padding: int = 0) -> bytes:
    """A glTF (JSON, its buffer a data: URI) placing one icosphere (12 vertices, or more with
    ``subdivisions``) at ``nodes`` nodes side by side; ``padding`` bytes of ``extras`` make it larger."""
    import base64

    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    buffers = GlbBuffers()
    primitive = {
        "attributes": {
            "POSITION": buffers.add(np.asarray(sphere.vertices, "<f4"), "VEC3", 5126, bounds=True)
        },
        "indices": buffers.add(np.asarray(sphere.faces, "<u4").ravel(), "SCALAR", 5125),
    }
    binary = b"".join(buffers.blobs)
    gltf = {
        "asset": {"version": "2.0", "extras": {"padding": "x" * padding}},
        "buffers": [
            {
                "byteLength": len(binary),
                "uri": "data:application/octet-stream;base64," + base64.b64encode(binary).decode(),
            }
        ],
        "bufferViews": buffers.views,
        "accessors": buffers.accessors,
        "meshes": [{"primitives": [primitive]}],
        "nodes": [{"mesh": 0, "translation": [3.0 * i, 0.0, 0.0]} for i in range(nodes)],
        "scenes": [{"nodes": list(range(nodes))}],
        "scene": 0,
    }
    return json.dumps(gltf).encode()


def gltf_naming(uri: str, binary: bool = False, padding: int = 0) -> bytes:
    """A glTF (or GLB) of one triangle whose 36 bytes of positions are in the buffer ``uri``: a
    file beside the upload, if a reader ever looked; ``padding`` bytes of ``extras`` make it larger."""
    doc = {
        "asset": {"version": "2.0", "extras": {"padding": "x" * padding}},
        "buffers": [{"uri": uri, "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 1],
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return glb_container(doc, b"") if binary else json.dumps(doc).encode()


def lying_zip(name: str, payload: bytes, extra: int, method: str = "deflate") -> bytes:
    """A zip of one member that declares ``payload``'s size and CRC, and whose compressed stream
    carries ``extra`` bytes more (newlines) after it: a bomb that hides behind the declared size."""
    import binascii
    import bz2
    import struct
    import zlib

    compressor, code = (
        (zlib.compressobj(9, zlib.DEFLATED, -15), 8) if method == "deflate" else (bz2.BZ2Compressor(9), 12)
    )
    pieces, chunk = [compressor.compress(payload)], b"\n" * (1 << 24)
    while extra > 0:
        pieces.append(compressor.compress(chunk[: min(extra, len(chunk))]))
        extra -= len(chunk)
    pieces.append(compressor.flush())
    packed, crc, encoded = b"".join(pieces), binascii.crc32(payload), name.encode()
    version = 46 if code == 12 else 20
    local = struct.pack(
        "<IHHHHHIIIHH", 0x04034B50, version, 0, code, 0, 0x21, crc, len(packed), len(payload), len(encoded), 0
    )
    central = struct.pack(
        "<IHHHHHHIIIHHHHHII",
        0x02014B50,
        version,
        version,
        0,
        code,
        0,
        0x21,
        crc,
        len(packed),
        len(payload),
        len(encoded),
        0,
        0,
        0,
        0,
        0,
        0,
    )
    body = local + encoded + packed
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 1, 1, len(central) + len(encoded), len(body), 0)
    return body + central + encoded + end


L_CORNERS = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
"""An L of area 3, counter-clockwise: its fan from corner 1, 2, 4 or 5 covers 4 (the reflex corner
3 and corner 0 see all of it)."""


def l_prism(top_start: int = 0, bottom_start: int = 0) -> tuple[np.ndarray, list[list[int]]]:
    """The L extruded by 1 (area 14, volume 3), outward: its two L faces as hexagons, the top's
    corners from ``top_start`` on, the bottom's (the top's reversed) from its ``bottom_start``-th,
    and six side quads. From 0 and 0 (as a tool writes it) the fan of the bottom covers 4."""
    V = np.vstack([np.c_[L_CORNERS, np.zeros(6)], np.c_[L_CORNERS, np.ones(6)]])
    top = np.roll(np.arange(6, 12), -top_start)
    bottom = np.roll(np.arange(6)[::-1], -bottom_start)
    sides = [[i, (i + 1) % 6, (i + 1) % 6 + 6, i + 6] for i in range(6)]
    return V, [top.tolist(), bottom.tolist()] + sides


def lying_directory_zip(members: dict[str, bytes], records: int, declared: int) -> bytes:
    """A zip of ``members`` whose central directory holds ``records`` records (its own, then its
    first one again and again) under an end record that declares ``declared`` members: zipfile
    parses all the records, to the directory's size, whatever the count says."""
    import io
    import struct
    import zipfile

    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    data = out.getvalue()
    end = data.rfind(b"PK\x05\x06")
    size, offset = struct.unpack_from("<II", data, end + 12)
    directory = data[offset : offset + size]
    names, extras, comments = struct.unpack_from("<HHH", directory, 28)
    first = directory[: 46 + names + extras + comments]
    directory += first * (records - len(members))
    record = bytearray(data[end:])
    struct.pack_into("<HHII", record, 8, declared, declared, len(directory), offset)
    return data[:offset] + directory + bytes(record)


def sparse_tetra_gltf(
    binary: bool = True,
    base: bool = True,
    at: tuple = (3,),
    moved: tuple = ((0, 0, 2),),
    index_type: int = 5123,
    sparse: dict | None = None,
) -> bytes:
    """A GLB (or glTF of a data: buffer) of a tetrahedron whose POSITION accessor is sparse: its
    base values (``base``; without, zeros) put vertex 3 at (0, 0, 0.5), the substitution puts the
    vertices ``at`` (indices of ``index_type``) at ``moved``; ``sparse`` updates the accessor's
    ``sparse`` object (to break it). Substituted as given, vertex 3 is at (0, 0, 2): volume 1/3."""
    import base64

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0.5]], "<f4")
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]], "<u2").ravel()
    buffers = GlbBuffers()
    position = buffers.add(V, "VEC3", 5126, 34962, bounds=True)
    indices = buffers.add(F, "SCALAR", 5123, 34963)
    kind = {5121: "<u1", 5123: "<u2", 5125: "<u4"}[index_type]
    where = buffers.add(np.array(at, kind), "SCALAR", index_type)
    values = buffers.add(np.array(moved, "<f4"), "VEC3", 5126)
    accessor = buffers.accessors[position]
    accessor["sparse"] = {
        "count": len(at),
        "indices": {"bufferView": buffers.accessors[where]["bufferView"], "componentType": index_type},
        "values": {"bufferView": buffers.accessors[values]["bufferView"]},
    } | (sparse or {})
    if not base:
        del accessor["bufferView"]
    gltf = {
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [{"attributes": {"POSITION": position}, "indices": indices}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    if binary:
        return buffers.glb(gltf)
    blob = b"".join(buffers.blobs)
    uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    gltf |= {"buffers": [{"byteLength": len(blob), "uri": uri}], "bufferViews": buffers.views}
    return json.dumps(gltf | {"accessors": buffers.accessors}).encode()
