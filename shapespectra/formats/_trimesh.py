"""trimesh's format loaders and exporters, called directly, under the lock they share."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

if TYPE_CHECKING:
    from ..intake.files import Files
    from ._writing import MeshEncoder

TRIMESH_LOCK = threading.Lock()
"""trimesh's readers are not thread-safe (concurrent PLY reads in one process raised
"AST constructor recursion depth mismatch" in the service's soak test): one read or write at a
time."""


def _resolver(files: Files):
    """``files`` as a trimesh resolver (trimesh asks it for a glTF's buffers by their uri)."""
    import trimesh

    class Resolver(trimesh.resolvers.Resolver):
        def __init__(self):
            pass

        def get(self, name: str) -> bytes:
            return files.get(name)

        def get_base(self):
            return self

        def write(self, name: str, data) -> None:
            raise PermissionError("a mesh reader writes nothing")

        def namespaced(self, namespace: str):
            return self

        def keys(self):
            return iter(())

    return Resolver()


def loader_kwargs(stream: BinaryIO, fmt: str, files: Files) -> dict:
    """What trimesh's loader for ``fmt`` makes of ``stream``: its keyword arguments of a mesh
    (``vertices``, ``faces``, ``metadata``) or of a scene (``geometry``, ``graph``). Numbers out of
    range cast quietly: the cleaning refuses non-finite coordinates and indices with its own message."""
    import trimesh

    with TRIMESH_LOCK, np.errstate(invalid="ignore", over="ignore"):
        return trimesh.exchange.load.mesh_loaders[fmt](stream, resolver=_resolver(files), skip_materials=True)


def scene_arrays(stream: BinaryIO, fmt: str, files: Files) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces (polygons, as the loader gives them) of an OBJ, glTF or GLB, its scene
    flattened.

    The format's own loader is called, not ``trimesh.load``: that builds a Trimesh (and for
    ``force="mesh"`` a scene and deep copies of it), which took 8x the memory of the arrays on a
    1M-vertex file. A scene that is not one geometry placed once, with no transform on any node
    (instancing, node or parent transforms), still goes through ``trimesh.load`` to be flattened
    (its faces come back triangles, which a glTF's are already: :mod:`..polygons` has nothing to cut).
    """
    import trimesh

    start = stream.tell()
    kwargs = loader_kwargs(stream, fmt, files)
    if "geometry" in kwargs:
        geometry = list(kwargs["geometry"].values())
        graph = list(kwargs.get("graph") or ())
        placements = [edge for edge in graph if edge.get("geometry") is not None]
        single = len(geometry) == 1 and isinstance(geometry[0], dict) and len(placements) <= 1
        if single and all(np.allclose(edge.get("matrix", np.eye(4)), np.eye(4)) for edge in graph):
            kwargs = geometry[0]
        else:
            stream.seek(start)
            with TRIMESH_LOCK:
                loaded = trimesh.load(
                    stream, file_type=fmt, process=False, force="mesh", resolver=_resolver(files)
                )
            kwargs = {"vertices": getattr(loaded, "vertices", None), "faces": getattr(loaded, "faces", None)}
    return arrays_of(kwargs)


def arrays_of(kwargs: dict) -> tuple[np.ndarray, np.ndarray]:
    """The ``vertices`` ``(n, 3)`` and ``faces`` of a loader's keyword arguments (empty when absent)."""
    V, F = kwargs.get("vertices"), kwargs.get("faces")
    V = np.zeros((0, 3)) if V is None else np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.zeros((0, 3), np.int64) if F is None else F
    return V, F


def trimesh_encoder(file_type: str, **options) -> Callable[[np.ndarray], MeshEncoder]:
    """An ``encoder(faces)`` that writes ``file_type`` with trimesh (under its lock).

    ``options`` go to trimesh's exporter; a callable option is called with the vertices first.
    """

    def encoder(faces: np.ndarray) -> MeshEncoder:
        F = np.asarray(faces)

        def encode(V: np.ndarray) -> bytes:
            import trimesh  # (imported when a file is written: `import shapespectra` stays quick)

            V = np.asarray(V, dtype=np.float64)
            mesh = trimesh.Trimesh(V, F, process=False)
            given = {k: (v(V) if callable(v) else v) for k, v in options.items()}
            with TRIMESH_LOCK:
                data = mesh.export(file_type=file_type, **given)
            return data.encode() if isinstance(data, str) else data

        return encode

    return encoder
