"""Reading an upload with bounded memory and a byte limit checked while it streams in."""

from __future__ import annotations

import tempfile

from fastapi import Request
from python_multipart import parse_form

from .errors import ApiError

SPOOL_BYTES = 8 * 1024 * 1024
"""Uploads larger than this go to a temporary file instead of memory."""


def _too_large(limit: int) -> ApiError:
    return ApiError(413, f"the upload is larger than the limit of {limit:,} bytes")


async def read_upload(request: Request, limit: int) -> tuple[bytes, str | None]:
    """The mesh file's bytes and its file name (multipart field ``file``, or the raw body).

    Raises 413 as soon as more than ``limit`` bytes have arrived (or the declared length is larger).
    """
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit + 64 * 1024:
        raise _too_large(limit)
    spool = tempfile.SpooledTemporaryFile(max_size=SPOOL_BYTES)
    received = 0
    async for chunk in request.stream():
        received += len(chunk)
        if received > limit + 64 * 1024:  # multipart framing is allowed some overhead
            spool.close()
            raise _too_large(limit)
        spool.write(chunk)
    spool.seek(0)
    content_type = request.headers.get("content-type", "")
    if not content_type.startswith("multipart/form-data"):
        data = spool.read()
        spool.close()
        if len(data) > limit:
            raise _too_large(limit)
        return data, None
    found: dict = {}

    def on_file(file) -> None:
        if file.field_name == b"file" and "data" not in found:
            handle = file.file_object
            handle.seek(0)
            found["data"] = handle.read()
            found["name"] = file.file_name.decode(errors="replace") if file.file_name else None

    try:
        parse_form({"Content-Type": content_type.encode()}, spool, on_field=None, on_file=on_file)
    except Exception as exc:  # python-multipart raises its own parse errors
        raise ApiError(400, f"the multipart body could not be parsed: {exc}") from None
    finally:
        spool.close()
    if "data" not in found:
        raise ApiError(422, "the multipart body has no field named 'file'")
    if len(found["data"]) > limit:
        raise _too_large(limit)
    return found["data"], found["name"]
