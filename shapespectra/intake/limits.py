"""What a file may declare before it is expanded: the limits of one read, checked before the work.

A reader counts what a file declares (a PLY header's elements, an OBJ's ``v`` and ``f`` lines, a
glTF's nodes, instances and accessors, a zip's members and their unpacked sizes, an image's
pixels) and refuses past these limits before it parses or expands anything, so a small file
cannot make the reader build a large one. :class:`ReadLimits` holds them; the service fills one
from its settings (``service/settings.py``), whose defaults are the ones here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

from ..errors import MeshError

DEFAULT_MAX_VERTICES = 5_000_000
"""Vertex limit when none is given; ``SHAPESPECTRA_MAX_VERTICES`` overrides it."""

SOUP_CORNERS = 6
"""A triangle soup (STL) stores each corner: about 6 per vertex of a closed mesh. The vertex limit
applies after merging; before it, files with more than this many times the limit are refused."""

FACES_PER_VERTEX = 4
"""A closed mesh has about 2 faces per vertex; files with more faces than this many times the
vertex limit are refused before they are parsed."""

MAX_SCENE_DEPTH = 256
"""Deepest glTF node hierarchy read (a skeleton is tens of joints deep)."""


def max_vertices_default() -> int:
    return int(os.environ.get("SHAPESPECTRA_MAX_VERTICES", DEFAULT_MAX_VERTICES))


@dataclass(frozen=True)
class ReadLimits:
    """The limits of one read; every count is checked against what a file declares, before it
    is expanded.

    Attributes
    ----------
    max_vertices : vertices after merging (and :data:`SOUP_CORNERS` times that before, or
        :data:`FACES_PER_VERTEX` times that of faces)
    max_gltf_nodes : nodes of a glTF scene
    max_gltf_primitives : primitives its meshes declare
    max_gltf_instances : primitives as the scene places them (a mesh under k nodes counts k times)
    max_gltf_accessors : accessors it declares (its reader decodes every one)
    max_gltf_images : images it declares (each one's header is read)
    max_zip_members : members of a zip
    max_inflated_bytes : the members of a zip unpacked, all together; a glTF's accessors decoded
    max_image_pixels : width times height of any image a file carries (read from its header)
    max_faces_per_vertex : faces a vertex of the mesh once merged and its duplicate faces gone, on
        average (:func:`check_faces_per_vertex`)
    """

    max_vertices: int = field(default_factory=max_vertices_default)
    max_gltf_nodes: int = 10_000
    max_gltf_primitives: int = 10_000
    max_gltf_instances: int = 10_000
    max_gltf_accessors: int = 50_000
    max_gltf_images: int = 1_000
    max_zip_members: int = 1_000
    max_inflated_bytes: int = 1 << 30
    max_image_pixels: int = 16384 * 16384
    max_faces_per_vertex: float = 8.0

    @classmethod
    def of(cls, limits: ReadLimits | None = None, max_vertices: int | None = None) -> ReadLimits:
        """``limits`` (default ones when ``None``) with ``max_vertices`` in place, when given."""
        limits = cls() if limits is None else limits
        return limits if max_vertices is None else replace(limits, max_vertices=int(max_vertices))

    def check_declared(self, subject: str, vertices: int, faces: int = 0) -> None:
        """Refuse more than :data:`SOUP_CORNERS` x the vertex limit of unmerged vertices, or
        :data:`FACES_PER_VERTEX` x it of faces; ``subject`` says who counted (``"the file has"``)."""
        check_unmerged_count(subject, vertices, self.max_vertices, faces)

    def check_count(self, what: str, count: int, limit_name: str) -> None:
        """Refuse ``count`` of ``what`` past the limit ``limit_name`` (a field of this class)."""
        limit = getattr(self, limit_name)
        if count > limit:
            raise MeshError(
                f"the file declares {count:,} {what}, more than this reader's limit of {limit:,} "
                f"({limit_name.upper()})"
            )


def check_unmerged_count(subject: str, count: int, limit: int, faces: int = 0) -> None:
    """Refuse more than :data:`SOUP_CORNERS` x the vertex limit ``limit`` before merging (the
    limit applies after), or more than :data:`FACES_PER_VERTEX` x the limit of faces."""
    if count > SOUP_CORNERS * limit:
        raise MeshError(
            f"{subject} {count:,} vertices, more than {SOUP_CORNERS} x the limit of {limit:,} even "
            "before merging; decimate it first"
        )
    if faces > FACES_PER_VERTEX * limit:
        raise MeshError(
            f"{subject} {faces:,} faces, more than {FACES_PER_VERTEX} x the vertex limit of {limit:,}; "
            "decimate it first"
        )


def check_faces_per_vertex(vertices: int, faces: int, limit: float) -> None:
    """Refuse more than ``limit`` faces a vertex: a closed mesh has about 2 (a surface of genus
    g, 2 + 4g / vertices), while the triangles among a few vertices can be hundreds of thousands
    (every one of the 341,376 among 128), and the work of a decomposition, its bands on faces
    (ntv), each flow step's assembly, and the orientation of such a mesh's faces (15 s for
    those 128 vertices) grow with faces."""
    if faces > limit * vertices:
        raise MeshError(
            f"the mesh has {faces:,} faces on {vertices:,} vertices ({faces / vertices:,.1f} a vertex), more "
            f"than this reader's {limit:g} a vertex (MAX_FACES_PER_VERTEX): a closed mesh has about 2; "
            "remove the duplicate or overlapping faces"
        )
