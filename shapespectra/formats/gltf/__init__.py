"""glTF 2.0, binary (GLB) and JSON (glTF): one package, a module per part.

:mod:`.container` is the GLB container (magic, chunks, component types); :mod:`.reading` reads
an upload of either form; :mod:`.writing` writes results as GLB (:class:`~.writing.GlbEncoder`);
:mod:`.keeping` writes an uploaded GLB back whole with filtered positions
(:class:`~.keeping.GlbAsset`), and :mod:`.compression` re-encodes a kept one (quantised, meshopt).
A glTF (JSON) upload is read, and written back as bare geometry.
"""

from __future__ import annotations

from .. import FORMATS, ExportFormat, Format, Keeper, Reader
from .container import MAGIC
from .keeping import GlbAsset
from .reading import read_glb, read_gltf
from .writing import COMPRESSIONS, GlbEncoder


def compress_kept(source: bytes, compress: str) -> tuple[bytes, list[str]]:
    """A kept GLB as it is in ``compress`` (:func:`.compression.compress_glb`)."""
    from .compression import compress_glb  # (loaded when a kept GLB is first compressed)

    return compress_glb(source, compress)


def kept_compression(asset: GlbAsset, compress: str):
    """What writes one kept GLB's filtered positions in ``compress`` (:class:`.compression.GlbCompression`)."""
    from .compression import GlbCompression

    return GlbCompression.for_asset(asset, compress)


FORMATS.register(
    Format(
        "glb",
        rank=0,
        reader=Reader(
            "glb", "glTF 2.0 binary (GLB)", read_glb, lambda head, size: head.startswith(MAGIC), sniff_order=0
        ),
        writer=ExportFormat(
            "glb",
            "model/gltf-binary",
            "binary glTF 2.0 with normals",
            GlbEncoder,
            vertex_dtype="float32",
            compressions=COMPRESSIONS,
            needs=(("meshopt", "meshoptimizer"),),
        ),
        keeper=Keeper(GlbAsset, compress=compress_kept, compression=kept_compression),
        y_up=True,
    )
)
FORMATS.register(
    Format(
        "gltf",
        rank=1,
        reader=Reader(
            "gltf",
            "glTF 2.0 JSON (buffers as data: URIs, or files of its zip)",
            read_gltf,
            lambda head, size: head[:512].lstrip().startswith(b"{"),
            sniff_order=10,
        ),
        not_kept="a glTF (JSON) file is written back as bare geometry; send it as GLB to keep its materials, "
        "textures and nodes",
        y_up=True,
    )
)
