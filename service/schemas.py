"""Request and response bodies, one family per resource."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from shapespectra.filters import Transfer
from shapespectra.params import METHODS

Status = Literal["queued", "running", "finished", "failed", "expired"]


class MeshPublic(BaseModel):
    id: str = Field(description="hash of the cleaned geometry")
    vertices: int
    faces: int
    components: int
    area: float
    bbox: list[list[float]] = Field(description="[[xmin, ymin, zmin], [xmax, ymax, zmax]]")
    report: dict[str, Any] = Field(description="what the intake found and cleaned")


class DecompositionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mesh_id: str
    method: Literal["naive", "m1", "m2", "m3", "lb"] = "m3"
    params: dict[str, Any] = Field(
        default_factory=dict, description="method parameters; defaults fill the rest"
    )
    band_dtype: Literal["float32", "float16"] = Field(
        "float32",
        description="storage of the cached bands; float16 halves them (error about 7e-5 of the mesh size, bench/README.md)",
    )


class Band(BaseModel):
    index: int
    t_start: float
    t_end: float
    energy: float


class Spectrum(BaseModel):
    t: list[float]
    S: list[float]


class BandsLayout(BaseModel):
    """How ``GET /v1/decompositions/{id}/bands`` is laid out (little-endian, no padding).

    float32 ``f0`` ``(vertices, channels)``, then each band ``(vertices, channels)``, then for m3
    (``has_base``) float32 ``base`` and ``direction`` ``(vertices, 3)``, then uint32 faces
    ``(faces, 3)``. Input-space vertices are ``center + scale * V`` with ``V = f`` (3 channels) or
    ``V = base + direction * f`` (1 channel), where ``f = f0 + sum_b (g_b - 1) band_b``.
    """

    vertices: int
    faces: int
    channels: int
    bands: int
    has_base: bool
    center: list[float]
    scale: float


class DecompositionPublic(BaseModel):
    id: str
    status: Status
    progress: float = Field(ge=0, le=1)
    mesh_id: str
    method: str
    params: dict[str, Any]
    band_dtype: str = "float32"
    error: str | None = None
    bands: list[Band] | None = None
    spectrum: Spectrum | None = None
    bytes: int | None = Field(None, description="size of the cached bands")
    stop_reason: str | None = None
    layout: BandsLayout | None = Field(None, description="shape of GET .../bands, when finished")
    links: dict[str, str] = Field(default_factory=dict)


class FilterRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    gains: list[float] | None = Field(None, description="one gain per band; 1 keeps a band as it is")
    transfer: Transfer | None = Field(None, description="a transfer function H(t) instead of gains")

    @model_validator(mode="after")
    def _one_of(self) -> FilterRequest:
        if self.gains is not None and self.transfer is not None:
            raise ValueError("give gains or transfer, not both")
        return self


class BatchCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mesh_ids: list[str] = Field(min_length=1, max_length=1000)
    method: Literal["naive", "m1", "m2", "m3", "lb"] = "m3"
    params: dict[str, Any] = Field(default_factory=dict)
    filter: FilterRequest = Field(default_factory=FilterRequest)
    format: Literal["glb", "obj", "ply", "stl"] = "glb"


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
    progress: float
    items: list[BatchItem]


assert set(METHODS) == {"naive", "m1", "m2", "m3", "lb"}
