"""Mesh file formats: one module per format, one table, :data:`FORMATS`.

A format's module registers one :class:`Format`: how an upload in it is recognised and read
(its :class:`Reader`), how a result is written in it and in which encodings (its
:class:`ExportFormat`), and where it applies, how an upload in it is written back whole with
filtered positions, its materials, textures and layout kept (its :class:`Keeper`, whose writer
shares :mod:`shapespectra.assets`). Intake, export, the kept assets, the service's output rule
and ``/v1/formats``, the web page's accept list and the command line's help all read this table:
adding a format is one module here (trimesh's ``exchange`` model). GLB and glTF are one package,
:mod:`.gltf`, with the GLB container in one module (:mod:`.gltf.container`).

:data:`READERS`, :data:`EXPORT_FORMATS` and :data:`KEEPERS` are views of the table: the formats
that have each part, that part by name.

>>> from shapespectra.formats import EXPORT_FORMATS, FORMATS, READERS
>>> list(FORMATS)
['glb', 'gltf', 'obj', 'ply', 'stl', 'off', 'zip', 'json']
>>> list(READERS), list(EXPORT_FORMATS)
(['glb', 'gltf', 'obj', 'ply', 'stl', 'off', 'zip'], ['glb', 'obj', 'ply', 'stl', 'json'])
"""

from __future__ import annotations

from ._keeping import KEEPERS, Keeper, asset_from_plan, examine, not_kept
from ._reading import HEAD_BYTES, READERS, RawMesh, Reader, Source, read_source, resolve_format, sniff_format
from ._table import FORMATS, ONLY_GEOMETRY, Format, Parts
from ._writing import EXPORT_FORMATS, ExportFormat, MeshEncoder, export_mesh, mesh_encoder, write_mesh

__all__ = [
    "EXPORT_FORMATS",
    "FORMATS",
    "HEAD_BYTES",
    "KEEPERS",
    "ONLY_GEOMETRY",
    "READERS",
    "ExportFormat",
    "Format",
    "Keeper",
    "MeshEncoder",
    "Parts",
    "RawMesh",
    "Reader",
    "Source",
    "asset_from_plan",
    "examine",
    "export_mesh",
    "mesh_encoder",
    "not_kept",
    "read_source",
    "resolve_format",
    "sniff_format",
    "write_mesh",
]

FORMATS.discover(__name__)
