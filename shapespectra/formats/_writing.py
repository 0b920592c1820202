"""Writing a format: its :class:`ExportFormat`, and :func:`export_mesh` for every caller.

A writer has a media type and an ``encoder(faces)`` that prepares what depends on the faces once
and returns ``encode(vertices)`` (a re-filter encodes many vertex sets of one face list); a format
with encodings other than its plain one (GLB: ``"quantize"``, ``"meshopt"``) lists them in
``compressions`` and takes ``encoder(faces, compress)``. The command line, the library and every
route of the service write through :func:`export_mesh` or :func:`mesh_encoder`.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ._table import Parts

MeshEncoder = Callable[[np.ndarray], bytes]
"""``encode(vertices)``: file bytes of vertices ``(n, 3)`` with the faces it was made for."""


@dataclass(frozen=True)
class ExportFormat:
    """How a format is written.

    Attributes
    ----------
    name : its format's name
    media_type : its HTTP content type
    description : one line for listings and help
    encoder : ``encoder(faces)`` for faces ``(m, 3)`` -> a :data:`MeshEncoder`
    vertex_dtype : the precision the format keeps (a caller may compute vertices in it)
    compressions : the encodings it offers, the plain one (``"none"``) first
    needs : the module each encoding needs that may not be installed (an optional extra's)
    """

    name: str
    media_type: str
    description: str
    encoder: Callable[[np.ndarray], MeshEncoder]
    vertex_dtype: str = "float64"
    compressions: tuple[str, ...] = ("none",)
    needs: tuple[tuple[str, str], ...] = ()

    def installed_compressions(self) -> tuple[str, ...]:
        """The encodings this installation writes: :attr:`compressions` but those whose module
        (:attr:`needs`) is not installed."""
        missing = {compress for compress, module in self.needs if importlib.util.find_spec(module) is None}
        return tuple(c for c in self.compressions if c not in missing)

    def check_compress(self, compress: str) -> None:
        """Raise :class:`~shapespectra.errors.ParameterError` unless ``compress`` is one of ours."""
        if compress not in self.compressions:
            raise ParameterError(
                "compress", f"{self.name} is written as {' or '.join(self.compressions)}, not {compress!r}"
            )

    def make_encoder(self, faces: np.ndarray, compress: str = "none") -> MeshEncoder:
        """``encode(vertices)`` for ``faces`` ``(m, 3)`` in the encoding ``compress``."""
        self.check_compress(compress)
        return self.encoder(faces) if compress == "none" else self.encoder(faces, compress)


EXPORT_FORMATS: Parts[ExportFormat] = Parts("writer")
"""The writer of every written format, by name, in listing order (a view of :data:`FORMATS`)."""


def mesh_encoder(faces: np.ndarray, format: str = "glb", compress: str = "none") -> MeshEncoder:
    """``encode(vertices)`` for meshes with ``faces`` ``(m, 3)`` in ``format`` and encoding ``compress``."""
    return EXPORT_FORMATS.lookup(format.lower().lstrip(".")).make_encoder(np.asarray(faces), compress)


def export_mesh(
    vertices: np.ndarray, faces: np.ndarray, format: str = "glb", compress: str = "none"
) -> bytes:
    """File bytes of a mesh ``(n, 3)``, ``(m, 3)`` in ``format`` (a name in :data:`EXPORT_FORMATS`),
    encoded as ``compress`` (one of the format's ``compressions``: GLB has ``"quantize"`` and
    ``"meshopt"``)."""
    return mesh_encoder(faces, format, compress)(np.asarray(vertices, dtype=np.float64))


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a mesh to ``path``, the format taken from its suffix (GLB without one)."""
    suffix = os.path.splitext(os.fspath(path))[1]
    data = export_mesh(vertices, faces, suffix or "glb")
    with open(path, "wb") as fh:
        fh.write(data)
