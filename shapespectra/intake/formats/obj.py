"""Wavefront OBJ: text; polygons of any size, ``v/vt/vn`` corners, negative (relative) indices."""

from __future__ import annotations

import io
import re

from ..limits import ReadLimits
from . import READERS, RawMesh, Reader, Source
from ._trimesh import scene_arrays


def read(source: Source, limits: ReadLimits) -> RawMesh:
    # trimesh's OBJ reader splits on single spaces: tabs and CR would lose every face.
    data = source.data().replace(b"\t", b" ").replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    lines = lambda tag: data.count(b"\n" + tag) + data.startswith(tag)  # noqa: E731
    limits.check_declared("the file has", lines(b"v "), faces=lines(b"f "))
    vertices, faces = scene_arrays(io.BytesIO(data), "obj", source.files)
    return RawMesh(vertices, faces)


def sniff(head: bytes, size: int) -> bool:
    return re.search(rb"(^|\n)\s*v\s", head[:512]) is not None


READERS.register(Reader("obj", "Wavefront OBJ (text)", read, sniff, rank=0, sniff_order=30))
