"""ShapeSpectra: nonlinear spectral processing of 3D shapes via zero-homogeneous flows.

An implementation of Brokman & Gilboa, "Nonlinear Spectral Processing of Shapes via
Zero-Homogeneous Flows" (SSVM 2021); conventions in ``docs/method.md``.

>>> import shapespectra as ss
>>> mesh = ss.load_mesh("bunny.obj")                        # doctest: +SKIP
>>> dec = ss.decompose(mesh, method="m3")                   # doctest: +SKIP
>>> smooth = dec.synthesize(transfer={"kind": "lowpass", "cutoff": 1e-3})   # doctest: +SKIP

Every name below is imported from its module when it is first used (SciPy's, pydantic's and the
methods' imports are most of a fresh process's fixed cost: bench/README.md, "Cold start"), so
``import shapespectra`` and a command that needs a few of them stay quick.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_SUBMODULES = ("assets", "compact", "formats", "intake", "methods", "parts")
"""The modules of the package it lists as its own (every module is reached as an attribute,
``ss.operators``, imported when first used)."""

_NAMES = {
    "bands": ("BandTable", "Synthesizer"),
    "decomposition": ("ALGORITHM_VERSION", "Decomposition", "decompose", "warm_up"),
    "errors": ("DecompositionFileError", "FlowError", "MeshError", "ParameterError", "ShapeSpectraError"),
    "filters": ("PRESETS", "Transfer"),
    "flows": ("Flow", "FlowState"),
    "formats": ("EXPORT_FORMATS", "FORMATS", "READERS", "export_mesh", "mesh_encoder", "write_mesh"),
    "intake": ("Mesh", "ReadLimits", "clean_mesh", "load_mesh"),
    "methods": ("DEFAULT_METHOD", "METHODS", "FlowMethod", "Method", "flow", "register", "resolve_params"),
    "parts": ("decompose_parts", "part_labels"),
    "untangle": ("DEFAULT_UNTANGLE", "Untangled", "Untangler"),
}
"""The public names, by the module that defines them."""

_MODULE_OF = {name: module for module, names in _NAMES.items() for name in names}

__all__ = sorted([*_SUBMODULES, *_MODULE_OF])


def __getattr__(name: str):
    if name in _MODULE_OF:
        value = getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
    elif not name.startswith("_"):  # a module of the package (``ss.methods``, ``ss.operators``)
        try:
            value = importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # once: the next use is a plain attribute
    return value


def __dir__() -> list[str]:
    return [*__all__, "__version__"]


if TYPE_CHECKING:  # what a type checker and an editor see, the same names
    from . import assets, compact, formats, intake, methods, parts  # noqa: F401
    from .bands import BandTable, Synthesizer  # noqa: F401
    from .decomposition import ALGORITHM_VERSION, Decomposition, decompose, warm_up  # noqa: F401
    from .errors import DecompositionFileError, FlowError, MeshError, ParameterError, ShapeSpectraError  # noqa: F401
    from .filters import PRESETS, Transfer  # noqa: F401
    from .flows import Flow, FlowState  # noqa: F401
    from .formats import EXPORT_FORMATS, FORMATS, READERS, export_mesh, mesh_encoder, write_mesh  # noqa: F401
    from .intake import Mesh, ReadLimits, clean_mesh, load_mesh  # noqa: F401
    from .methods import DEFAULT_METHOD, METHODS, FlowMethod, Method, flow, register, resolve_params  # noqa: F401
    from .parts import decompose_parts, part_labels  # noqa: F401
    from .untangle import DEFAULT_UNTANGLE, Untangled, Untangler  # noqa: F401
