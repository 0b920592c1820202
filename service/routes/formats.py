"""/v1/formats: the mesh formats this service reads and writes, and the encodings it writes them in."""

from __future__ import annotations

from fastapi import APIRouter

import shapespectra as ss
from shapespectra.formats import READERS

from ..schemas import FormatsPublic, WrittenFormat

router = APIRouter(prefix="/v1", tags=["formats"])


@router.get("/formats", response_model=FormatsPublic)
def list_formats() -> FormatsPublic:
    """What an upload may be (``read``) and what a result may be asked for as (``write``, with the
    ``compress`` encodings this installation has: ``meshopt`` needs the optional meshoptimizer)."""
    return FormatsPublic(
        read={reader.name: reader.description for reader in READERS.values()},
        write={
            fmt.name: WrittenFormat(
                media_type=fmt.media_type,
                description=fmt.description,
                compress=list(fmt.installed_compressions()),
            )
            for fmt in ss.EXPORT_FORMATS.values()
        },
    )
