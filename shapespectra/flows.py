"""The semi-implicit flow every zero-homogeneous method runs (method.md section 3).

One step with lagged weights,

    (M_k + dt_k K(w_k)) u_{k+1} = M_k u_k,

on the fixed metric of the (normalised) input shape: ``K(w)`` is assembled into one fixed pattern
(:class:`~shapespectra.operators.StiffnessAssembler`) and factorised numerically per step after
one symbolic analysis (:class:`~shapespectra.solver.SPDSolver`). What differs between the
methods (the weights ``w(u)``, the mass ``M(u)``, the starting state) is declared by each method
in :mod:`shapespectra.methods`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .errors import FlowError
from .guards import PartBounds, Parts, UnboundedSolution
from .operators import Geometry
from .solver import NotPositiveDefinite, SPDSolver, single_threaded_openblas


@dataclass
class FlowState:
    """One state of a flow: step index, time and ``u`` ``(n, C)`` in normalised units."""

    step: int
    t: float
    u: np.ndarray


WeightFn = Callable[[np.ndarray], np.ndarray]
"""``w(u)``: per-face weights ``(m,)``, or ``(m, C)`` for a flow whose channels run apart."""

MassFn = Callable[[np.ndarray], np.ndarray]
"""``M(u)``: the lumped mass ``(n,)`` a step uses, for a flow on an evolving metric."""


class Flow:
    """An iterable flow: yields :class:`FlowState` for ``t_0 = 0`` and each step.

    After the iteration, :attr:`stop_reason` is ``None`` when every step ran, or says why the flow
    stopped early (the last yielded state is then the last valid one).

    Parameters
    ----------
    geometry : the mesh and its fixed operators
    u0 : (n, C) the initial state
    times : (N + 1,) ``t_0 = 0 < t_1 < ... < t_N``
    weights : ``w(u)``
    mass : ``M(u)``; default the fixed lumped mass of ``geometry``
    min_area_ratio : a part whose area has fallen below this fraction of its starting area takes
        no more steps, and the flow ends when every part has (:class:`PartCollapse`); only
        meaningful with ``mass``
    per_channel : each column of ``u`` has weights and a factorisation of its own
    solver : a backend name or a solver of ``geometry``'s pattern (closed when the flow ends)
    """

    method: str
    """The method's name."""
    params: dict
    """Every parameter of the method, defaults filled in."""
    u0: np.ndarray
    times: np.ndarray
    base: np.ndarray | None
    """``(n, 3)`` for a method whose state is an offset from a base shape (m3), else ``None``."""
    direction: np.ndarray | None
    """``(n, 3)`` unit directions of that offset, else ``None``."""
    stop_reason: str | None
    """Why the flow stopped early, once iterated; ``None`` when it ran every step."""
    solver: str
    """The solver backend(s) it used, once iterated (a backend that failed hands over to the next)."""
    part_stops: list[dict]
    """Once iterated, the parts held before the flow ended (:class:`PartCollapse`), else empty."""

    def __init__(
        self,
        geometry: Geometry,
        u0: np.ndarray,
        times: np.ndarray,
        weights: WeightFn,
        *,
        mass: MassFn | None = None,
        min_area_ratio: float | None = None,
        per_channel: bool = False,
        solver: SPDSolver | str | None = None,
        base: np.ndarray | None = None,
        direction: np.ndarray | None = None,
        method: str = "",
        params: dict | None = None,
    ):
        self.geometry = geometry
        self.u0 = u0
        self.times = times
        self.base = base
        self.direction = direction
        self.method = method
        self.params = params or {}
        self.stop_reason = None
        self.solver = ""
        self.part_stops = []
        self._weights = weights
        self._mass = mass
        self._min_area_ratio = min_area_ratio
        self._per_channel = per_channel
        self._solver = solver

    def __iter__(self) -> Iterator[FlowState]:
        geom = self.geometry
        u = self.u0.copy()
        yield FlowState(0, 0.0, u.copy())
        parts = geom.parts
        bounds = PartBounds(parts, geom.V, self.u0, parts.total(geom.mass))
        collapse = None if self._min_area_ratio is None else PartCollapse(parts, geom, self._min_area_ratio)
        solver = geom.solver(self._solver)
        threads = single_threaded_openblas()
        try:
            for k in range(1, len(self.times)):
                t_before = float(self.times[k - 1])
                mass = geom.mass if self._mass is None else self._mass(u)
                held = None
                if collapse is not None:
                    # The state u is kept (it came from a definite system); a part whose area
                    # fell below the ratio takes no more steps: its system would be built on a
                    # vanishing mass
                    if collapse.hold(mass, k, t_before):
                        self.stop_reason = collapse.ended(k, len(self.times) - 1, t_before)
                        return
                    held = collapse.held
                try:
                    u_next = self._step(solver, mass, self.times[k] - self.times[k - 1], u, bounds, held)
                except UnboundedSolution as exc:
                    raise FlowError(
                        f"step {k} of {len(self.times) - 1} (t = {self.times[k]:.3g}) of {self.method} could not be "
                        f"solved within its bounds with any solver: {exc}"
                    ) from None
                except NotPositiveDefinite as exc:
                    self.stop_reason = (
                        f"stopped before step {k}: the system became singular for every solver ({exc})"
                    )
                    return
                u = u_next
                yield FlowState(k, float(self.times[k]), u.copy())
        finally:
            self.solver = solver.description
            self.part_stops = [] if collapse is None else collapse.stops
            solver.close()
            threads.restore_original_limits()

    def _step(self, solver: SPDSolver, mass, dt, u, bounds: PartBounds, held) -> np.ndarray:
        """``u_{k+1}`` ``(n, C)``: one step from ``u`` with ``mass`` ``(n,)``; the parts ``held``
        ``(count,)`` (bool, or ``None``) stay where they are."""
        asm = self.geometry.assembler
        mass, w, on_vertex = hold_rows(self.geometry, held, mass, self._weights(u))
        rhs = np.multiply(mass[:, None], u, order="F")  # the solvers take columns
        if not self._per_channel:
            solver.factor(asm.system_data(mass, dt, w))
            out = solver.solve(rhs, lambda x: bounds.violation(x, held=held))
        else:
            out = np.empty_like(u)
            for c in range(u.shape[1]):
                solver.factor(asm.system_data(mass, dt, w[:, c]))
                column = slice(c, c + 1)
                out[:, c] = solver.solve(rhs[:, column], lambda x, s=column: bounds.violation(x, s, held))[
                    :, 0
                ]
        out = self.geometry.keep_component_means(mass, u, out)
        if on_vertex is not None:
            out[on_vertex] = u[on_vertex]
        return out


def hold_rows(geom: Geometry, held: np.ndarray | None, mass: np.ndarray, w: np.ndarray):
    """The mass ``(n,)`` and weights ``(m,)`` or ``(m, C)`` of a step in which the parts ``held``
    ``(count,)`` stay where they are: their rows become ``M0 u' = M0 u`` (definite, whatever their
    own mass has become), and the vertices held ``(n,)`` (``None`` when none is), whose solution
    the caller puts back to exactly the state before."""
    if held is None or not held.any():
        return mass, w, None
    on_vertex = held[geom.parts.labels]
    mass = np.where(on_vertex, geom.mass, mass)
    w = np.where(on_vertex[geom.F[:, 0]].reshape((-1,) + (1,) * (w.ndim - 1)), 0.0, w)
    return mass, w, on_vertex


class PartCollapse:
    """Which parts of a shrinking shape (m2's evolving mass) have all but vanished: a part whose
    area fell below ``min_area_ratio`` of its own start takes no more steps, and the flow ends
    when every part has.

    Parameters
    ----------
    parts : the mesh's :class:`~shapespectra.guards.Parts`
    geom : the mesh, for each part's starting area
    min_area_ratio : the fraction of its starting area below which a part is held
    """

    def __init__(self, parts: Parts, geom: Geometry, min_area_ratio: float):
        self.parts = parts
        self.ratio = min_area_ratio
        self.start = parts.total(geom.mass)  # (count,) (the normalised total is 1)
        self.held = np.zeros(parts.count, dtype=bool)
        self.stops: list[dict] = []
        """One entry per part held before the flow ended: its index, vertices, share of the
        area, and the step and time it was held at."""
        self._area = 1.0

    def hold(self, mass: np.ndarray, step: int, t: float) -> bool:
        """Hold the parts whose area in ``mass`` ``(n,)`` fell below the ratio before ``step``;
        whether every part is held now."""
        area = self.parts.total(mass)
        self._area = float(area.sum())
        vanishing = ~self.held & ~(area >= self.ratio * self.start)
        if vanishing.any() and not (self.held | vanishing).all():
            for p in np.flatnonzero(vanishing):
                self.stops.append(
                    {
                        "part": int(p),
                        "vertices": int(self.parts.sizes[p]),
                        "area_share": float(self.start[p] / self.start.sum()),
                        "step": step - 1,
                        "t": t,
                    }
                )
        self.held |= vanishing
        return bool(self.held.all())

    def ended(self, step: int, steps: int, t: float) -> str:
        """Why the flow ended before ``step`` of ``steps``, at ``t``, in words."""
        reason = (
            f"the shape had collapsed by t = {t:.3g}, after {step - 1} of {steps} steps (its area fell to "
            f"{self._area:.2g} of the start, below min_area_ratio = {self.ratio:g}): the flow ended there, "
            "its coarsest scale in the last band"
        )
        if self.stops:
            first, last = min(s["t"] for s in self.stops), max(s["t"] for s in self.stops)
            reason += (
                f"; {len(self.stops)} smaller part(s) had collapsed before, from t = {first:.3g} to {last:.3g}, "
                "and were held there (their coarsest scale in the band of that time)"
            )
        return reason


def summed_channels(grad2: np.ndarray) -> np.ndarray:
    """``grad2`` ``(m, C)`` summed over its channels ``(m,)``: the same sums in the same order as
    ``grad2.sum(axis=1)`` (for C below 8), a pass per channel instead of a reduction per row,
    which took 15 times as long (bench.floor's weights)."""
    total = grad2[:, 0].copy()
    for c in range(1, grad2.shape[1]):
        total += grad2[:, c]
    return total


def tv_weights(grad2: np.ndarray, eps: float, regularization: str = "smooth") -> np.ndarray:
    """The regularised total-variation weight of squared gradient norms ``grad2``, elementwise.

    ``"smooth"``: ``1 / sqrt(grad2 + eps^2)``, smooth in the gradient (ours). ``"authors"``:
    ``1 / (sqrt(grad2) + eps)``, the authors' code; the two agree where ``|grad u| >> eps`` and
    differ by up to a factor ``sqrt(2)`` near ``|grad u| = eps``.
    """
    if regularization == "authors":
        w = np.sqrt(grad2)
        w += eps
    else:
        w = grad2 + eps * eps
        np.sqrt(w, out=w)
    return np.divide(1.0, w, out=w)  # (in place: the values of 1 / (...), one array)
