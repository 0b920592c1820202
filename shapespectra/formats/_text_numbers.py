"""The numbers of a text format, read in one pass by NumPy: every number of a body of text, and
for each line that holds any, where its numbers start and how many it holds (OFF, OBJ)."""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import MeshError

_SPACE = np.zeros(256, dtype=bool)
_SPACE[[9, 10, 11, 12, 13, 32]] = True


def numbers_by_line(body: bytes, refusal: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every number of ``body`` ``(N,)`` float64, and for each line holding any: the index of
    its first number ``(L,)`` and how many it holds ``(L,)``; :class:`MeshError` with the message
    ``refusal`` at a token that is no number."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy warns, and stops, at a token that is no number
        try:
            values = np.fromstring(body, sep=" ") if body.strip() else np.zeros(0)
        except (DeprecationWarning, ValueError):
            values = None
    buffer = np.frombuffer(body, np.uint8)
    space = _SPACE[buffer]
    starts = space[:-1].copy()  # a token starts where a space is followed by something else
    np.logical_and(starts, ~space[1:], out=starts)
    starts = np.flatnonzero(starts) + 1
    if len(buffer) and not space[0]:
        starts = np.concatenate([[0], starts])
    del space
    if values is None or len(values) != len(starts):
        raise MeshError(refusal)
    lines = np.searchsorted(np.flatnonzero(buffer == 10), starts)  # non-decreasing
    del starts
    first = np.flatnonzero(np.concatenate([[True], lines[1:] != lines[:-1]])) if len(lines) else lines
    count = np.diff(np.append(first, len(lines)))
    return values, first, count
