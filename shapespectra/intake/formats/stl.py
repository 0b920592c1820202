"""STL: a triangle soup, binary (float32 corners, read straight into arrays) or ASCII."""

from __future__ import annotations

import io

from ..limits import ReadLimits
from . import READERS, RawMesh, Reader, Source
from ._trimesh import arrays_of, loader_kwargs


def is_binary(head: bytes, size: int) -> bool:
    """A binary STL: an 80-byte header, a triangle count, 50 bytes a triangle, nothing more."""
    return len(head) >= 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little")


def read(source: Source, limits: ReadLimits) -> RawMesh:
    if is_binary(source.head, source.size):
        faces = int.from_bytes(source.head[80:84], "little")
        limits.check_declared("the file has", 3 * faces, faces=faces)
        source.stream.seek(0)
        stream = source.stream
    else:
        data = source.data()
        faces = data.count(b"facet normal")
        limits.check_declared("the file has", 3 * faces, faces=faces)
        stream = io.BytesIO(data)
    return RawMesh(*arrays_of(loader_kwargs(stream, "stl", source.files)))


def sniff(head: bytes, size: int) -> bool:
    return is_binary(head, size) or head[:512].lstrip().startswith(b"solid")


READERS.register(Reader("stl", "STL, binary or ASCII triangle soup", read, sniff, rank=2, sniff_order=20))
