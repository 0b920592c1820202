"""Request and response bodies, one family per resource.

Method names and export formats are checked against the library's registries when a request
arrives (and listed from them in the OpenAPI document), so a new method or format needs nothing
here.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

import shapespectra as ss
from shapespectra.filters import Transfer

Status = Literal["queued", "running", "finished", "failed", "canceled", "expired"]
DEFAULT_METHOD = ss.DEFAULT_METHOD
DEFAULT_FORMAT = "glb"


def _registered(registry):
    """A validator that accepts the names in ``registry`` (read when a request arrives)."""

    def check(name: str) -> str:
        if name not in registry:
            raise PydanticCustomError(
                "unknown", "must be one of {names}, got '{got}'", {"names": ", ".join(registry), "got": name}
            )
        return name

    return AfterValidator(check)


MethodName = Annotated[
    str,
    _registered(ss.METHODS),
    Field(description="a method of /v1/methods", json_schema_extra=lambda s: s.update(enum=list(ss.METHODS))),
]
FormatName = Annotated[
    str,
    _registered(ss.EXPORT_FORMATS),
    Field(description="an export format", json_schema_extra=lambda s: s.update(enum=list(ss.EXPORT_FORMATS))),
]


class MeshPublic(BaseModel):
    id: str = Field(description="hash of the cleaned geometry")
    vertices: int
    faces: int
    components: int
    up_axis: Literal["y", "z"] = Field(
        "y", description="the axis most likely up (glTF: y; a flat base facing -z: z); a viewer's first guess"
    )
    scene_meshes: int = Field(
        1,
        description="meshes in the uploaded scene (a GLB's); with more than one, parts=each can filter each on its own",
    )
    area: float
    bbox: list[list[float]] = Field(description="[[xmin, ymin, zmin], [xmax, ymax, zmax]]")
    report: dict[str, Any] = Field(description="what the intake found and cleaned")
    cleaned: dict[str, int] = Field(
        default_factory=dict, description="the cleaning steps that changed the mesh, with their counts"
    )
    answer_format: str = Field(
        "glb",
        description="the format its /file and its decompositions' /filter answer in without ?format=: the "
        "upload's own when it is kept (report.asset), else glb",
    )


Parts = Annotated[
    Literal["together", "each"],
    Field(
        description="a scene of several meshes (a GLB's mesh.scene_meshes > 1) decomposed as one shape, or "
        "each mesh on its own, with its own scale (the flows only, not lb); for one mesh both are the same"
    ),
]


class DecompositionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mesh_id: str
    method: MethodName = DEFAULT_METHOD
    params: dict[str, Any] = Field(
        default_factory=dict, description="method parameters (see /v1/methods); defaults fill the rest"
    )
    band_dtype: Literal["float32", "float16"] = Field(
        "float32",
        description="storage of the cached bands; float16 halves them (error about 7e-5 of the mesh size, bench/README.md)",
    )
    parts: Parts = "together"


class Band(BaseModel):
    index: int
    t_start: float
    t_end: float
    energy: float


class Spectrum(BaseModel):
    t: list[float]
    S: list[float]
    time_axis: Literal["log", "linear"] = Field(
        description="how t reads best: geometric schedules and lb are log"
    )


class BandsLayout(BaseModel):
    """How ``GET /v1/decompositions/{id}/bands`` is laid out (little-endian).

    ``encoding=float32`` (the default): the all-pass vertices float32 ``(vertices, 3)``, then for
    each band its displacement per unit of gain ``D_b`` float32 ``(vertices, 3)``, then uint32
    faces ``(faces, 3)``, no padding. ``encoding=int16``: the all-pass vertices, then one float32
    scale per band, then each band as int16 ``(vertices, 3)`` padded to 4 bytes (``D_b = q *
    scale``) where its scale is positive, float32 where it is 0, then the faces
    (``shapespectra.compact``). The filtered mesh for gains ``g_b`` is
    ``V = allpass + sum_b (g_b - 1) D_b``, for every method whose ``recombine`` is ``client``.
    A method with a synthesis of its own (``ntv``: filtered normals, then a Poisson
    reconstruction, not affine in the gains) has no displacements: ``recombine`` is ``service``,
    ``GET .../bands`` is refused (422) and every change is ``POST .../filter``.
    """

    vertices: int
    faces: int
    bands: int
    recombine: Literal["client", "service"] = Field(
        "client",
        description="client: V = allpass + sum_b (g_b - 1) D_b from GET .../bands; service: the "
        "synthesis is not affine in the gains, ask POST .../filter for each change",
    )
    gain_range: list[float] = Field(
        default_factory=lambda: list(ss.compact.GAIN_RANGE),
        description="the gains a client should offer: int16 bands keep their error bound over this range",
    )


class Checks(BaseModel):
    """What a decomposition was checked for before it was kept (``shapespectra.guards``)."""

    allpass_error: float = Field(
        description="the largest distance of the all-pass synthesis from the input, in the shape's size "
        f"(the diagonal of its bounding box); at most {ss.guards.ALLPASS_TOLERANCE:g}, or the job fails"
    )
    largest_band: float = Field(
        description="the largest displacement a band carries per unit of gain, in the shape's size "
        f"(ntv: of its normals); at most {ss.guards.BAND_LIMIT:g}, or the job fails"
    )


class PartStop(BaseModel):
    """A part of the mesh that collapsed before the flow ended and was held there (m2)."""

    part: int = Field(description="the part's index among the mesh's connected components")
    vertices: int
    area_share: float = Field(description="its share of the mesh's area")
    step: int = Field(description="the last step it took")
    t: float = Field(description="the time of that step: its coarsest scale is in the band holding it")


class DecompositionPublic(BaseModel):
    id: str
    status: Status
    progress: float = Field(ge=0, le=1)
    mesh_id: str
    method: str
    params: dict[str, Any]
    band_dtype: str = "float32"
    parts: Parts = "together"
    error: str | None = None
    bands: list[Band] | None = None
    spectrum: Spectrum | None = None
    presets: dict[str, list[float]] | None = Field(
        None, description="named gains: smooth, enhance, exaggerate"
    )
    bytes: int | None = Field(None, description="size of the cached bands")
    stop_reason: str | None = Field(None, description="why the flow ended before its last step, or null")
    steps_run: int | None = Field(None, description="flow steps taken (lb: eigenpairs computed)")
    solver: str | None = Field(
        None,
        description="the sparse solver backend the flow used, and any hand-over to a more robust one "
        "after a factorisation failed",
    )
    checks: Checks | None = Field(None, description="what the decomposition was checked for, when finished")
    part_stops: list[PartStop] | None = Field(
        None, description="parts that collapsed before the flow ended and were held there, when finished"
    )
    layout: BandsLayout | None = Field(None, description="shape of GET .../bands, when finished")
    links: dict[str, str] = Field(default_factory=dict)


class FilterRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    gains: list[float] | None = Field(None, description="one gain per band, finest first; 1 keeps a band")
    transfer: Transfer | None = Field(None, description="a transfer function H(t) instead of gains")
    untangle: bool = Field(
        ss.DEFAULT_UNTANGLE,
        description="mend the faces the filter turns over (more than 90 degrees from the input's), moving only "
        "the vertices around them; the response's X-Untangled header says what it did. Never changes an "
        "all-pass filter",
    )

    @model_validator(mode="after")
    def _one_of(self) -> FilterRequest:
        if self.gains is not None and self.transfer is not None:
            raise ValueError("give gains or transfer, not both")
        return self


class UntangleResult(BaseModel):
    faces_found: int = Field(description="tangled faces in the filtered mesh")
    faces_left: int = Field(description="faces still tangled after untangling")
    vertices: list[int] = Field(description="the vertices untangling moved")
    positions: list[tuple[float, float, float]] = Field(description="where they are in the filtered mesh")


class Gains(BaseModel):
    gains: list[float] = Field(description="one gain per band, finest first")


MAX_BATCH_ITEMS = 1000
"""The most meshes one batch takes."""


class BatchCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mesh_ids: list[str] = Field(min_length=1, max_length=MAX_BATCH_ITEMS)
    method: MethodName = DEFAULT_METHOD
    params: dict[str, Any] = Field(default_factory=dict)
    parts: Parts = "together"
    filter: FilterRequest = Field(default_factory=FilterRequest)
    format: FormatName = DEFAULT_FORMAT


class BatchItem(BaseModel):
    mesh_id: str
    decomposition_id: str
    status: Status
    progress: float
    error: str | None = None
    result: str | None = Field(None, description="URL of the filtered mesh once finished")


class BatchPublic(BaseModel):
    id: str
    status: Literal["running", "finished", "failed"]
    progress: float = Field(description="over every item of the batch")
    total: int = Field(description="how many items the batch has")
    offset: int = Field(0, description="the index of the first item listed (?offset=)")
    items: list[BatchItem] = Field(description="the items offset to offset + limit (?limit=, all by default)")


class MethodPublic(BaseModel):
    description: str = Field(description="what it is, in one line")
    reference: str = Field(description="where it is in the paper")
    channels: int = Field(description="values per vertex (or face) of its bands")
    bands_on: Literal["vertices", "faces"] = Field("vertices", description="where its bands live")
    recombine: Literal["client", "service"] = Field(
        "client",
        description="client: its synthesis is affine in the gains (GET .../bands and recombine); "
        "service: it has a synthesis of its own, every change is POST .../filter",
    )
    form: list[str] = Field(description="the parameters a form shows first")
    parts: list[str] = Field(description="the parts= it takes: together, and each for the flows")
    params: dict[str, dict[str, Any]] = Field(
        description="JSON schema of each parameter, its range bounded by this service's limits"
    )


class WrittenFormat(BaseModel):
    media_type: str
    description: str
    compress: list[str] = Field(
        description="the encodings of ?compress= this installation writes, plainest first"
    )


class FormatsPublic(BaseModel):
    read: dict[str, str] = Field(
        description="upload formats (a file's suffix or ?format=), with a line on each"
    )
    write: dict[str, WrittenFormat] = Field(description="result formats (?format=)")
