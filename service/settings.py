"""The API's settings: HTTP, uploads and their readers, CORS, the re-filter cache, /metrics.

:class:`ServiceSettings` adds them to the store's (:class:`store.Settings`), which the API reads as
well: one class, read from the environment by pydantic-settings, each field an environment
variable of the same name in upper case.
"""

from __future__ import annotations

import functools

from pydantic import Field, SecretStr

from shapespectra.intake import ReadLimits
from store import Settings


class ServiceSettings(Settings):
    """The settings of an API process: the store's, and the HTTP server's and the upload readers'."""

    max_upload_bytes: int = Field(200 * 1024 * 1024, description="largest accepted upload")
    max_request_bytes: int = Field(
        1024 * 1024, description="largest accepted request body other than an upload"
    )
    request_header_timeout_seconds: float = Field(
        10,
        description="a request's headers must be complete this long after its first byte, or the connection closes",
    )
    request_body_timeout_seconds: float = Field(
        30,
        description="a request body that sends nothing for this long is answered 408; after this long, one that "
        "arrives slower than REQUEST_BODY_MIN_RATE is too",
    )
    request_body_min_rate: float = Field(
        16 * 1024, ge=0, description="bytes a second a request body must average (0: no minimum)"
    )
    max_header_bytes: int = Field(
        64 * 1024, ge=1024, description="a request's line and headers, together; larger ones are answered 431"
    )
    limit_concurrency: int = Field(
        1000,
        description="connections and requests an API process serves at once; more get a 503 (/healthz and /readyz "
        "are served anyway)",
    )
    max_concurrent_refilters: int = Field(
        64,
        ge=1,
        description="re-filters, band and file downloads an API process takes on at once (as many run as it has "
        "cores, the rest wait); more are shed with 503 and Retry-After",
    )
    intake_processes: int = Field(
        2,
        ge=0,
        description="processes that read uploads, beside the API, each one upload at a time (0: read in the API's "
        "threads, for tests and embedding)",
    )
    intake_memory_bytes: int = Field(8 * 1024**3, description="address space each upload reader may use")
    intake_seconds: float = Field(
        120, gt=0, description="longest an upload may take to be read (waiting for a free reader included)"
    )
    max_vertices: int = Field(2_000_000, description="largest accepted mesh")
    max_faces_per_vertex: float = Field(
        ReadLimits.max_faces_per_vertex,
        gt=0,
        description="faces a vertex of an uploaded mesh after cleaning, on average (a closed mesh has about 2)",
    )
    max_gltf_nodes: int = Field(ReadLimits.max_gltf_nodes, description="nodes of an uploaded glTF scene")
    max_gltf_primitives: int = Field(
        ReadLimits.max_gltf_primitives, description="mesh primitives an uploaded glTF declares"
    )
    max_gltf_instances: int = Field(
        ReadLimits.max_gltf_instances,
        description="mesh primitives an uploaded glTF's scene places (each node placing a mesh counts)",
    )
    max_gltf_accessors: int = Field(
        ReadLimits.max_gltf_accessors, description="accessors an uploaded glTF declares"
    )
    max_gltf_images: int = Field(ReadLimits.max_gltf_images, description="images an uploaded glTF declares")
    max_zip_members: int = Field(ReadLimits.max_zip_members, description="members of an uploaded zip")
    max_image_pixels: int = Field(
        ReadLimits.max_image_pixels,
        description="pixels of any image an upload carries (width x height, from its header)",
    )
    cors_origins: list[str] = Field(
        default_factory=list, description="origins allowed by CORS (none: CORS off)"
    )
    refilter_cache_bytes: int = Field(
        512 * 1024**2, description="memory each API process keeps for re-filtering recent decompositions"
    )
    metrics_key: SecretStr | None = Field(
        None,
        description="the key `/metrics` needs (`Authorization: Bearer <key>`; unset: any of API_KEYS, and with "
        "no API keys /metrics is open)",
    )

    def read_limits(self) -> ReadLimits:
        """The limits of reading one upload (a zip unpacked, a glTF's accessors decoded, count
        against MAX_UPLOAD_BYTES)."""
        return ReadLimits(
            max_vertices=self.max_vertices,
            max_faces_per_vertex=self.max_faces_per_vertex,
            max_gltf_nodes=self.max_gltf_nodes,
            max_gltf_primitives=self.max_gltf_primitives,
            max_gltf_instances=self.max_gltf_instances,
            max_gltf_accessors=self.max_gltf_accessors,
            max_gltf_images=self.max_gltf_images,
            max_zip_members=self.max_zip_members,
            max_inflated_bytes=self.max_upload_bytes,
            max_image_pixels=self.max_image_pixels,
        )


@functools.cache
def get_service_settings() -> ServiceSettings:
    """The API's settings of this process's environment, read once.

    Returns
    -------
    ServiceSettings
        The same instance on every call (``get_service_settings.cache_clear()`` reads the
        environment again).
    """
    return ServiceSettings()
