"""Domain errors of the library.

Every error a user can cause is one of these; each message says what to change. The service maps
them to HTTP once (``MeshError`` -> 422, ``ParameterError`` -> 422).
"""

from __future__ import annotations


class ShapeSpectraError(Exception):
    """Base class of every error the library raises on purpose."""


class MeshError(ShapeSpectraError, ValueError):
    """The mesh cannot be used: unreadable, no faces, non-finite coordinates, too large, ..."""


class ParameterError(ShapeSpectraError, ValueError):
    """A parameter is outside its allowed range; the message names it and the range."""

    def __init__(self, name: str, message: str):
        self.name = name
        super().__init__(f"{name}: {message}")


class FlowError(ShapeSpectraError):
    """A flow could not produce a usable decomposition (it stopped before its second step)."""


class MissingExtra(ShapeSpectraError, ImportError):
    """A part of the library (or a command) needs an optional extra that is not installed; the
    message names the ``pip install`` that adds it."""


class DecompositionFileError(ShapeSpectraError, ValueError):
    """A file is not a readable ShapeSpectra decomposition."""
