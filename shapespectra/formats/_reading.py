"""Reading a format: its :class:`Reader`, the :class:`Source` it reads and the :class:`RawMesh` it finds.

A reader has a one-line description, a way to recognise a file's first bytes, and
``read(source, limits)``, which checks what the file declares against the
:class:`~shapespectra.intake.limits.ReadLimits` before it parses anything and returns a
:class:`RawMesh` (vertices, and the faces as polygons: every reader's polygons are triangulated
alike afterwards, :mod:`shapespectra.intake.polygons`). A reader opens nothing but its
:class:`Source`: what a file refers to comes from ``source.files``
(:mod:`shapespectra.intake.files`). :func:`read_source` runs a reader and turns whatever a parser
raises into a :class:`~shapespectra.errors.MeshError` that says what is wrong.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from ..errors import MeshError
from ._table import Parts

if TYPE_CHECKING:
    from ..intake.files import Files
    from ..intake.limits import ReadLimits
    from ..intake.polygons import FaceList

HEAD_BYTES = 1 << 20
"""How much of a file is read to tell its format and check its header."""


@dataclass
class Source:
    """A file to read: a seekable binary stream, its size and first bytes, and what it may refer to.

    Attributes
    ----------
    stream : positioned anywhere; readers seek to 0
    size : its length in bytes
    head : its first :data:`HEAD_BYTES` (all of it when smaller)
    files : where the names it refers to are looked up (:mod:`shapespectra.intake.files`)
    """

    stream: BinaryIO
    size: int
    head: bytes
    files: Files

    @classmethod
    def of(cls, stream: BinaryIO, files: Files) -> Source:
        stream.seek(0)
        head = stream.read(HEAD_BYTES)
        size = stream.seek(0, io.SEEK_END)
        stream.seek(0)
        return cls(stream, size, head, files)

    @classmethod
    def of_bytes(cls, data: bytes, files: Files) -> Source:
        return cls.of(io.BytesIO(data), files)

    def data(self) -> bytes:
        """The whole file (for the text formats, which are parsed from memory)."""
        if self.size <= len(self.head):
            return self.head
        self.stream.seek(0)
        return self.stream.read()


@dataclass
class RawMesh:
    """What a reader found, before triangulation and cleaning.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : the polygons, ``(m, k)`` or :class:`~shapespectra.intake.polygons.Ragged`
    report : entries for the mesh's report (``format``, and a zip's ``zip_member``)
    """

    vertices: np.ndarray
    faces: FaceList
    report: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Reader:
    """How a format is read.

    Attributes
    ----------
    name : its format's name
    description : one line for listings and help
    read : ``read(source, limits)`` -> :class:`RawMesh`
    sniff : ``sniff(head, size)``: whether a file of ``size`` bytes starting ``head`` is one
    sniff_order : the order in which formats are tried when none is named (formats recognised
        by a magic number first, then by their structure, then by a guess)
    declared : ``declared(source)``: the ``(vertices, polygons)`` its header promises, or
        ``None``, to tell a truncated file apart from a malformed one
    """

    name: str
    description: str
    read: Callable[[Source, ReadLimits], RawMesh]
    sniff: Callable[[bytes, int], bool]
    sniff_order: int = 100
    declared: Callable[[Source], tuple[int, int] | None] | None = None


READERS: Parts[Reader] = Parts("reader")
"""The reader of every readable format, by name, in listing order (a view of :data:`FORMATS`)."""


def sniff_format(head: bytes, size: int | None = None) -> str | None:
    """The format of a file of ``size`` bytes (default ``len(head)``) that starts ``head``, or ``None``."""
    size = len(head) if size is None else size
    for reader in sorted(READERS.values(), key=lambda r: r.sniff_order):
        if reader.sniff(head, size):
            return reader.name
    return None


def resolve_format(format: str | None, source: Source) -> Reader:
    """The reader of the format named (any case, with or without its dot), else the sniffed one."""
    if format:
        name = format.lower().lstrip(".")
        if name not in READERS:
            raise MeshError(f"unknown mesh format {format!r}; use one of {', '.join(READERS)}")
        return READERS[name]
    name = sniff_format(source.head, source.size)
    if name is None:
        raise MeshError(f"cannot tell the mesh format from the content; name it, one of {', '.join(READERS)}")
    return READERS[name]


def read_source(source: Source, format: str | None, limits: ReadLimits) -> RawMesh:
    """The :class:`RawMesh` in ``source`` (its format named, or sniffed); every failure a
    :class:`~shapespectra.errors.MeshError` (a :class:`MemoryError` stays one)."""
    if source.size <= len(source.head) and not source.head.strip():
        raise MeshError("the file is empty")
    reader = resolve_format(format, source)
    declared = reader.declared(source) if reader.declared is not None else None
    try:
        raw = reader.read(source, limits)
    except (MeshError, MemoryError):
        raise
    except Exception as exc:  # the parsers raise anything from KeyError to struct.error
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, MeshError):
            raise cause from None
        reason = str(exc) or type(exc).__name__  # RecursionError and friends say nothing
        if declared is not None:
            reason = (
                f"it is truncated or malformed (its header declares {declared[0]:,} vertices and "
                f"{declared[1]:,} faces; the reader said: {reason})"
            )
        raise MeshError(f"cannot read the file as {reader.name.upper()}: {reason}") from exc
    # (a file without faces is a point cloud, refused as such by the cleaning)
    if (
        declared is not None
        and len(raw.faces)
        and (len(raw.vertices) < declared[0] or len(raw.faces) < declared[1])
    ):
        raise MeshError(
            f"the file is truncated: its header declares {declared[0]:,} vertices and {declared[1]:,} faces, "
            f"it holds {len(raw.vertices):,} and {len(raw.faces):,}"
        )
    raw.report.setdefault("format", reader.name)
    return raw
