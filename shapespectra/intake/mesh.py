"""The cleaned triangle mesh every reader ends in, and the hash that names it."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """A cleaned triangle mesh.

    Attributes
    ----------
    vertices : (n, 3) float64 array
    faces : (m, 3) int64 array
    report : what the intake found and cleaned (counts; :mod:`.cleaning`)
    hash : hex SHA-256 of the cleaned geometry
    """

    vertices: np.ndarray
    faces: np.ndarray
    report: dict = field(default_factory=dict)
    hash: str = ""

    @property
    def area(self) -> float:
        """Total surface area, in input units squared."""
        return float(triangle_areas(self.vertices, self.faces).sum())

    @property
    def bbox(self) -> list[list[float]]:
        """Axis-aligned bounding box ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``."""
        return [self.vertices.min(axis=0).tolist(), self.vertices.max(axis=0).tolist()]

    @property
    def components(self) -> int:
        """Number of face-connected components."""
        return int(self.report.get("components", 0))

    @property
    def up_axis(self) -> str:
        """The axis that is most likely up, ``"y"`` or ``"z"`` (:func:`.up_axis.guess_up_axis`)."""
        from .up_axis import guess_up_axis

        return guess_up_axis(self.vertices, self.faces, self.report.get("format"))

    @property
    def cleaned(self) -> dict[str, int]:
        """What cleaning changed: the non-zero counts of :data:`CLEANING_STEPS`."""
        return cleaned_counts(self.report)

    def summary(self) -> dict:
        """Its counts, components, area, bounding box and up axis, as JSON (what a record of it shows)."""
        return {
            "vertices": len(self.vertices),
            "faces": len(self.faces),
            "components": self.components,
            "area": self.area,
            "bbox": self.bbox,
            "up_axis": self.up_axis,
        }


CLEANING_STEPS = (
    "merged_vertices",
    "degenerate_faces_flipped",
    "degenerate_faces_removed",
    "duplicate_faces_removed",
    "unreferenced_vertices_removed",
    "faces_reoriented",
    "short_faces_removed",
)
"""The counts of a cleaning report that say something was changed, in the order of the steps."""


def cleaned_counts(report: dict) -> dict[str, int]:
    """The non-zero counts of :data:`CLEANING_STEPS` in a cleaning ``report``."""
    return {step: int(report[step]) for step in CLEANING_STEPS if report.get(step)}


_CHUNK = 1 << 16
"""Faces per chunk of :func:`triangle_areas`, whose temporaries would otherwise be mesh-sized."""


def triangle_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas ``(m,)`` of vertices ``V`` ``(n, 3)`` and faces ``F`` ``(m, 3)``, in NumPy.

    The intake's: an upload's reader process cleans a mesh without loading numba (half a second
    and 100 MB in each reader); the flows use the compiled :func:`.face_kernels.face_areas`.
    """
    areas = np.empty(len(F))
    for start in range(0, len(F), _CHUNK):
        f = F[start : start + _CHUNK]
        e1 = V[f[:, 1]] - V[f[:, 0]]
        e2 = V[f[:, 2]] - V[f[:, 0]]
        areas[start : start + len(f)] = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return areas


def geometry_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Hex SHA-256 of the vertex positions at float32 precision and the faces, in order.

    Positions are rounded to float32, so a mesh keeps its id through a float32 file (PLY, STL,
    GLB) or a text one that prints float32 digits. Coordinates below the float32 resolution of the
    mesh's largest one (``2^-24 max |V|``) count as 0: near zero float32 keeps digits no file
    agrees on (``-0.0`` against ``0.0``, ``1e-16`` against ``0`` after a round trip through
    arithmetic).
    """
    V = np.asarray(vertices, dtype=np.float64)
    resolution = float(np.abs(V).max()) * 2.0**-24 if V.size else 0.0
    V = np.where(np.abs(V) <= resolution, 0.0, V)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(V, dtype="<f4").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()
