"""STL: a triangle soup, binary (float32 corners, read straight into arrays) or ASCII; written
binary by trimesh's exporter. It holds nothing but geometry: nothing to keep."""

from __future__ import annotations

import io

from ..intake.limits import ReadLimits
from . import FORMATS, ExportFormat, Format, RawMesh, Reader, Source
from ._trimesh import arrays_of, loader_kwargs, trimesh_encoder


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


FORMATS.register(
    Format(
        "stl",
        rank=4,
        reader=Reader("stl", "STL, binary or ASCII triangle soup", read, sniff, sniff_order=20),
        writer=ExportFormat(
            "stl", "model/stl", "STL, binary triangle soup", trimesh_encoder("stl"), vertex_dtype="float32"
        ),
    )
)
