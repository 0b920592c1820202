"""The decomposition methods, one module each, and :data:`METHODS`, their registry.

A method is a subclass of :class:`Method` (a linear one, as ``lb``) or :class:`FlowMethod` (a
zero-homogeneous flow) decorated with :func:`register`, in a module of this package. It declares
everything the rest of the project needs to know about it: its name, a one-line summary, its
paper reference, its parameter model, the channels of its bands, where they live (vertices or
faces), whether they are offsets from a base shape or become a shape by a synthesis of its own
(not affine in the gains: ``ntv``'s reconstruction from normals), its working memory per
vertex, the parameters a form shows first and its rank in listings. Parameter resolution, memory estimates, the API's schemas and ``/v1/methods``, the
command line and the web page's forms all read :data:`METHODS`; adding a method is one module here
plus its test, or a module of another package named by an entry point of the group
``shapespectra.methods`` (:data:`PLUGIN_GROUP`), which every process that imports the library
(the API, ``python -m worker``, the command line) loads.

>>> import shapespectra as ss
>>> list(ss.METHODS)
['m3', 'm1', 'm2', 'naive', 'lb', 'ntv']
>>> ss.METHODS["m1"].channels
3
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
from pydantic import BaseModel

from ..errors import FlowError, ParameterError
from ..flows import Flow
from ..guards import UnboundedSolution
from ..intake import as_mesh
from ..operators import Geometry
from ..params import finish_schedule, flow_times, validated
from ..registry import Registry
from ..solver import NotPositiveDefinite, SPDSolver
from ..spectral import SpectralBands, spectral_bands

Progress = Callable[[int, int], None]
"""``progress(done, total)``, called as a decomposition advances."""


class Method:
    """A decomposition method. Subclasses set the class attributes below and :meth:`decompose`."""

    name: ClassVar[str]
    """Short lowercase name, as in the API and on the command line."""
    summary: ClassVar[str]
    """What it is and what it is good for, in one line."""
    reference: ClassVar[str]
    """Where it is in the paper (or what it is, for a baseline)."""
    Params: ClassVar[type[BaseModel]]
    """Its parameters: a pydantic model with ``extra="forbid"``, each field described."""
    channels: ClassVar[int] = 3
    """Values per vertex of its bands: 3 (x, y, z) or 1 (an offset along :attr:`has_base`'s directions)."""
    has_base: ClassVar[bool] = False
    """Its bands are scalar offsets from a base shape along unit directions (``V = base + direction f``)."""
    seconds_per_vertex_step: ClassVar[float] = 0.0
    seconds_per_face_step: ClassVar[float] = 0.0
    """Worker time per vertex, and per face, for each step of :meth:`cost_steps`: what
    :meth:`estimated_seconds` counts (fitted to measured runs on a sphere, a strip, a face-heavy
    soup and a mesh of many parts on the project's 2-core machine, ``python -m bench.costs``)."""
    bytes_per_vertex: ClassVar[int] = 0
    bytes_per_face: ClassVar[int] = 0
    """Working memory per vertex, and per face, besides the band sums (:meth:`working_bytes`;
    fitted as the times are, and rounded up)."""
    time_knob: ClassVar[str] = "steps"
    """The parameter a limit on worker time names: the one to lower."""
    memory_knob: ClassVar[str] = "bands"
    """The parameter a limit on working memory names."""
    form: ClassVar[tuple[str, ...]] = ()
    """The parameters a form shows first (the rest keep their defaults)."""
    rank: ClassVar[int] = 100
    """Position in listings, lowest first."""
    quick_params: ClassVar[dict] = {}
    """Parameters with which it decomposes a mesh of a few thousand vertices in about a second:
    what tests and tools run when its defaults would take longer than they need."""
    cost_params: ClassVar[dict] = {}
    """Parameters with which its cost model is checked against measurement on the cost extremes
    (:func:`shapespectra.testing.cost_extremes`; ``bench.costs`` and the tests): enough work
    that the time measured is the method's, not its start."""
    rotation_invariant: ClassVar[bool] = True
    """Whether filtering commutes with rotations of the input (method.md section 6)."""
    bands_on: ClassVar[str] = "vertices"
    """Where its bands live: ``"vertices"`` (``n`` rows) or ``"faces"`` (``m`` rows)."""
    own_synthesis: ClassVar[bool] = False
    """Its filtered state becomes vertices by :meth:`reconstruction`, which is not affine in the
    gains (so there are no per-band displacements, and a client cannot recombine the bands
    itself); the reconstruction reads the normalised input vertices, kept as the decomposition's
    ``base``. Otherwise synthesis is ``V_1 + sum_b (g_b - 1) D_b`` (:mod:`shapespectra.bands`)."""

    def resolve(self, params: dict) -> dict:
        """Every parameter checked, defaults filled in; raises :class:`ParameterError`."""
        values = self.finish_params(validated(self.Params, self.name, params), params)
        # what is derived (a uniform schedule's t_end, ...) obeys the model too: the resolved
        # parameters are resolved again where the work is done, and must pass there
        validated(self.Params, self.name, values)
        return values

    def finish_params(self, values: dict, given: dict) -> dict:
        """Cross-field rules and derived defaults, after the model's own checks."""
        return values

    def check_mesh(self, params: dict, vertices: int, components: int) -> None:
        """Refuse ``params`` that cannot work on a mesh of this size (before any work is done)."""

    def estimated_seconds(self, params: dict, vertices: int, faces: int) -> float:
        """About how long the decomposition takes on one worker: a second to start, and
        :attr:`seconds_per_vertex_step` and :attr:`seconds_per_face_step` for each step."""
        per_step = vertices * self.seconds_per_vertex_step + faces * self.seconds_per_face_step
        return 1.0 + per_step * self.cost_steps(params)

    def cost_steps(self, params: dict) -> float:
        """How many steps' worth of work the decomposition is (flows: their factorised steps)."""
        raise NotImplementedError

    def band_count(self, params: dict) -> int:
        """How many bands a decomposition with resolved ``params`` has at most."""
        return params["bands"]

    def working_bytes(self, params: dict, vertices: int, faces: int) -> int:
        """Working memory for resolved ``params`` on a mesh of ``vertices`` and ``faces``, besides
        the band sums (by default :attr:`bytes_per_vertex` and :attr:`bytes_per_face`)."""
        return vertices * self.bytes_per_vertex + faces * self.bytes_per_face

    def decompose(
        self,
        geom: Geometry,
        params: dict,
        progress: Progress | None = None,
        solver: SPDSolver | str | None = None,
    ) -> SpectralBands:
        """The bands of ``geom`` for resolved ``params``."""
        raise NotImplementedError

    def reconstruction(
        self, base: np.ndarray, faces: np.ndarray, params: dict, solver: str | None = None
    ) -> Reconstruction:
        """With :attr:`own_synthesis`: the map from a filtered state to normalised vertices,
        built once per decomposition from its ``base`` ``(n, 3)`` and ``faces`` ``(m, 3)``."""
        raise NotImplementedError


class Reconstruction(Protocol):
    """A method's own synthesis (:attr:`Method.own_synthesis`), built once per decomposition."""

    nbytes: int
    """Memory it holds (its factorisation included)."""

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Normalised vertices ``(n, 3)`` of a filtered state ``(rows, C)``."""
        ...

    def close(self) -> None:
        """Release what it holds outside Python (a solver's factor)."""
        ...


@dataclass
class FlowStart:
    """Where a flow starts: ``u0`` ``(n, C)``, and for an offset flow its base and directions ``(n, 3)``."""

    u0: np.ndarray
    base: np.ndarray | None = None
    direction: np.ndarray | None = None


class FlowMethod(Method):
    """A method that runs a flow ``(M_k + dt_k K(w_k)) u_{k+1} = M_k u_k`` and takes its spectral bands."""

    per_channel: ClassVar[bool] = False
    """Each channel has weights and a factorisation of its own (the unpaired flow)."""
    quick_params: ClassVar[dict] = {"steps": 12}
    cost_params: ClassVar[dict] = {"steps": 40}

    def weights(self, geom: Geometry, u: np.ndarray, params: dict) -> np.ndarray:
        """Per-face weights ``w(u)``, ``(m,)`` (or ``(m, C)`` with :attr:`per_channel`)."""
        raise NotImplementedError

    def mass(self, geom: Geometry, u: np.ndarray, params: dict) -> np.ndarray:
        """The lumped mass ``(n,)`` a step from ``u`` uses (default: the fixed mass of ``geom``)."""
        return geom.mass

    def min_area_ratio(self, params: dict) -> float | None:
        """Take no step from a state whose mass fell below this fraction of the initial area."""
        return None

    def start(self, geom: Geometry, params: dict, solver: SPDSolver) -> FlowStart:
        """The initial state (default: the normalised vertices)."""
        return FlowStart(geom.V)

    def finish_params(self, values: dict, given: dict) -> dict:
        return finish_schedule(values, given)

    def cost_steps(self, params: dict) -> float:
        return params["steps"]

    def flow(self, geom: Geometry, params: dict, solver: SPDSolver | str | None = None) -> Flow:
        """The flow on ``geom`` for resolved ``params``; iterate it for its states."""
        shared = geom.solver(solver)  # one symbolic analysis for the start and the flow
        try:
            start = self.start(geom, params, shared)
        except NotPositiveDefinite as exc:
            shared.close()
            raise NotPositiveDefinite(
                f"the flow's start became singular for every solver ({exc}); {singular_hint(geom)}"
            ) from None
        except UnboundedSolution as exc:
            shared.close()
            raise FlowError(
                f"the flow's start could not be solved within its bounds with any solver ({exc}); "
                f"{singular_hint(geom)}"
            ) from None
        return Flow(
            geom,
            start.u0,
            flow_times(params),
            lambda u: self.weights(geom, u, params),
            mass=lambda u: self.mass(geom, u, params),
            min_area_ratio=self.min_area_ratio(params),
            per_channel=self.per_channel,
            solver=shared,
            base=start.base,
            direction=start.direction,
            method=self.name,
            params=params,
        )

    def decompose(self, geom, params, progress=None, solver=None) -> SpectralBands:
        flow = self.flow(geom, params, solver)
        result = spectral_bands(flow, geom.mass, params["steps"], params["bands"], progress)
        result.base, result.direction, result.stop_reason = flow.base, flow.direction, flow.stop_reason
        result.solver, result.part_stops, result.start = flow.solver, flow.part_stops, flow.u0
        return result


def singular_hint(geom: Geometry) -> str:
    """What about a mesh makes its systems singular, in words a user can act on."""
    count, label = geom.components
    if count > 1:
        smallest = np.bincount(label, weights=geom.mass, minlength=count).min()
        return (
            f"the mesh has {count} components, the smallest {smallest:.2g} of the total area, which collapse "
            "long before the rest: remove tiny components, or use a smaller dt (m3: base_dt)"
        )
    return "the shape collapses (use a smaller dt or t_end)"


METHODS: Registry[Method] = Registry("method")
"""Every method by name, in listing order."""

DEFAULT_METHOD = "m3"
"""The method used where none is named: by :func:`~shapespectra.decompose`, the command line, the
API and the web page (the first in listing order, which the page selects)."""


def register(cls: type[Method]) -> type[Method]:
    """Class decorator: check a method's declaration and add an instance to :data:`METHODS`."""
    missing = [attr for attr in ("name", "summary", "reference", "Params") if not hasattr(cls, attr)]
    if missing:
        raise TypeError(f"method {cls.__name__} does not declare {', '.join(missing)}")
    for cost in ("seconds_per_{}_step", "bytes_per_{}"):
        if not any(getattr(cls, cost.format(rows)) > 0 for rows in ("vertex", "face")):
            raise TypeError(
                f"method {cls.name} does not declare its cost: {cost.format('vertex')} or {cost.format('face')}"
            )
    if cls.channels not in (1, 3) or cls.has_base != (cls.channels == 1):
        raise TypeError(
            f"method {cls.name}: bands are x, y, z (channels 3) or offsets from a base (channels 1)"
        )
    if cls.bands_on not in ("vertices", "faces"):
        raise TypeError(f"method {cls.name}: bands_on is 'vertices' or 'faces', got {cls.bands_on!r}")
    if cls.bands_on == "faces" and not cls.own_synthesis:
        raise TypeError(f"method {cls.name}: bands on faces need a synthesis of its own (own_synthesis)")
    if cls.own_synthesis and (cls.has_base or cls.reconstruction is Method.reconstruction):
        raise TypeError(f"method {cls.name}: own_synthesis needs a reconstruction() and no has_base")
    if cls.Params.model_config.get("extra") != "forbid":
        raise TypeError(f"method {cls.name}: its Params must forbid unknown fields (extra='forbid')")
    knobs = [knob for knob in (cls.time_knob, cls.memory_knob) if knob not in cls.Params.model_fields]
    if knobs:
        raise TypeError(f"method {cls.name}: its limits name parameters it does not have: {knobs}")
    named = (*cls.form, *cls.quick_params, *cls.cost_params)
    unknown = [name for name in named if name not in cls.Params.model_fields]
    if unknown:
        raise TypeError(
            f"method {cls.name}: form, quick_params or cost_params name parameters it does not have: {unknown}"
        )
    METHODS.register(cls())
    return cls


def resolve_params(method: str, **params) -> dict:
    """Validate ``params`` for ``method`` and fill every default.

    Raises
    ------
    ParameterError
        naming the first offending parameter and its allowed range (or the method).
    """
    return METHODS.lookup(method).resolve(params)


def flow(vertices, faces=None, method: str = "m1", solver: str | None = None, **params) -> Flow:
    """The flow of ``method`` on a mesh, step by step.

    Parameters
    ----------
    vertices : (n, 3) array, or a :class:`~shapespectra.intake.Mesh` (then ``faces`` is ``None``)
    faces : (m, 3) int array
    method : a :class:`FlowMethod`'s name (every method but the linear ``lb``)
    **params : the method's parameters (see its module)

    Returns
    -------
    Flow
        iterate it for :class:`~shapespectra.flows.FlowState` ``(step, t, u)``; ``u`` is
        ``(n, 3)``, or ``(n, 1)`` for ``m3``, in normalised units. ``flow.params`` holds every
        parameter used.
    """
    chosen = METHODS.lookup(method)
    if not isinstance(chosen, FlowMethod):
        raise ParameterError(
            "method", f"{method!r} is linear and has no flow; use decompose(method={method!r})"
        )
    mesh = as_mesh(vertices, faces)
    resolved = chosen.resolve(params)
    chosen.check_mesh(resolved, len(mesh.vertices), mesh.components)
    return chosen.flow(Geometry.from_mesh(mesh.vertices, mesh.faces), resolved, solver)


METHODS.discover(__name__)

PLUGIN_GROUP = "shapespectra.methods"
"""The entry point group of methods other installed packages add: each names a :class:`Method`
subclass (registered here, as :func:`register` would) or a module that registers its own."""

METHODS.plugins_from(PLUGIN_GROUP, register)

PLUGINS: list[str] = METHODS.plugins
"""The methods installed packages added, by name, once loaded (:func:`load_plugins`)."""


def load_plugins() -> list[str]:
    """Register the methods of :data:`PLUGIN_GROUP`'s entry points now, if not yet (listing
    :data:`METHODS`, or asking it for a name it does not hold, does it by itself)."""
    return METHODS.load_plugins()
