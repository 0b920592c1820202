"""Wavefront OBJ: text; polygons of any size, ``v/vt/vn`` corners, negative (relative) indices.

Read here, without trimesh (whose import alone took 0.35 s of a command's first read): the
positions of the ``v`` lines (what follows x y z, a w or colours, is ignored) and the vertex of
each corner of the ``f`` lines, in the file's order; every other line (``vt``, ``vn``, ``o``,
``g``, ``usemtl``, ``l``, ``p``, comments) is ignored, and materials are the kept asset's
business (:class:`ObjAsset`). Polygons are cut by :mod:`shapespectra.intake.polygons` as for
every reader. The same shape as trimesh's reader made of every kind of OBJ
(tests/shapespectra/test_intake.py), but for the polygons its fans cut wrong (concave or
non-planar ones).

Written by trimesh's exporter (``v`` and ``f`` lines, to 1e-10 of the mesh's size); an upload
with UVs, normals or materials is kept (:class:`ObjAsset`).
"""

from __future__ import annotations

import re
from typing import BinaryIO

import numpy as np

from ..assets import AssetError, FromPlan, Plan, VertexLocator, unused_notes
from ..errors import MeshError
from ..intake.limits import ReadLimits
from ..intake.polygons import Ragged
from ..operators import vertex_normals
from . import FORMATS, ONLY_GEOMETRY, ExportFormat, Format, Keeper, RawMesh, Reader, Source
from ._text_numbers import numbers_by_line
from ._trimesh import trimesh_encoder

_V_LINE = re.compile(rb"^v +([^\n]*)", re.M)
_F_LINE = re.compile(rb"^f +([^\n]*)", re.M)
_AFTER_VERTEX = re.compile(rb"/[^ \n]*")
"""A corner's ``/vt/vn`` (or ``//vn``): only its vertex is read."""


def read(source: Source, limits: ReadLimits) -> RawMesh:
    data = _normalised(source.data())
    limits.check_declared("the file has", data.count(b"\nv "), faces=data.count(b"\nf "))
    body = _joined(_V_LINE, data)  # (the lines' list lives only while they are joined)
    values, first, count = numbers_by_line(body, "a v line of the OBJ holds something that is not a number")
    if len(first) != body.count(b"\n") + bool(body) or np.any(count < 3):
        raise MeshError("a v line of the OBJ has fewer than 3 coordinates")
    vertices = values[first[:, None] + np.arange(3)]
    del body, values
    corners, first, sizes = numbers_by_line(
        _AFTER_VERTEX.sub(b"", _joined(_F_LINE, data)),
        "an f line of the OBJ names a vertex that is not a number",
    )
    if not np.all(np.isfinite(corners)) or np.any(corners != np.round(corners)) or np.any(corners == 0):
        raise MeshError("an f line of the OBJ names a vertex by a number that is not a whole number from 1")
    if len(corners) and np.abs(corners).max() > len(vertices):
        raise MeshError(
            f"an f line of the OBJ names vertex {np.abs(corners).max():.0f}, past the {len(vertices):,} the file has"
        )
    corners = corners.astype(np.int64)
    if np.any(corners < 0):  # relative to the vertices before the line
        face_starts = [m.start() for m in _F_LINE.finditer(data) if m.group(1).strip()]
        before = np.searchsorted(_starts(_V_LINE, data), np.asarray(face_starts, np.int64))
        corners = np.where(corners < 0, np.repeat(before, sizes) + corners, corners - 1)
    else:
        corners -= 1
    return RawMesh(vertices, Ragged(corners, sizes.astype(np.int64)))


def _normalised(data: bytes) -> bytes:
    """LF line ends, spaces for tabs, no comments, no leading spaces, continued lines joined:
    what the line patterns read; it starts with a line end, so every line follows one."""
    data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n").replace(b"\t", b" ")
    data = data.replace(b"\\\n", b" ")  # a backslash at a line's end continues it
    if b"#" in data:
        data = re.sub(rb"#[^\n]*", b"", data)
    return re.sub(rb"\n +", b"\n", b"\n" + data)


def _joined(pattern: re.Pattern, data: bytes) -> bytes:
    """The bodies of the lines ``pattern`` finds, one a line (lines of nothing but spaces left out)."""
    return b"\n".join(line for line in pattern.findall(data) if line.strip())


def _starts(pattern: re.Pattern, data: bytes) -> np.ndarray:
    return np.fromiter((m.start() for m in pattern.finditer(data)), np.int64)


def sniff(head: bytes, size: int) -> bool:
    return re.search(rb"(^|\n)\s*v\s", head[:512]) is not None


def decimals(V: np.ndarray) -> int:
    """Decimals that keep coordinates to 1e-10 of the mesh's extent (at least trimesh's 8)."""
    extent = float(np.ptp(V, axis=0).max()) if len(V) else 1.0
    return int(np.clip(np.ceil(10 - np.log10(max(extent, 1e-300))), 8, 20))


def _fmt(values: np.ndarray) -> bytes:
    return b" ".join(b"%.9g" % v for v in values)


_OBJ_LINE = re.compile(rb"(?:\A|(?<=[\r\n]))[ \t]*(v|vn|f)[ \t]")
"""The start of a ``v``, ``vn`` or ``f`` line (lines end with LF, CRLF or CR)."""
_THREE = re.compile(rb"[ \t]*(\S+)[ \t]+(\S+)[ \t]+([^\s]+)")
_LINE_END = re.compile(rb"[\r\n]")


class ObjAsset(FromPlan):
    """An OBJ file ready to take filtered vertices: each ``v`` line gets the filtered position of
    the cleaned vertex at its place (what follows x y z, colours, kept byte for byte), each ``vn``
    the normal of the cleaned vertex its first face corner uses; ``vt``, faces, groups,
    ``mtllib`` and ``usemtl`` lines and every other byte stay as they were.

    It holds the file and, per ``v`` and ``vn`` line, where its numbers are (arrays, not lines).

    Parameters
    ----------
    source : the OBJ's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    format = "obj"
    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        source = bytes(source)
        v_spans, vn_spans, positions = [], [], []
        vn_vertex: dict[int, int] = {}  # vn index -> the v index of the first corner using it
        has_normals = b"vn" in source
        try:
            for match in _OBJ_LINE.finditer(source):
                kind, at = match.group(1), match.end()
                if kind == b"f":
                    if has_normals:
                        end = _LINE_END.search(source, at)
                        for corner in source[at : end.start() if end else len(source)].split():
                            parts = corner.split(b"/")
                            if len(parts) == 3 and parts[2]:
                                v, vn = int(parts[0]), int(parts[2])
                                v = v - 1 if v > 0 else len(v_spans) + v
                                vn = vn - 1 if vn > 0 else len(vn_spans) + vn
                                vn_vertex.setdefault(vn, v)
                    continue
                three = _THREE.match(source, at)
                if three is None:
                    raise ValueError(f"a {kind.decode()} line with fewer than 3 numbers")
                if kind == b"v":
                    positions.append([float(three.group(i)) for i in (1, 2, 3)])
                    v_spans.append((match.start(1), three.end()))
                else:
                    vn_spans.append((match.start(1), three.end()))
        except ValueError as exc:
            raise AssetError(f"an OBJ line this writer cannot read: {exc}") from None
        if not positions:
            raise AssetError("the OBJ has no vertices")
        where = VertexLocator(cleaned).locate(np.asarray(positions))
        vertex = np.array([vn_vertex.get(i, -1) for i in range(len(vn_spans))], np.int64)
        arrays = {
            "v_spans": np.asarray(v_spans, np.int64).reshape(-1, 2),
            "where": where.astype(np.int32),
            "vn_spans": np.asarray(vn_spans, np.int64).reshape(-1, 2),
            "vn_vertex": vertex.astype(np.int32),
        }
        self._load(source, Plan("obj", {"notes": unused_notes(where)}, arrays), faces)

    def _load(self, source: bytes, plan: Plan, faces: np.ndarray) -> None:
        self.source = source
        self.plan = plan
        self.notes = list(plan.meta["notes"])
        self.faces = np.asarray(faces)
        self._where = plan.arrays["where"]

    @property
    def nbytes(self) -> int:
        """Memory held: the file and the spans of its v and vn lines."""
        return len(self.source) + self.plan.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        """The OBJ with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces)
        a = self.plan.arrays
        edits = []  # (start, stop, new bytes): "v x y z" and "vn x y z" replaced, the rest kept
        for (start, stop), where in zip(a["v_spans"].tolist(), self._where.tolist(), strict=True):
            if where >= 0:
                edits.append((start, stop, b"v " + _fmt(filtered[where])))
        for (start, stop), vertex in zip(a["vn_spans"].tolist(), a["vn_vertex"].tolist(), strict=True):
            if vertex >= 0 and self._where[vertex] >= 0:
                edits.append((start, stop, b"vn " + _fmt(normals[self._where[vertex]])))
        edits.sort()
        view = memoryview(self.source)
        pieces, kept_from = [], 0
        for start, stop, text in edits:
            pieces += [view[kept_from:start], text]
            kept_from = stop
        pieces.append(view[kept_from:])
        return b"".join(pieces)


_MORE_THAN_GEOMETRY = re.compile(rb"(?:\A|[\r\n])[ \t]*(vt|vn|mtllib|usemtl)[ \t]")


def declines(stream: BinaryIO, report: dict) -> str | None:
    """An OBJ is kept when it has UVs, normals or materials."""
    return None if _MORE_THAN_GEOMETRY.search(stream.read()) else ONLY_GEOMETRY


FORMATS.register(
    Format(
        "obj",
        rank=2,
        reader=Reader("obj", "Wavefront OBJ (text)", read, sniff, sniff_order=30),
        writer=ExportFormat(
            "obj", "model/obj", "Wavefront OBJ, text", trimesh_encoder("obj", digits=decimals)
        ),
        keeper=Keeper(ObjAsset, declines),
    )
)
