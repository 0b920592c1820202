"""Mesh intake: read a file of any registered format, triangulate it, clean it, hash it.

One path for every format and every caller (the library, the command line, the service's
upload readers):

1. the source (a path, bytes or a binary stream) becomes a :class:`shapespectra.formats.Source`; what the
   file may refer to is only what it carries (:mod:`.files`): a path's own folder for a path the
   caller named, nothing outside bytes or a stream, the other members of a zip;
2. its reader (:data:`shapespectra.formats.READERS`, one module per format) checks what it declares against
   the :class:`~.limits.ReadLimits` and returns vertices and polygons;
3. every polygon becomes triangles the same way, by its shape (:func:`~.polygons.triangulate`);
4. the mesh is cleaned and hashed (:mod:`.cleaning`, :mod:`.mesh`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..errors import MeshError
from ..formats import RawMesh, Source, read_source
from .cleaning import as_mesh, clean_mesh
from .files import DirectoryFiles, NoFiles
from .limits import DEFAULT_MAX_VERTICES, ReadLimits, max_vertices_default
from .mesh import CLEANING_STEPS, Mesh, cleaned_counts, geometry_hash, triangle_areas
from .polygons import Ragged, triangulate
from .up_axis import guess_up_axis

SourceLike = str | os.PathLike | bytes | bytearray | memoryview | BinaryIO

__all__ = [
    "CLEANING_STEPS",
    "DEFAULT_MAX_VERTICES",
    "Mesh",
    "Ragged",
    "ReadLimits",
    "as_mesh",
    "clean_mesh",
    "cleaned_counts",
    "geometry_hash",
    "guess_up_axis",
    "load_mesh",
    "max_vertices_default",
    "read_arrays",
    "read_raw",
    "triangle_areas",
    "triangulate",
]


def load_mesh(
    source: SourceLike,
    format: str | None = None,
    max_vertices: int | None = None,
    limits: ReadLimits | None = None,
) -> Mesh:
    """Read, triangulate, check and clean a mesh.

    Binary PLY, binary STL and GLB are read from the file straight into arrays, so reading a
    large file costs about the size of its arrays in memory, not the size of the file on top;
    the text formats (OBJ, OFF, ASCII PLY and STL, glTF) are read whole.

    Parameters
    ----------
    source : a path, the file's bytes, or a seekable binary file object (read from its start)
    format : a readable format's name (:data:`shapespectra.formats.READERS`); default from the path's suffix, or sniffed from the content
    max_vertices : refuse meshes with more vertices (default :data:`DEFAULT_MAX_VERTICES`)
    limits : the other limits of the read (:class:`ReadLimits`; ``max_vertices`` wins over its own)

    Returns
    -------
    Mesh

    Raises
    ------
    MeshError
        unreadable file, unknown format, a file past the limits, no faces, non-finite
        coordinates, face indices out of range, fewer than 4 vertices, more than ``max_vertices``,
        more faces a vertex than ``limits`` allow.
    """
    limits = ReadLimits.of(limits, max_vertices)
    raw = read_raw(source, format, limits)
    faces, counts = triangulate(raw.faces, raw.vertices)
    return clean_mesh(
        raw.vertices,
        faces,
        max_vertices=limits.max_vertices,
        report={**raw.report, **counts},
        max_faces_per_vertex=limits.max_faces_per_vertex,
    )


def read_raw(source: SourceLike, format: str | None = None, limits: ReadLimits | None = None) -> RawMesh:
    """What a file holds, before triangulation and cleaning (steps 1 and 2 of the module docstring)."""
    limits = ReadLimits.of(limits)
    if isinstance(source, (bytes, bytearray, memoryview)):
        return read_source(Source.of_bytes(bytes(source), NoFiles()), format, limits)
    if hasattr(source, "read"):
        return read_source(Source.of(source, NoFiles()), format, limits)
    path = Path(source)
    if format is None:
        format = path.suffix.lstrip(".").lower() or None
    try:
        with path.open("rb") as stream:
            return read_source(Source.of(stream, DirectoryFiles(path.resolve().parent)), format, limits)
    except OSError as exc:
        raise MeshError(f"cannot read {path}: {exc.strerror}") from exc


def read_arrays(
    source: SourceLike, format: str | None = None, max_vertices: int | None = None
) -> tuple[np.ndarray, np.ndarray, str]:
    """The vertices ``(n, 3)`` and triangles ``(m, 3)`` a file holds, before any cleaning, and its format."""
    raw = read_raw(source, format, ReadLimits.of(None, max_vertices))
    return raw.vertices, triangulate(raw.faces, raw.vertices)[0], raw.report["format"]
