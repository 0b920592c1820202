"""Keeping a format: whether an upload is written back whole, and its writer (:mod:`shapespectra.assets`)."""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, BinaryIO

import numpy as np

from ..assets import AssetError, KeptAsset, Plan
from ._table import FORMATS, ONLY_GEOMETRY, Parts


@dataclass(frozen=True)
class Keeper:
    """How a format's uploads are written back in their own layout.

    Attributes
    ----------
    asset : the writer's class: ``asset(source, cleaned, faces)`` reads a file (and makes its
        :class:`~shapespectra.assets.Plan`), ``asset.from_plan(source, plan, faces)`` makes it
        again from the plan; either raises :class:`~shapespectra.assets.AssetError` for a file
        it cannot keep
    declines : ``declines(stream, report)``: why an upload (a seekable binary stream, and its
        mesh's report) is not worth keeping, or ``None`` when it holds more than the bare
        geometry; it reads no more of the stream than it needs (a PLY's header tells)

    compress : ``compress(source, compress)``: a kept file as it is (no filter) in another of its
        writer's encodings, and the notes of what stayed as it was; ``None`` where a kept file is
        only written as it came
    compression : ``compression(asset, compress)``: what re-encodes one kept file's filtered
        writes (made once per file and encoding, passed to its ``write``); ``None`` as above
    media_type : the kept file's media type, where its format has no writer
    bare : the written format of a bare result in its place, where its format has no writer
    """

    asset: Callable[[bytes, np.ndarray, np.ndarray], KeptAsset]
    declines: Callable[[BinaryIO, dict], str | None] = lambda stream, report: None
    compress: Callable[[bytes, str], tuple[bytes, list[str]]] | None = None
    compression: Callable[[KeptAsset, str], Any] | None = None
    media_type: str | None = None
    bare: str | None = None


KEEPERS: Parts[Keeper] = Parts("keeper")
"""The keeper of every format whose uploads may be written back whole (a view of :data:`FORMATS`)."""


def not_kept(format: str | None) -> str:
    """Why an upload in ``format`` is written back as bare geometry, as its format says."""
    return FORMATS[format].not_kept if format in FORMATS else ONLY_GEOMETRY


def asset_from_plan(source: bytes, plan: Plan | bytes, faces: np.ndarray) -> KeptAsset:
    """The writer of a kept file from the :class:`~shapespectra.assets.Plan` made when it was read
    (no parsing of the file's geometry, no vertex search): what a process that did not read the
    upload uses."""
    plan = Plan.from_bytes(plan) if not isinstance(plan, Plan) else plan
    try:
        return KEEPERS[plan.format].asset.from_plan(source, plan, faces)
    except (KeyError, IndexError, TypeError, ValueError, struct.error) as exc:
        raise AssetError(f"the kept file does not match its plan ({type(exc).__name__}: {exc})") from None


def examine(
    stream: BinaryIO, report: dict, cleaned: np.ndarray, faces: np.ndarray
) -> tuple[dict, Plan | None, np.ndarray | None]:
    """Whether an upload can be kept and written back with its results (what the mesh's report
    says of it as ``asset``), the :class:`~shapespectra.assets.Plan` its writer made of it
    (``None`` when it is not kept), and, for a GLB of several meshes, the mesh each cleaned vertex
    came from (``(n,)``, for :func:`shapespectra.part_labels`; ``None`` otherwise).

    Parameters
    ----------
    stream : the file as uploaded, a seekable binary stream (read whole only when it may be kept)
    report : its mesh's report (its ``format``, and a zip's ``zip_member``)
    cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """
    fmt = report.get("format")
    if fmt not in KEEPERS:
        return {"format": fmt, "kept": False, "reason": not_kept(fmt)}, None, None
    keeper = KEEPERS[fmt]
    stream.seek(0)
    why = keeper.declines(stream, report)
    if why is not None:
        return {"format": fmt, "kept": False, "reason": why}, None, None
    stream.seek(0)
    try:
        kept = keeper.asset(stream.read(), cleaned, faces)
    except AssetError as exc:
        return {"format": fmt, "kept": False, "reason": f"{exc}: results are bare geometry"}, None, None
    entry = {"format": fmt, "kept": True, "notes": kept.notes}
    if kept.scene_meshes > 1:  # what parts=each decomposes apart
        entry["meshes"] = kept.scene_meshes
        return entry, kept.plan, kept.mesh_of_vertices()
    return entry, kept.plan, None
