"""Decompositions: run a method, keep its bands, synthesise filtered shapes, save and load.

Synthesis with gains ``g_b`` (method.md section 5): ``f = R + sum_b g_b band_b``, then the
method's map to vertices and the de-normalisation, both :meth:`BandTable.to_vertices`, or, for a
method with a synthesis of its own (``ntv``), its reconstruction, built on first use and kept.
"""

from __future__ import annotations

import json
import logging
import os
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import face_kernels
from .bands import BandTable, Synthesizer
from .errors import DecompositionFileError
from .filters import Transfer
from .guards import check_decomposition
from .intake import as_mesh
from .methods import DEFAULT_METHOD, METHODS, Progress
from .operators import Geometry
from .untangle import DEFAULT_UNTANGLE, Untangled, Untangler, untangled

ALGORITHM_VERSION = "4"
"""Changes whenever a decomposition's numbers would change; part of every cache key (4: m2 holds
each part that collapses, lb's remainder is its finest band, m3 measures heights along smoothed
directions)."""

FILE_FORMAT = "shapespectra.decomposition"

_TABLE_ARRAYS = ("band_steps", "spectrum_times", "spectrum")


@dataclass
class Decomposition:
    """The bands of one method on one mesh.

    Attributes
    ----------
    table : the :class:`~shapespectra.bands.BandTable` (band times, spectrum, method, params, ...)
    bands : (B, n, C) float; C = 3, or 1 for ``m3``; (B, m, 3) on faces for ``ntv``
    residual : (n, C) (``(m, 3)`` on faces)
    faces : (m, 3) faces of the output mesh
    base, direction : (n, 3) ``S_hat`` and ``d_hat`` of ``m3`` (normalised); ``base`` alone, the
        normalised input vertices, for a method's own synthesis (``ntv``); else ``None``
    mesh_hash : the mesh's hash, when decomposed from a :class:`~shapespectra.intake.Mesh`
    """

    table: BandTable
    bands: np.ndarray
    residual: np.ndarray
    faces: np.ndarray
    base: np.ndarray | None = None
    direction: np.ndarray | None = None
    mesh_hash: str | None = None
    version: str = ALGORITHM_VERSION
    info: dict = field(default_factory=dict)
    _reconstruction: object = field(default=None, repr=False, compare=False)

    # the band table's fields, read through
    method = property(lambda self: self.table.method)
    params = property(lambda self: self.table.params)
    band_steps = property(lambda self: self.table.band_steps)
    band_times = property(lambda self: self.table.band_times)
    spectrum_times = property(lambda self: self.table.spectrum_times)
    spectrum = property(lambda self: self.table.spectrum)
    band_energies = property(lambda self: self.table.energies)
    stop_reason = property(lambda self: self.table.stop_reason)
    solver = property(lambda self: self.table.solver)
    steps_run = property(lambda self: self.table.steps_run)
    n_bands = property(lambda self: self.table.n_bands)

    @property
    def normalization(self) -> dict:
        """``{"center": [x, y, z], "scale": s}``; ``V = center + scale * V_norm``."""
        return {"center": self.table.center.tolist(), "scale": self.table.scale}

    @property
    def n_vertices(self) -> int:
        """The mesh's vertex count (the bands' rows are the faces' for bands on faces)."""
        return len(self.base) if self.table.bands_on == "faces" else len(self.residual)

    @property
    def f0(self) -> np.ndarray:
        """``(n, C)`` the all-pass state ``R + sum_b band_b`` (the input, to rounding)."""
        return self.residual + self.bands.sum(axis=0)

    def gains(
        self, gains: Sequence[float] | None = None, transfer: Transfer | dict | None = None
    ) -> np.ndarray:
        """Per-band gains ``(B,)`` from explicit gains or a transfer function (all 1 by default)."""
        return self.table.gains(gains, transfer)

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
        state = self.residual + np.tensordot(g, self.bands, axes=1)
        if self.table.own_synthesis:
            if self._reconstruction is None:  # factorised once, kept for every next synthesis
                self._reconstruction = self.table.reconstruction(self.base, self.faces)
            return self.table.center + self.table.scale * self._reconstruction(state)
        return self.table.to_vertices(state, self.base, self.direction)

    def filtered(
        self,
        gains: Sequence[float] | None = None,
        transfer: Transfer | dict | None = None,
        untangle: bool = DEFAULT_UNTANGLE,
    ) -> Untangled:
        """What a user downloads: :meth:`synthesize`, untangled where the filter folds the surface
        (:mod:`shapespectra.untangle`); ``.vertices`` ``(n, 3)`` and what was done."""
        g = self.gains(gains, transfer)
        reference = lambda: Untangler(self.synthesize(), self.faces)  # noqa: E731
        return untangled(self.synthesize(g), g, reference, untangle)

    def synthesizer(self) -> Synthesizer:
        """A :class:`~shapespectra.bands.Synthesizer` over these bands (the re-filter's form)."""
        return Synthesizer(
            self.table, self.f0, lambda b: self.bands[b], self.base, self.direction, self.faces
        )

    # -- files ---------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> None:
        """Write one ``.npz`` (no pickles: arrays and a JSON string)."""
        t = self.table
        meta = {
            "format": FILE_FORMAT,
            "version": self.version,
            "method": t.method,
            "params": t.params,
            "stop_reason": t.stop_reason,
            "steps_run": t.steps_run,
            "solver": t.solver,
            "normalization": self.normalization,
            "bands_on": t.bands_on,
            "own_synthesis": t.own_synthesis,
            "mesh_hash": self.mesh_hash,
            "info": self.info,
            "part_stops": t.part_stops,
            "checks": t.checks,
        }
        arrays = {name: getattr(t, name) for name in _TABLE_ARRAYS}
        arrays.update(bands=self.bands, residual=self.residual, faces=self.faces)
        for name in t.stored_fields:
            arrays[name] = getattr(self, name)
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Decomposition:
        """Read a file written by :meth:`save`; raises :class:`DecompositionFileError`."""
        not_ours = DecompositionFileError(
            f"{path} is not a ShapeSpectra decomposition (a .npz written by `shapespectra decompose` "
            "or Decomposition.save)"
        )
        if not os.path.isfile(path):
            raise DecompositionFileError(f"cannot read {path}: no such file")
        if not zipfile.is_zipfile(path):
            raise not_ours
        try:
            with np.load(path, allow_pickle=False) as npz:
                if "meta" not in npz.files:
                    raise not_ours
                meta = json.loads(str(npz["meta"]))
                if meta.get("format") != FILE_FORMAT:
                    raise not_ours
                arrays = {name: npz[name] for name in (*_TABLE_ARRAYS, "bands", "residual", "faces")}
                extra = {name: npz[name] for name in ("base", "direction") if name in npz.files}
        except DecompositionFileError:
            raise
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            raise DecompositionFileError(
                f"{path} is not a readable ShapeSpectra decomposition: {exc}"
            ) from exc
        B, rows, C = arrays["bands"].shape
        if arrays["residual"].shape != (rows, C) or arrays["band_steps"].shape != (B, 2):
            raise DecompositionFileError(f"{path}: inconsistent array shapes")
        table = BandTable(
            method=meta["method"],
            params=meta["params"],
            band_steps=arrays["band_steps"],
            spectrum_times=arrays["spectrum_times"],
            spectrum=arrays["spectrum"],
            center=meta["normalization"]["center"],
            scale=meta["normalization"]["scale"],
            channels=C,
            has_base="direction" in extra,
            stop_reason=meta.get("stop_reason"),
            steps_run=meta.get("steps_run", 0),
            solver=meta.get("solver", ""),
            bands_on=meta.get("bands_on", "vertices"),
            own_synthesis=meta.get("own_synthesis", False),
            part_stops=meta.get("part_stops", []),
            checks=meta.get("checks"),
        )
        return cls(
            table=table,
            bands=arrays["bands"],
            residual=arrays["residual"],
            faces=arrays["faces"],
            base=extra.get("base"),
            direction=extra.get("direction"),
            mesh_hash=meta.get("mesh_hash"),
            version=meta.get("version", "?"),
            info=meta.get("info", {}),
        )


def decompose(
    vertices,
    faces=None,
    method: str = DEFAULT_METHOD,
    progress: Progress | None = None,
    solver: str | None = None,
    **params,
) -> Decomposition:
    """Decompose a shape into spectral bands.

    Parameters
    ----------
    vertices : (n, 3) array, or a :class:`~shapespectra.intake.Mesh` (then ``faces`` is ``None``)
    faces : (m, 3) int array
    method : a name in :data:`shapespectra.METHODS` (``"m3"``, ``"m1"``, ``"m2"``, ``"naive"``, ``"lb"``,
        ``"ntv"``);
        :data:`~shapespectra.methods.DEFAULT_METHOD` by default
    progress : ``progress(step, total)``, called as the flow advances
    solver : sparse solver backend (see :mod:`shapespectra.solver`)
    **params : the method's parameters (see its module in :mod:`shapespectra.methods`)

    Returns
    -------
    Decomposition
        checked before it is returned (:func:`~shapespectra.guards.check_decomposition`): its
        ``table.checks`` say how far its all-pass synthesis is from the input and how large its
        largest band is

    Raises
    ------
    FlowError
        when the flow cannot be solved within its bounds, or the result fails its check (the
        message names the mesh part, and the step or band)
    """
    chosen = METHODS.lookup(method)
    mesh = as_mesh(vertices, faces)
    resolved = chosen.resolve(params)
    chosen.check_mesh(resolved, len(mesh.vertices), mesh.components)
    numpy_kernels = not face_kernels.compiled_for(len(mesh.faces))
    started = time.perf_counter()
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    result = chosen.decompose(geom, resolved, progress, solver)
    if numpy_kernels:  # (a process that goes on loads the compiled kernels once these took as long)
        face_kernels.count_numpy_flow(time.perf_counter() - started)
    table = BandTable(
        method=method,
        params=resolved,
        band_steps=result.band_steps,
        spectrum_times=result.spectrum_times,
        spectrum=result.spectrum,
        center=geom.center,
        scale=geom.scale,
        channels=chosen.channels,
        has_base=chosen.has_base,
        stop_reason=result.stop_reason,
        steps_run=result.steps_run,
        solver=result.solver,
        bands_on=chosen.bands_on,
        own_synthesis=chosen.own_synthesis,
        part_stops=result.part_stops,
    )
    dec = Decomposition(
        table=table,
        bands=result.bands,
        residual=result.residual,
        faces=geom.F,
        base=result.base,
        direction=result.direction,
        mesh_hash=mesh.hash if faces is None else None,
    )
    table.checks = check_decomposition(dec, mesh.vertices, result.start).to_json()
    return dec


def warm_up() -> float:
    """Load and run once what a process's first decomposition would otherwise pay for: the
    solver's libraries (MKL for PARDISO: about a second), numba and the compiled per-face kernels
    (:mod:`.face_kernels`), the first symbolic analysis, the GLB encoder. A worker calls it before it takes jobs, so each job's forked work
    horse starts warm. Returns the seconds it took.
    """
    import trimesh

    from .formats import export_mesh

    started = time.perf_counter()
    face_kernels.warm_up()  # numba and the compiled kernels first: every flow of this process takes them
    # 41k vertices, so that MKL's memory pools grow here to a common mesh's size and not in the
    # first job: on 18k vertices, the first m1 after a warm-up on 162 vertices took 0.40 s against
    # 0.32 s for the next, the first m3 after one on 10k 0.18-0.22 s, after one on 41k 0.15-0.19 s
    # against 0.15-0.16 s (bench.targets). One method grows them: a second on 41k (m3) cost every
    # worker start another core-second; a forked job's first m1 and m3 on 18k stayed within the
    # spread of their times with it (medians of 5 and 11 runs: m1 0.360 s against 0.397, m3 0.276
    # against 0.262)
    sphere = trimesh.creation.icosphere(subdivisions=6)
    V, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    # every method once on a small mesh (its quick parameters): whatever it compiles or loads is
    # loaded before the first job, the forked work horses inherit it
    small = trimesh.creation.icosphere(subdivisions=2)
    for method in METHODS:
        try:
            decompose(
                np.asarray(small.vertices),
                np.asarray(small.faces),
                method=method,
                **METHODS[method].quick_params,
            )
        except Exception as exc:  # noqa: BLE001 (a plugin's method that cannot: its first job pays instead)
            logging.getLogger("shapespectra").warning(
                "warm_up: %s did not run on a small sphere: %s", method, exc
            )
    dec = decompose(V, F, method="m1", steps=2)
    export_mesh(dec.synthesize(), F, "glb")
    return time.perf_counter() - started


def compile_kernels() -> None:
    """Every numba kernel of the package compiled into numba's cache, or loaded from it: the flows'
    and the methods' (:func:`warm_up`), the GLB writer's normals and the untangling's (which the API
    compiles at its start). What an image's build and a checkout's install run once, so that the
    processes they start load the kernels instead of each compiling them at once."""
    from .formats.gltf.normals import compile_now as compile_normals
    from .methods.ntv import compile_now as compile_ntv
    from .untangle import compile_now as compile_untangling

    warm_up()
    compile_normals()
    compile_untangling()
    compile_ntv()
