"""OFF (Object File Format): text; faces of any size, the COFF, NOFF and STOFF variants (their
extra vertex columns ignored), per-face colours ignored, ``#`` comments."""

from __future__ import annotations

import re

import numpy as np

from ..errors import MeshError
from ..intake.limits import ReadLimits
from ..intake.polygons import Ragged
from . import FORMATS, Format, RawMesh, Reader, Source
from ._text_numbers import numbers_by_line

_KEYWORD = re.compile(rb"\s*(ST)?C?N?(?P<dim>4|n)?OFF(?![A-Za-z])")
_COMMENT = re.compile(rb"#[^\n]*")


def read(source: Source, limits: ReadLimits) -> RawMesh:
    text = _COMMENT.sub(b"", source.data())
    keyword = _KEYWORD.match(text)
    if keyword is None:
        raise MeshError("not an OFF file: it does not start with OFF")
    if keyword.group("dim"):
        raise MeshError("a 4D or nD OFF file: only 3D surfaces are read")
    body = text[keyword.end() :]
    if body.lstrip().startswith(b"BINARY"):
        raise MeshError("a binary OFF file: only ASCII OFF is read; convert it to PLY or OBJ")
    values, first, count = numbers_by_line(
        body, "the OFF file holds something that is not a number after its header"
    )
    if len(first) == 0 or count[0] < 2:
        raise MeshError("the OFF file has no vertex and face counts after OFF")
    nv, nf = (_whole(values[first[0] + i], "the vertex and face counts") for i in (0, 1))
    limits.check_declared("the OFF header declares", nv, faces=nf)
    if len(first) < 1 + nv + nf:
        raise MeshError(
            f"the file is truncated: its header declares {nv:,} vertices and {nf:,} faces, "
            f"it holds {max(len(first) - 1, 0):,} lines of them"
        )
    vertex_first, vertex_count = first[1 : 1 + nv], count[1 : 1 + nv]
    if np.any(vertex_count < 3):
        line = int(np.argmax(vertex_count < 3))
        raise MeshError(f"vertex {line} of the OFF file has fewer than 3 coordinates")
    vertices = values[vertex_first[:, None] + np.arange(3)]
    face_first, face_count = first[1 + nv : 1 + nv + nf], count[1 + nv : 1 + nv + nf]
    sizes = values[face_first]
    if np.any(sizes != np.round(sizes)) or np.any(sizes < 0) or np.any(sizes + 1 > face_count):
        bad = int(np.argmax((sizes != np.round(sizes)) | (sizes < 0) | (sizes + 1 > face_count)))
        raise MeshError(f"face {bad} of the OFF file does not list as many vertices as it says it has")
    sizes = sizes.astype(np.int64)
    starts = np.repeat(face_first + 1, sizes)
    within = np.arange(len(starts)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    return RawMesh(vertices, Ragged(values[starts + within], sizes))


def _whole(value: float, what: str) -> int:
    if value != round(value) or value < 0:
        raise MeshError(f"{what} of the OFF file must be whole numbers, got {value:g}")
    return int(value)


def declared(source: Source) -> tuple[int, int] | None:
    """(vertices, faces) the header declares."""
    head = _COMMENT.sub(b"", source.head[:4096])
    keyword = _KEYWORD.match(head)
    numbers = re.match(rb"\s*(\d+)\s+(\d+)", head[keyword.end() :]) if keyword else None
    return (int(numbers[1]), int(numbers[2])) if numbers else None


def sniff(head: bytes, size: int) -> bool:
    return _KEYWORD.match(head[:512]) is not None


FORMATS.register(
    Format(
        "off",
        rank=5,
        reader=Reader(
            "off", "OFF (Object File Format), ASCII", read, sniff, sniff_order=10, declared=declared
        ),
        not_kept="an OFF file's colours, if any, are not kept: results are bare geometry",
    )
)
