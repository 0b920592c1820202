"""The paper's six figures, each drawn and each claim measured (:data:`~shapespectra.paper.FIGURES`).

Every figure's ``run(run)`` decomposes its mesh (a :class:`~shapespectra.paper.Run` finds it,
the paper's or a bundled one, and says which), writes its panels as PNG and returns the numbers
its claim rests on; the runner writes them as JSON beside the panels.
"""

from __future__ import annotations

import time

import numpy as np

from ..decomposition import decompose
from ..flows import Flow
from ..methods import METHODS
from ..operators import Geometry
from ..plot import save_spectrum
from . import FIGURES, Figure, Run
from .render import View, panels

AXIS_DEGREES = 10.0
"""A face is axis-aligned when its normal is within this angle of a coordinate axis (Fig. 2)."""


def diagonal(V: np.ndarray) -> float:
    """The length of the bounding box's diagonal of ``(n, 3)``."""
    return float(np.linalg.norm(np.ptp(V, axis=0)))


def rms_distance(A: np.ndarray, B: np.ndarray) -> float:
    """The RMS distance between corresponding vertices ``(n, 3)``, over B's diagonal."""
    return float(np.sqrt(np.mean(np.sum((A - B) ** 2, axis=1))) / diagonal(B))


def preset_gains(dec, name: str) -> np.ndarray:
    """A preset's gains ``(B,)`` for ``dec``'s bands, as the service gives them."""
    return dec.table.presets()[name]


def axis_aligned_share(V: np.ndarray, F: np.ndarray, degrees: float = AXIS_DEGREES) -> float:
    """The share of the surface's area whose face normal is within ``degrees`` of a coordinate
    axis: 3 x (1 - cos 10 deg) = 4.6 % for normals spread evenly over the sphere."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = np.linalg.norm(n, axis=1)
    unit = n / np.maximum(area, 1e-300)[:, None]
    aligned = np.abs(unit).max(axis=1) >= np.cos(np.radians(degrees))
    return float(area[aligned].sum() / area.sum())


def _timed_decompose(run: Run, method: str, V: np.ndarray, F: np.ndarray, **params):
    """A decomposition of ``(n, 3)``, ``(m, 3)`` and the seconds it took."""
    started = time.perf_counter()
    dec = decompose(V, F, method=method, progress=run.progress(f"{method} on {len(V):,} vertices"), **params)
    return dec, time.perf_counter() - started


def fig1(run: Run) -> dict:
    mesh = run.mesh("nefertiti.obj")
    dec, seconds = _timed_decompose(run, "m3", mesh.vertices, mesh.faces, **run.quick("m3"))
    allpass = dec.synthesize()
    smooth = dec.filtered(preset_gains(dec, "smooth")).vertices
    enhance = dec.filtered(preset_gains(dec, "enhance")).vertices
    view = View(up=run.up(mesh), azimuth=0, elevation=5)
    panels(
        [("input", mesh.vertices), ("M3 all-pass", allpass), ("M3 smooth", smooth), ("M3 enhance", enhance)],
        mesh.faces,
        view,
        run.path("fig1.png"),
    )
    save_spectrum(dec.table, run.path("fig1-spectrum.png"))
    return {
        "vertices": len(mesh.vertices),
        "m3_seconds": round(seconds, 2),
        "bands": dec.n_bands,
        "allpass_max_error_over_diagonal": float(
            np.abs(allpass - mesh.vertices).max() / diagonal(mesh.vertices)
        ),
        "smooth_rms_over_diagonal": rms_distance(smooth, mesh.vertices),
        "enhance_rms_over_diagonal": rms_distance(enhance, mesh.vertices),
    }


def fig2(run: Run) -> dict:
    """naive and M1 under the same filters: fine bands attenuated (smooth), fine bands doubled
    (enhance) and middle bands doubled (exaggerate); the squaring effect measured after each."""
    mesh = run.mesh("vase-lion.off")
    shapes, numbers = [("input", mesh.vertices)], {"vertices": len(mesh.vertices)}
    numbers["input_axis_aligned_share"] = axis_aligned_share(mesh.vertices, mesh.faces)
    for method in ("naive", "m1"):
        dec, seconds = _timed_decompose(run, method, mesh.vertices, mesh.faces, **run.quick(method))
        numbers[f"{method}_seconds"] = round(seconds, 2)
        numbers[f"{method}_allpass_max_error_over_diagonal"] = float(
            np.abs(dec.synthesize() - mesh.vertices).max() / diagonal(mesh.vertices)
        )
        for preset in ("smooth", "enhance", "exaggerate"):
            filtered = dec.synthesize(preset_gains(dec, preset))
            numbers[f"{method}_{preset}_axis_aligned_share"] = axis_aligned_share(filtered, mesh.faces)
            if preset != "exaggerate":
                shapes.append((f"{method} {preset}", filtered))
    panels(shapes, mesh.faces, View(up=run.up(mesh), azimuth=30, elevation=10), run.path("fig2.png"))
    # the squaring is the naive flow's own: it shows in what its coarse bands keep of the shape
    numbers["claim_naive_squarer_than_m1"] = bool(
        numbers["naive_smooth_axis_aligned_share"] > 1.5 * numbers["m1_smooth_axis_aligned_share"]
    )
    return numbers


def m2_flow(geom: Geometry, p: int, scale: float, times: np.ndarray) -> Flow:
    """M2's own flow with exponent ``p``, from ``scale`` times the normalised shape, on ``times``."""
    flow = METHODS["m2"].flow(geom, METHODS["m2"].resolve({"p": p}))
    flow.u0, flow.times = scale * flow.u0, times
    return flow


def half_time(flow: Flow, mass: np.ndarray) -> tuple[float, list]:
    """When the flow's shape, about its centroid, has half its initial size (RMS over ``mass``,
    interpolated in log t), and its states."""
    states = list(flow)
    size = []
    for state in states:
        centred = state.u - (mass @ state.u) / mass.sum()
        size.append(np.sqrt(mass @ np.sum(centred**2, axis=1)))
    ratio = np.asarray(size) / size[0]
    times = np.array([s.t for s in states])
    below = np.nonzero(ratio < 0.5)[0]
    if not len(below):
        return float("nan"), states
    k = below[0]
    t0, t1 = np.log(max(times[k - 1], times[1] / 2)), np.log(times[k])
    r0, r1 = ratio[k - 1], ratio[k]
    return float(np.exp(t0 + (0.5 - r0) * (t1 - t0) / (r1 - r0))), states


def fig3(run: Run) -> dict:
    """M2's flows for P = 1, 2, 3, and the homogeneity each has: a shape scaled by c runs the
    same flow on a time axis scaled by c^(4 - P) (c for the zero-homogeneous P = 3)."""
    mesh = run.mesh("michael5.obj")
    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    steps = 30 if run.smoke else 60
    times = np.concatenate([[0.0], np.geomspace(1e-4, 30.0, steps)])  # (the same grid for both scales)
    numbers, shapes, c = {"vertices": len(mesh.vertices), "scale_c": 2.0}, [], 2.0
    for p in (1, 2, 3):
        t1, states = half_time(m2_flow(geom, p, 1.0, times), geom.mass)
        tc, _ = half_time(m2_flow(geom, p, c, times), geom.mass)
        numbers[f"p{p}_half_size_time"] = t1
        numbers[f"p{p}_half_size_time_scaled"] = tc
        numbers[f"p{p}_time_exponent"] = float(np.log(tc / t1) / np.log(c))
        shapes.append((f"P = {p}, input", mesh.vertices))
        for fraction in (0.05, 0.25, 1.0):  # of the time it takes to halve the shape's size
            state = min(states[1:], key=lambda s: abs(np.log(s.t / (fraction * t1))))
            shapes.append((f"P = {p}, t = {state.t:.2g}", state.u))
        run.tick()
    panels(
        shapes,
        mesh.faces,
        View(up=run.up(mesh), azimuth=0, elevation=5),
        run.path("fig3.png"),
        share_frame=False,
        columns=4,
    )
    numbers["claim_p3_zero_homogeneous"] = bool(abs(numbers["p3_time_exponent"] - 1) < 0.15)
    numbers["claim_p1_p2_are_not"] = bool(
        min(abs(numbers["p1_time_exponent"] - 1), abs(numbers["p2_time_exponent"] - 1)) > 0.5
    )
    return numbers


def spectrum_distance(a, b) -> float:
    """The L1 distance between two spectra of one time grid (a flow that stopped early has 0
    past its end: the rest is in its remainder), over the first's L1 norm."""
    length = max(len(a.spectrum), len(b.spectrum))
    times = a.spectrum_times if len(a.spectrum) == length else b.spectrum_times
    for table in (a, b):
        if not np.allclose(table.spectrum_times, times[: len(table.spectrum_times)]):
            raise ValueError("the spectra are on different time grids")
    padded = [np.pad(table.spectrum, (0, length - len(table.spectrum))) for table in (a, b)]
    return float(np.abs(padded[0] - padded[1]).sum() / np.abs(padded[0]).sum())


def fig4(run: Run) -> dict:
    """M2's exaggeration of two poses of one body, and how far apart their spectra are, against
    the body stretched by half along each axis (not an isometry: its spectrum must move)."""
    first = run.mesh("michael5.obj")
    second = run.mesh("michael1.obj", isometric_to=first)
    up = run.up(first)
    decs, shapes, numbers = {}, [], {"vertices": len(first.vertices)}
    stretched = {
        f"stretched_{'xyz'[axis]}": first.vertices * np.where(np.arange(3) == axis, 1.5, 1.0)
        for axis in range(3)
    }
    for label, V in {"pose_A": first.vertices, "pose_B": second.vertices, **stretched}.items():
        dec, seconds = _timed_decompose(run, "m2", V, first.faces, **run.quick("m2"))
        decs[label] = dec
        numbers[f"{label}_seconds"] = round(seconds, 2)
        if label.startswith("pose"):
            name = label.replace("_", " ")
            shapes += [
                (name, V),
                (f"{name}, M2 exaggerate", dec.filtered(preset_gains(dec, "exaggerate")).vertices),
            ]
    panels(shapes, first.faces, View(up=up, azimuth=0, elevation=5), run.path("fig4.png"), share_frame=False)
    numbers["isometric_pair_spectrum_distance"] = spectrum_distance(
        decs["pose_A"].table, decs["pose_B"].table
    )
    for label in stretched:
        numbers[f"{label}_spectrum_distance"] = spectrum_distance(decs["pose_A"].table, decs[label].table)
    nearest = min(numbers[f"{label}_spectrum_distance"] for label in stretched)
    numbers["claim_isometry_robust"] = bool(numbers["isometric_pair_spectrum_distance"] < nearest)
    return numbers


def fig5(run: Run) -> dict:
    mesh = run.mesh("nefertiti.obj", stand_in_for="the paper's Fig. 5 model, not shared")
    dec, seconds = _timed_decompose(run, "m3", mesh.vertices, mesh.faces, **run.quick("m3"))
    exaggerated = preset_gains(dec, "exaggerate") != 1  # the preset's bands, at other gains
    shapes, numbers = (
        [("input", mesh.vertices)],
        {"vertices": len(mesh.vertices), "m3_seconds": round(seconds, 2)},
    )
    for gain in (2.0, 3.0):
        gains = np.where(exaggerated, gain, 1.0)
        out = dec.filtered(gains)
        shapes.append((f"M3 exaggerate x{gain:g}", out.vertices))
        numbers[f"exaggerate_x{gain:g}_rms_over_diagonal"] = rms_distance(out.vertices, mesh.vertices)
        numbers[f"exaggerate_x{gain:g}_faces_turned"] = out.faces_found
        numbers[f"exaggerate_x{gain:g}_faces_left_turned"] = out.faces_left
    panels(shapes, mesh.faces, View(up=run.up(mesh), azimuth=-25, elevation=5), run.path("fig5.png"))
    return numbers


def plain_eigsh_seconds(mesh, k: int) -> float:
    """The seconds scipy's ``eigsh`` takes for the ``k`` smallest pairs of the same operator, in
    one shift-invert solve (SuperLU): the plain reference for lb's sliced eigensolver."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from ..harmonics import BELOW_ZERO, spectral_scale

    geom = Geometry.from_mesh(mesh.vertices, mesh.faces)
    K, M = geom.cotangent_stiffness(), sp.diags(geom.mass).tocsc()
    started = time.perf_counter()
    spla.eigsh(K, k=k, M=M, sigma=BELOW_ZERO * spectral_scale(K, M), which="LM")
    return time.perf_counter() - started


def fig6(run: Run) -> dict:
    """M3's low-pass against Laplace-Beltrami's with 2,000 eigenvectors, timed side by side."""
    mesh = run.mesh("stanford-bunny.obj", stand_in_for="the paper's 17k-vertex mesh, not shared")
    k = min(2000 if not run.smoke else 100, len(mesh.vertices) - 2)
    m3, m3_seconds = _timed_decompose(run, "m3", mesh.vertices, mesh.faces, **run.quick("m3"))
    lb, lb_seconds = _timed_decompose(run, "lb", mesh.vertices, mesh.faces, k=k, bands=min(32, k // 2))
    run.tick()
    eigsh_seconds = plain_eigsh_seconds(mesh, k)
    smooth_m3 = m3.synthesize(preset_gains(m3, "smooth"))
    smooth_lb = lb.synthesize(preset_gains(lb, "smooth"))
    panels(
        [("input", mesh.vertices), ("M3 smooth", smooth_m3), (f"LB smooth ({k} eigenvectors)", smooth_lb)],
        mesh.faces,
        View(up=run.up(mesh), azimuth=0, elevation=5),
        run.path("fig6.png"),
    )
    return {
        "vertices": len(mesh.vertices),
        "eigenvectors": k,
        "m3_seconds": round(m3_seconds, 2),
        "lb_seconds": round(lb_seconds, 2),
        "eigsh_seconds": round(eigsh_seconds, 2),
        "lb_over_m3": round(lb_seconds / m3_seconds, 2),
        "eigsh_over_m3": round(eigsh_seconds / m3_seconds, 2),
        "m3_smooth_rms_over_diagonal": rms_distance(smooth_m3, mesh.vertices),
        "lb_smooth_rms_over_diagonal": rms_distance(smooth_lb, mesh.vertices),
    }


for _rank, (_name, _run, _caption, _claim) in enumerate(
    [
        (
            "fig1",
            fig1,
            "Bust of Queen Nefertity reconstructed and filtered via Directional Shape TV (M3)",
            "the all-pass synthesis is the input; filters act on the shape's own features",
        ),
        (
            "fig2",
            fig2,
            "naive against M1: magnifying and summing bands magnifies features directly",
            "M1 does not cause the shape to be axis-aligned (squaring effect), as in the naive approach",
        ),
        (
            "fig3",
            fig3,
            "M2 conformalised P-Laplace flows for P = 1, 2 (an unscaled cMCF) and 3",
            "for P = 3 the flow is zero-homogeneous",
        ),
        (
            "fig4",
            fig4,
            "shape exaggeration by M2 spectral filtering",
            "limbs and head are edited, and the spectrum is robust to isometry",
        ),
        (
            "fig5",
            fig5,
            "shape exaggeration by M3",
            "edge preserving smoothing meets the caricaturisation task",
        ),
        (
            "fig6",
            fig6,
            "M3 filtering against Laplace-Beltrami filtering with 2,000 eigenvectors",
            "M3 about 30 s, the eigenvectors about 5 h: 2.5 orders of magnitude",
        ),
    ]
):
    FIGURES.register(Figure(_name, _rank, _caption, _claim, _run))
