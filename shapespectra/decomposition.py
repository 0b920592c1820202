"""Decompositions: run a method, keep its bands, synthesise filtered shapes, save and load.

Synthesis with gains ``g_b`` (method.md section 5): ``f = R + sum_b g_b band_b``, then the
method's map to vertices (identity for x, y, z; ``S_hat + d_hat f`` for ``m3``), then
de-normalisation ``V = center + scale * V_norm``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import DecompositionFileError, ParameterError
from .filters import Transfer, check_gains, gains_from_transfer
from .flows import Geometry, _build_flow, mesh_arrays
from .harmonics import lb_bands
from .params import check_method, resolve_params
from .spectral import spectral_bands

ALGORITHM_VERSION = "1"
"""Changes whenever a decomposition's numbers would change; part of every cache key."""

_ARRAYS = ("bands", "residual", "band_times", "band_steps", "spectrum_times", "spectrum", "faces")


@dataclass
class Decomposition:
    """The bands of one method on one mesh.

    Attributes
    ----------
    method : str; params : dict, every parameter used, defaults filled in
    bands : (B, n, C) float; C = 3, or 1 for ``m3``
    residual : (n, C)
    band_times : (B, 2) first and last step time of each band
    band_steps : (B, 2) int, first and last step index (into ``spectrum_times``) of each band
    spectrum_times, spectrum : (K,) per-step time and ``S(t)``
    faces : (m, 3) faces of the output mesh
    normalization : ``{"center": [x, y, z], "scale": s}``; ``V = center + scale * V_norm``
    base, direction : (n, 3) ``S_hat`` and ``d_hat`` of ``m3`` (normalised), else ``None``
    stop_reason : why the flow stopped early, or ``None``
    steps_run : flow steps taken (``k`` for ``lb``)
    """

    method: str
    params: dict
    bands: np.ndarray
    residual: np.ndarray
    band_times: np.ndarray
    band_steps: np.ndarray
    spectrum_times: np.ndarray
    spectrum: np.ndarray
    faces: np.ndarray
    normalization: dict
    base: np.ndarray | None = None
    direction: np.ndarray | None = None
    stop_reason: str | None = None
    steps_run: int = 0
    mesh_hash: str | None = None
    version: str = ALGORITHM_VERSION
    info: dict = field(default_factory=dict)

    @property
    def n_bands(self) -> int:
        return len(self.bands)

    @property
    def band_energies(self) -> np.ndarray:
        """``(B,)`` sum of the spectrum over each band's steps."""
        return np.array([self.spectrum[a : b + 1].sum() for a, b in self.band_steps])

    def gains(
        self, gains: Sequence[float] | None = None, transfer: Transfer | dict | None = None
    ) -> np.ndarray:
        """Per-band gains ``(B,)`` from explicit gains or a transfer function (all 1 by default)."""
        if gains is not None and transfer is not None:
            raise ParameterError("gains", "give gains or transfer, not both")
        if transfer is not None:
            return gains_from_transfer(transfer, self.spectrum_times, self.band_steps)
        if gains is None:
            return np.ones(self.n_bands)
        return check_gains(gains, self.n_bands)

    def synthesize(
        self, gains: Sequence[float] | None = None, transfer: Transfer | dict | None = None
    ) -> np.ndarray:
        """Filtered vertices ``(n, 3)`` in input coordinates.

        Parameters
        ----------
        gains : (B,) one gain per band; 1 everywhere returns the input
        transfer : a :class:`~shapespectra.filters.Transfer` (or its dict) instead of gains
        """
        g = self.gains(gains, transfer)
        f = self.residual + np.tensordot(g, self.bands, axes=1)
        return self.to_vertices(f)

    def to_vertices(self, f: np.ndarray) -> np.ndarray:
        """The method's map from a filtered state ``f`` ``(n, C)`` to input-space vertices ``(n, 3)``."""
        V = f if self.base is None else self.base + self.direction * f
        return np.asarray(self.normalization["center"]) + self.normalization["scale"] * V

    # -- files ---------------------------------------------------------------------------------

    def meta(self) -> dict:
        """Everything but the arrays, as JSON-ready values."""
        return {
            "format": "shapespectra.decomposition",
            "version": self.version,
            "method": self.method,
            "params": self.params,
            "normalization": {
                "center": [float(c) for c in self.normalization["center"]],
                "scale": float(self.normalization["scale"]),
            },
            "stop_reason": self.stop_reason,
            "steps_run": int(self.steps_run),
            "mesh_hash": self.mesh_hash,
            "info": self.info,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write one ``.npz`` (no pickles: arrays and a JSON string)."""
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        if self.base is not None:
            arrays["base"], arrays["direction"] = self.base, self.direction
        np.savez_compressed(path, meta=np.array(json.dumps(self.meta())), **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Decomposition:
        """Read a file written by :meth:`save`; raises :class:`DecompositionFileError`."""
        try:
            with np.load(path, allow_pickle=False) as npz:
                meta = json.loads(str(npz["meta"]))
                arrays = {name: npz[name] for name in _ARRAYS}
                extra = {name: npz[name] for name in ("base", "direction") if name in npz.files}
        except (OSError, KeyError, ValueError) as exc:
            raise DecompositionFileError(f"{path} is not a ShapeSpectra decomposition: {exc}") from exc
        if meta.get("format") != "shapespectra.decomposition":
            raise DecompositionFileError(f"{path} is not a ShapeSpectra decomposition")
        B, n, C = arrays["bands"].shape
        if arrays["residual"].shape != (n, C) or arrays["band_steps"].shape != (B, 2):
            raise DecompositionFileError(f"{path}: inconsistent array shapes")
        return cls(
            method=meta["method"],
            params=meta["params"],
            normalization=meta["normalization"],
            stop_reason=meta.get("stop_reason"),
            steps_run=meta.get("steps_run", 0),
            mesh_hash=meta.get("mesh_hash"),
            version=meta.get("version", "?"),
            info=meta.get("info", {}),
            base=extra.get("base"),
            direction=extra.get("direction"),
            **arrays,
        )


def decompose(
    vertices,
    faces=None,
    method: str = "m1",
    progress: Callable[[int, int], None] | None = None,
    solver: str | None = None,
    **params,
) -> Decomposition:
    """Decompose a shape into spectral bands.

    Parameters
    ----------
    vertices : (n, 3) array, or a :class:`~shapespectra.mesh.Mesh` (then ``faces`` is ``None``)
    faces : (m, 3) int array
    method : ``"naive"``, ``"m1"``, ``"m2"``, ``"m3"`` or ``"lb"``
    progress : ``progress(step, total)``, called as the flow advances
    solver : sparse solver backend (see :mod:`shapespectra.solver`)
    **params : see :mod:`shapespectra.params`

    Returns
    -------
    Decomposition
    """
    check_method(method)
    mesh_hash = getattr(vertices, "hash", None) if faces is None else None
    V, F = mesh_arrays(vertices, faces)
    resolved = resolve_params(method, **params)
    geom = Geometry.from_mesh(V, F)
    base = direction = None
    stop_reason = None
    if method == "lb":
        result = lb_bands(geom, resolved["k"], resolved["bands"], progress)
    else:
        flow = _build_flow(geom, method, resolved, solver)
        result = spectral_bands(flow, geom.mass, resolved["steps"], resolved["bands"], progress)
        base, direction, stop_reason = flow.base, flow.direction, flow.stop_reason
    t = result.spectrum_times
    return Decomposition(
        method=method,
        params=resolved,
        bands=result.bands,
        residual=result.residual,
        band_times=np.column_stack([t[result.band_steps[:, 0]], t[result.band_steps[:, 1]]]),
        band_steps=result.band_steps,
        spectrum_times=t,
        spectrum=result.spectrum,
        faces=geom.F,
        normalization={"center": geom.center.tolist(), "scale": geom.scale},
        base=base,
        direction=direction,
        stop_reason=stop_reason,
        steps_run=result.steps_run,
        mesh_hash=mesh_hash,
    )
