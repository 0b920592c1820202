"""ShapeSpectra: nonlinear spectral processing of 3D shapes via zero-homogeneous flows.

An implementation of Brokman & Gilboa, "Nonlinear Spectral Processing of Shapes via
Zero-Homogeneous Flows" (SSVM 2021); conventions in ``docs/method.md``.

>>> import shapespectra as ss
>>> mesh = ss.load_mesh("bunny.obj")                        # doctest: +SKIP
>>> dec = ss.decompose(mesh, method="m3")                   # doctest: +SKIP
>>> smooth = dec.synthesize(transfer={"kind": "lowpass", "cutoff": 1e-3})   # doctest: +SKIP
"""

from . import asset_compression, assets, compact, intake, methods, parts
from .bands import BandTable, Synthesizer
from .decomposition import ALGORITHM_VERSION, Decomposition, decompose, warm_up
from .errors import DecompositionFileError, FlowError, MeshError, ParameterError, ShapeSpectraError
from .export import EXPORT_FORMATS, export_mesh, mesh_encoder, write_mesh
from .filters import PRESETS, Transfer
from .flows import Flow, FlowState
from .intake import FORMATS, Mesh, ReadLimits, clean_mesh, load_mesh
from .methods import DEFAULT_METHOD, METHODS, FlowMethod, Method, flow, register, resolve_params
from .parts import decompose_parts, part_labels
from .untangle import DEFAULT_UNTANGLE, Untangled, Untangler

__version__ = "0.1.0"

methods.load_plugins()  # last: a plug-in's module imports this package

__all__ = [
    "ALGORITHM_VERSION",
    "DEFAULT_METHOD",
    "DEFAULT_UNTANGLE",
    "EXPORT_FORMATS",
    "FORMATS",
    "METHODS",
    "PRESETS",
    "BandTable",
    "Decomposition",
    "DecompositionFileError",
    "Flow",
    "FlowError",
    "FlowMethod",
    "FlowState",
    "Mesh",
    "MeshError",
    "Method",
    "ParameterError",
    "ReadLimits",
    "ShapeSpectraError",
    "Synthesizer",
    "Transfer",
    "Untangled",
    "Untangler",
    "asset_compression",
    "assets",
    "clean_mesh",
    "compact",
    "decompose",
    "decompose_parts",
    "export_mesh",
    "flow",
    "intake",
    "load_mesh",
    "mesh_encoder",
    "part_labels",
    "parts",
    "register",
    "resolve_params",
    "warm_up",
    "write_mesh",
]
