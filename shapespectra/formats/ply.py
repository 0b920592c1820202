"""PLY: ASCII or binary; faces of any size, mixed in one file, and triangle strips (``element
tristrips``, ``-1`` restarting a strip).

Binary files are read here, from the stream straight into arrays: the vertex element's rows as
a record array (only x, y, z taken), each list element in one pass over its bytes (at once when
every list has the same length, as in a file of triangles or of quads; record by record when
they differ, as in a file of triangles, quads and n-gons, which trimesh's binary reader cannot
read). ASCII files go through trimesh's reader, their polygons taken as the file lists them
(:func:`_ascii_polygons`).

Written by trimesh's exporter (binary little-endian, float32 positions); an upload with vertex
properties beyond x, y, z or elements beyond vertices and faces is kept (:class:`PlyAsset`).
"""

from __future__ import annotations

import io
import re
import struct
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

from ..assets import AssetError, FromPlan, Plan, VertexLocator, unused_notes
from ..errors import MeshError, ShapeSpectraError
from ..intake.limits import ReadLimits
from ..intake.polygons import Ragged, strip_triangles, triangulate
from ..operators import vertex_normals
from . import FORMATS, ONLY_GEOMETRY, ExportFormat, Format, Keeper, RawMesh, Reader, Source
from ._trimesh import arrays_of, loader_kwargs, trimesh_encoder

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
"""PLY's scalar types as NumPy's (without byte order)."""

_ELEMENT = re.compile(rb"^element\s+(\w+)\s+(\d+)", re.MULTILINE)
INDEX_LISTS = ("vertex_indices", "vertex_index")
"""The names files give the list of a face's (or strip's) vertices."""


@dataclass(frozen=True)
class Property:
    """A property of an element: its name, its type, and for a list the type of its count."""

    name: str
    kind: str
    count_kind: str | None = None


@dataclass(frozen=True)
class Element:
    name: str
    count: int
    properties: tuple[Property, ...]


@dataclass(frozen=True)
class Header:
    """A PLY header: its encoding (``ascii``, ``binary_little_endian``, ``binary_big_endian``),
    its elements in order, and where the body starts."""

    encoding: str
    elements: tuple[Element, ...]
    body_start: int

    def element(self, name: str) -> Element | None:
        return next((e for e in self.elements if e.name == name), None)


def header(head: bytes) -> bytes | None:
    """A PLY file's header, up to ``end_header``; ``None`` without one."""
    end = head.find(b"end_header")
    return None if end < 0 else head[:end]


def elements(head: bytes) -> dict[str, int]:
    """Element counts a PLY header declares: ``{"vertex": n, "face": m, ...}``."""
    return {name.decode(): int(count) for name, count in _ELEMENT.findall(header(head) or b"")}


def parse_header(head: bytes) -> Header:
    """The header of a PLY file starting ``head``; raises :class:`MeshError` for none or a malformed one."""
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise MeshError("not a PLY file: no end_header line")
    newline = head.find(b"\n", end)
    body_start = len(head) if newline < 0 else newline + 1
    encoding, found = "", []
    for line in head[:end].decode("ascii", "replace").splitlines():
        words = line.split()
        if words[:1] == ["format"] and len(words) >= 2:
            encoding = words[1]
        elif words[:1] == ["element"] and len(words) >= 3 and words[2].isdigit():
            found.append((words[1], int(words[2]), []))
        elif words[:1] == ["property"] and found:
            if len(words) >= 5 and words[1] == "list":
                found[-1][2].append(Property(words[4], words[3], words[2]))
            elif len(words) >= 3:
                found[-1][2].append(Property(words[2], words[1]))
    for name, _, properties in found:
        for p in properties:
            if p.kind not in PLY_TYPES or (p.count_kind is not None and p.count_kind not in PLY_TYPES):
                raise MeshError(f"the PLY's {name} element has a property {p.name!r} of an unknown type")
    return Header(encoding, tuple(Element(n, c, tuple(p)) for n, c, p in found), body_start)


def is_binary(head: bytes) -> bool:
    return b"format binary" in (header(head) or b"")


def read(source: Source, limits: ReadLimits) -> RawMesh:
    if header(source.head) is None:
        raise MeshError("not a PLY file: no end_header line")
    counts = elements(source.head)
    faces, strips = counts.get("face", 0), counts.get("tristrips", 0)
    limits.check_declared("the PLY header declares", counts.get("vertex", 0), faces=faces + strips)
    if is_binary(source.head):
        vertices, polygons, strip_lists = _read_binary(source, parse_header(source.head))
    else:
        kwargs = loader_kwargs(io.BytesIO(source.data()), "ply", source.files)
        vertices, polygons = arrays_of(kwargs)
        raw = (kwargs.get("metadata") or {}).get("_ply_raw", {})
        polygons = _ascii_polygons(raw.get("face", {}).get("data"), polygons)
        strip_lists = _ascii_strips(raw.get("tristrips", {}).get("data")) if strips else None
    if strip_lists is not None:
        triangles = strip_triangles(strip_lists)
        limits.check_declared("the PLY's triangle strips hold", 0, faces=len(triangles))
        if len(polygons):
            triangles = np.concatenate([triangulate(polygons, vertices)[0], triangles])
        polygons = triangles
    return RawMesh(vertices, polygons)


def _read_binary(source: Source, head: Header) -> tuple[np.ndarray, np.ndarray | Ragged, np.ndarray | None]:
    """Vertices, faces and the strips (one after the other, ``-1`` between) of a binary PLY."""
    order = "<" if head.encoding == "binary_little_endian" else ">"
    if head.encoding not in ("binary_little_endian", "binary_big_endian"):
        raise MeshError(f"unknown PLY encoding {head.encoding!r}")
    stream = source.stream
    stream.seek(head.body_start)
    vertices = np.zeros((0, 3))
    faces: np.ndarray | Ragged = np.zeros((0, 3), np.int64)
    strips = None
    rest, offset = None, 0  # once a list element is met: the rest of the body, and where in it
    for element in head.elements:
        if any(p.count_kind for p in element.properties):
            lists = _uniform_lists(stream, element, order) if rest is None else UNREAD
            if lists is UNREAD:  # lists of differing lengths: the rest of the body, record by record
                if rest is None:
                    rest, offset = stream.read(), 0
                lists, offset = _list_element(rest, offset, element, order)
            if element.name == "face" and lists is not None:
                faces = lists
            elif element.name == "tristrips" and lists is not None:
                strips = _restarted(lists)
            continue
        dtype = np.dtype([(p.name, order + PLY_TYPES[p.kind]) for p in element.properties])
        size = element.count * dtype.itemsize
        if rest is None:
            if element.name != "vertex":
                stream.seek(size, io.SEEK_CUR)
                continue
            data = stream.read(size)
        else:
            data, offset = rest[offset : offset + size], offset + size
        if len(data) < size:
            raise _truncated(element)
        if element.name == "vertex":
            if not {"x", "y", "z"} <= set(dtype.names or ()):
                raise MeshError("the PLY's vertices have no x, y, z")
            table = np.frombuffer(data, dtype, element.count)
            vertices = np.empty((element.count, 3))
            with np.errstate(invalid="ignore", over="ignore"):  # non-finite values: refused by the cleaning
                for k, c in enumerate("xyz"):
                    vertices[:, k] = table[c]
    return vertices, faces, strips


def _truncated(element: Element) -> MeshError:
    return MeshError(f"the file is truncated: it ends inside its {element.count:,} {element.name} records")


UNREAD = object()
"""What :func:`_uniform_lists` answers for an element whose lists are not all of one length."""


def _uniform_lists(stream, element: Element, order: str):
    """The vertex lists of a list element at the stream's position when it has one list property
    and every record has the length of the first: its records read at once, the lists ``(m, k)``
    a view of their bytes (``None`` for an element without vertex lists); else :data:`UNREAD`,
    the stream back where it was."""
    start = stream.tell()
    lists = [i for i, p in enumerate(element.properties) if p.count_kind]
    if len(lists) != 1 or element.count == 0:
        return UNREAD
    i = lists[0]
    p = element.properties[i]
    sizes = [np.dtype(PLY_TYPES[q.kind]).itemsize for q in element.properties]
    count_dtype = np.dtype(order + PLY_TYPES[p.count_kind])
    before = sum(sizes[:i])
    first = stream.read(before + count_dtype.itemsize)
    if len(first) == before + count_dtype.itemsize:
        k = int(np.frombuffer(first, count_dtype, 1, before)[0])
        record = before + count_dtype.itemsize + k * sizes[i] + sum(sizes[i + 1 :])
        stream.seek(start)
        data = stream.read(element.count * record) if k >= 0 else b""
        if len(data) == element.count * record:
            counts = np.ndarray((element.count,), count_dtype, data, before, (record,))
            if np.all(counts == k):
                if p.name not in INDEX_LISTS:
                    return None
                item = np.dtype(order + PLY_TYPES[p.kind])
                offset = before + count_dtype.itemsize
                return np.ndarray((element.count, k), item, data, offset, (record, item.itemsize))
    stream.seek(start)
    return UNREAD


def _list_element(buffer: bytes, offset: int, element: Element, order: str) -> tuple[Ragged | None, int]:
    """The vertex lists of a list element of ``buffer`` at ``offset``, record by record (lists of
    differing lengths, as in a file of triangles, quads and n-gons; ``None`` for an element
    without vertex lists), and where the element ends."""
    sizes = [np.dtype(PLY_TYPES[p.kind]).itemsize for p in element.properties]
    count_sizes = [
        np.dtype(PLY_TYPES[p.count_kind]).itemsize if p.count_kind else 0 for p in element.properties
    ]
    wanted = next(
        (i for i, p in enumerate(element.properties) if p.name in INDEX_LISTS and p.count_kind), None
    )
    m = element.count
    # each record holds at least its scalars and its lists' counts: an element the header declares
    # more records of than the rest of the file can hold (one of a name the limits do not count)
    # is refused before its tables are made or its records walked
    least = sum(count_sizes[i] if p.count_kind else sizes[i] for i, p in enumerate(element.properties))
    if m * max(least, 1) > len(buffer) - offset:
        raise _truncated(element)
    starts, lengths = np.zeros(m, np.int64), np.zeros(m, np.int64)  # where each list's items are
    unpack = [
        struct.Struct(order + np.dtype(PLY_TYPES[p.count_kind]).char).unpack_from if p.count_kind else None
        for p in element.properties
    ]
    for r in range(m):
        for i, p in enumerate(element.properties):
            if p.count_kind is None:
                offset += sizes[i]
                continue
            if offset + count_sizes[i] > len(buffer):
                raise _truncated(element)
            k = int(unpack[i](buffer, offset)[0])
            if k < 0:
                raise MeshError(f"a list of the PLY's {element.name} element has a negative length")
            offset += count_sizes[i]
            if i == wanted:
                starts[r], lengths[r] = offset, k
            offset += k * sizes[i]
        if offset > len(buffer):
            raise _truncated(element)
    if wanted is None:
        return None, offset
    item = np.dtype(order + PLY_TYPES[element.properties[wanted].kind])
    # every item's bytes gathered at once (the lists' starts are not aligned to the item size)
    within = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    positions = np.repeat(starts, lengths) + within * item.itemsize
    raw = np.frombuffer(buffer, np.uint8)
    corners = raw[positions[:, None] + np.arange(item.itemsize)].view(item).ravel().astype(np.int64)
    return Ragged(corners, lengths), offset


def _restarted(lists: np.ndarray | Ragged) -> np.ndarray:
    """Strips ``(m, k)`` or :class:`Ragged`, one after the other with ``-1`` between them."""
    if isinstance(lists, Ragged):
        ends = np.cumsum(lists.sizes)
        return np.insert(lists.corners, ends, -1)
    return np.concatenate([lists, -np.ones((len(lists), 1), lists.dtype)], axis=1).ravel()


def _ascii_polygons(data, parsed: np.ndarray) -> np.ndarray | Ragged:
    """The polygons of an ASCII ``face`` element as the file has them: trimesh's parser fans
    polygons of mixed sizes from their first corners itself (``parsed``), which is wrong for a
    concave one; its raw lists (``data``, a dict of the element's properties) are cut here by
    their shape as every reader's are. ``parsed`` when the parser kept no vertex lists."""
    column = (
        next((data[name] for name in INDEX_LISTS if name in data), None) if isinstance(data, dict) else None
    )
    if column is None:
        return parsed
    if isinstance(column, np.ndarray) and column.dtype != object and column.ndim == 2:
        return column
    return Ragged.of([np.asarray(row).ravel() for row in column])


def _ascii_strips(data) -> np.ndarray:
    """The strips of an ASCII ``tristrips`` element as trimesh's parser leaves them (a dict of
    a list property), one after the other with ``-1`` between them."""
    column = next(iter(data.values()), None) if isinstance(data, dict) else None
    if column is None:
        raise MeshError("the PLY declares triangle strips but holds no list of their vertex indices")
    if isinstance(column, np.ndarray) and column.dtype != object and column.ndim == 2:
        return _restarted(column.astype(np.int64))
    return _restarted(Ragged.of([np.asarray(row).ravel() for row in column]))


def declared(source: Source) -> tuple[int, int] | None:
    """(vertices, faces) an ASCII PLY header declares (binary ones are read by their counts)."""
    if header(source.head) is None or b"format ascii" not in header(source.head):
        return None
    counts = elements(source.head)
    return counts.get("vertex", 0), counts.get("face", 0)


def sniff(head: bytes, size: int) -> bool:
    return head.startswith(b"ply")


class PlyAsset(FromPlan):
    """A PLY file ready to take filtered vertices: ``x y z`` (and ``nx ny nz``, recomputed) of its
    vertex element rewritten in place; colours, other vertex properties, faces and other elements
    stay as they were, byte for byte. The vertex element must come first and hold no lists.

    Parameters
    ----------
    source : the PLY's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    format = "ply"
    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        source = bytes(source)
        self._load(source, Plan("ply", {"notes": []}, {}), faces)
        if self.encoding == "ascii":
            rows = source[self.body_start :].split(b"\n", self.count)[: self.count]
            if len(rows) < self.count:
                raise AssetError("the PLY is shorter than its vertex element")
            columns = [self.names.index(c) for c in "xyz"]
            positions = np.array([[float(row.split()[c]) for c in columns] for row in rows])
        else:
            table = np.frombuffer(source, self.dtype, self.count, self.body_start)
            positions = np.stack([table[c].astype(np.float64) for c in "xyz"], axis=1)
        where = VertexLocator(cleaned).locate(positions)
        self.notes = unused_notes(where)
        self.plan = Plan("ply", {"notes": self.notes}, {"where": where.astype(np.int32)})
        self._where = self.plan.arrays["where"]

    def _load(self, source: bytes, plan: Plan, faces: np.ndarray) -> None:
        try:
            header = parse_header(source[: source.find(b"end_header") + 64])
        except ShapeSpectraError as exc:
            raise AssetError(str(exc)) from None
        if not header.elements or header.elements[0].name != "vertex":
            raise AssetError("the PLY's first element is not its vertices")
        vertex = header.elements[0]
        if any(p.count_kind for p in vertex.properties):
            raise AssetError("the PLY's vertex element holds lists")
        self.names = [p.name for p in vertex.properties]
        if not {"x", "y", "z"} <= set(self.names):
            raise AssetError("the PLY's vertices have no x, y, z")
        self.encoding, self.count, self.body_start = header.encoding, vertex.count, header.body_start
        if self.encoding in ("binary_little_endian", "binary_big_endian"):
            order = "<" if self.encoding == "binary_little_endian" else ">"
            self.dtype = np.dtype([(p.name, order + PLY_TYPES[p.kind]) for p in vertex.properties])
            if self.body_start + self.count * self.dtype.itemsize > len(source):
                raise AssetError("the PLY is shorter than its vertex element")
        elif self.encoding != "ascii":
            raise AssetError(f"unknown PLY encoding {self.encoding!r}")
        self.source = source
        self.plan = plan
        self.notes = list(plan.meta["notes"])
        self.faces = np.asarray(faces)
        self._where = plan.arrays.get("where")

    @property
    def nbytes(self) -> int:
        return len(self.source) + self.plan.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        """The PLY with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        filtered = np.asarray(filtered, np.float64)
        normals = vertex_normals(filtered, self.faces) if "nx" in self.names else None
        found = self._where >= 0
        at = np.where(found, self._where, 0)
        if self.encoding == "ascii":
            body = self.source[self.body_start :].split(b"\n", self.count)
            rows, rest = body[: self.count], body[self.count :]
            columns = {c: self.names.index(c) for c in ("x", "y", "z", "nx", "ny", "nz") if c in self.names}
            for i in np.nonzero(found)[0]:
                words = rows[i].split()
                for k, c in enumerate("xyz"):
                    words[columns[c]] = b"%.9g" % filtered[at[i], k]
                if normals is not None:
                    for k, c in enumerate(("nx", "ny", "nz")):
                        words[columns[c]] = b"%.9g" % normals[at[i], k]
                rows[i] = b" ".join(words) + (b"\r" if rows[i].endswith(b"\r") else b"")
            return self.source[: self.body_start] + b"\n".join(rows + rest)
        out = bytearray(self.source)
        table = np.ndarray((self.count,), self.dtype, out, self.body_start)
        for k, c in enumerate("xyz"):
            table[c][found] = filtered[at[found], k]
        if normals is not None:
            for k, c in enumerate(("nx", "ny", "nz")):
                if c in self.names:
                    table[c][found] = normals[at[found], k]
        return bytes(out)


def declines(stream: BinaryIO, report: dict) -> str | None:
    """A PLY is kept when its header (in its first MiB) declares vertex properties beyond x, y, z
    or elements beyond vertices and faces."""
    head = stream.read(1 << 20)
    lines = bytes(head[: max(head.find(b"end_header"), 0)]).decode("ascii", "replace").splitlines()
    elements, extra = [], False
    for line in lines:
        words = line.split()
        if words[:1] == ["element"]:
            elements.append(words[1])
        elif words[:1] == ["property"] and elements and elements[-1] == "vertex":
            extra |= words[-1] not in ("x", "y", "z")
    return None if extra or any(e not in ("vertex", "face") for e in elements) else ONLY_GEOMETRY


FORMATS.register(
    Format(
        "ply",
        rank=3,
        reader=Reader(
            "ply",
            "PLY, ASCII or binary (faces of any size, triangle strips)",
            read,
            sniff,
            sniff_order=0,
            declared=declared,
        ),
        writer=ExportFormat(
            "ply",
            "application/x-ply",
            "Stanford PLY, binary, float32",
            trimesh_encoder("ply"),
            vertex_dtype="float32",
        ),
        keeper=Keeper(PlyAsset, declines),
    )
)
