"""Assets kept whole: the filtered shape written back into the file it came from.

The flow runs on the cleaned mesh, whose vertices were merged by position
(:mod:`.intake.mesh`): UV, colour and normal seams split one surface point into several
vertices of a file, and the flow must not tear them apart. An asset, the uploaded file itself,
keeps everything else: its vertex layout, its materials and textures, its nodes. Its writer moves
each of the file's own vertices to the filtered position of the cleaned vertex at its place (the
merge is by position, so every vertex of the file finds the one it was merged into,
:class:`VertexLocator`, and the vertices of a seam move together), recomputes the normals and
leaves every other byte as it was.

The writers are their formats' (:mod:`.formats`: a format's ``keeper``, in the format's module:
GLB, OBJ, PLY, a zip of an OBJ with its MTL and textures); this module holds what they share.
Reading a file is done once, where the upload is read (:func:`.formats.examine`): what the
writer learnt (where each file vertex goes, where its numbers are) is its :class:`Plan`, kept
beside the file, and :func:`.formats.asset_from_plan` makes a writer of the two without reading
the file's geometry again: the process that writes results (the API's re-filters) never parses
an upload. Each writer's ``nbytes`` is the memory it holds: the file, its parsed JSON, the plan's
arrays. What cannot be kept is said in a writer's ``notes``, and a file that cannot be kept at
all raises :class:`AssetError` (the caller writes bare geometry instead).
"""

from __future__ import annotations

import json
import struct
import sys
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .errors import ShapeSpectraError


class AssetError(ShapeSpectraError):
    """An asset that cannot be written back with its own layout."""


@dataclass
class Plan:
    """What a writer learnt of a file when it read it, so that it writes the file again, in
    another process, without reading it a second time (no parsing, no vertex search).

    Attributes
    ----------
    format : the writer's format (a name in :data:`.formats.FORMATS` with a keeper)
    meta : JSON-able facts (offsets, accessor indices, notes)
    arrays : named integer arrays (where each file vertex goes, line spans)
    """

    format: str
    meta: dict
    arrays: dict[str, np.ndarray]

    def to_bytes(self) -> bytes:
        """A JSON header (its length first, 4 bytes) and the arrays' raw little-endian bytes."""
        header = {
            "format": self.format,
            "meta": self.meta,
            "arrays": [[name, a.dtype.str, list(a.shape)] for name, a in self.arrays.items()],
        }
        text = json.dumps(header).encode()
        blobs = [np.ascontiguousarray(a, a.dtype.newbyteorder("<")).tobytes() for a in self.arrays.values()]
        return struct.pack("<I", len(text)) + text + b"".join(blobs)

    @classmethod
    def from_bytes(cls, data: bytes) -> Plan:
        (length,) = struct.unpack_from("<I", data, 0)
        header = json.loads(bytes(data[4 : 4 + length]))
        arrays, offset = {}, 4 + length
        for name, dtype, shape in header["arrays"]:
            dtype = np.dtype(dtype).newbyteorder("<")
            count = int(np.prod(shape))
            arrays[name] = np.frombuffer(data, dtype, count, offset).reshape(shape)
            offset += count * dtype.itemsize
        return cls(header["format"], header["meta"], arrays)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.arrays.values())


def object_nbytes(value) -> int:
    """Memory a tree of Python objects holds (dicts, lists and tuples of strings, bytes and
    numbers: a parsed JSON document, a table of records)."""
    total, stack = 0, [value]
    while stack:
        item = stack.pop()
        total += sys.getsizeof(item)
        if isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, (list, tuple)):
            stack.extend(item)
    return total


LOCATE_TOLERANCE = 1e-6
"""A file's vertex is at a cleaned vertex within this fraction of the mesh's extent: a reader
applying node transforms in float32 lands a few ulps of float32 away from where this module does."""


class VertexLocator:
    """Finds the cleaned vertex at each position of the file's own vertices.

    Parameters
    ----------
    cleaned : (n, 3) the cleaned mesh's vertices
    """

    def __init__(self, cleaned: np.ndarray):
        from scipy.spatial import cKDTree

        cleaned = np.asarray(cleaned, np.float64)
        self.tolerance = LOCATE_TOLERANCE * float(np.ptp(cleaned, axis=0).max())
        self._tree = cKDTree(cleaned)

    def locate(self, points: np.ndarray) -> np.ndarray:
        """The cleaned vertex at each of ``points`` ``(k, 3)``, ``(k,)`` int, -1 where there is none
        (a vertex no face used, dropped at intake)."""
        distance, index = self._tree.query(np.asarray(points, np.float64), k=1)
        return np.where(distance <= self.tolerance, index, -1)


class FromPlan:
    """A writer that its plan and the file make again: ``_load(source, plan, faces)`` is all it needs."""

    @classmethod
    def from_plan(cls, source: bytes, plan: Plan, faces: np.ndarray):
        asset = cls.__new__(cls)
        asset._load(bytes(source), plan, faces)
        return asset


def unused_notes(where: np.ndarray) -> list[str]:
    """The note on a file's vertices no face uses (``where`` ``-1``: dropped at intake, kept as they are)."""
    missing = int((where < 0).sum())
    return [f"{missing} vertices no face uses: kept"] if missing else []


class KeptAsset(Protocol):
    """An upload read by its format's writer, ready to take filtered positions."""

    format: str
    notes: list[str]
    plan: Plan
    scene_meshes: int
    """How many meshes the file's scene holds (a GLB may hold several; the others one)."""

    @property
    def nbytes(self) -> int: ...

    def write(self, filtered: np.ndarray) -> bytes:
        """The file with the filtered cleaned vertices ``filtered`` ``(n, 3)``."""
        ...
