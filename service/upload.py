"""Reading an upload into a temporary file, with a byte limit checked while it streams in.

The body is never held in memory whole: a raw body goes to a spooled temporary file, and a
multipart body is parsed as it arrives, its ``file`` part written straight to a temporary file
(python-multipart keeps parts up to :data:`SPOOL_BYTES` in memory, larger ones on disk). The
library then reads binary PLY, STL and GLB from that file straight into arrays. A part still
being written when the upload fails is deleted when the parser is collected.
"""

from __future__ import annotations

import io
import mmap
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import BinaryIO

from fastapi import Request
from python_multipart import create_form_parser
from python_multipart.multipart import File
from starlette.requests import ClientDisconnect

from shapespectra import ParameterError

from .errors import MalformedBody, UploadTooLarge

SPOOL_BYTES = 8 * 1024 * 1024
"""Uploads larger than this go to a temporary file instead of memory."""

MULTIPART_OVERHEAD = 64 * 1024
"""Bytes of multipart framing allowed on top of the limit."""


@dataclass
class Upload:
    """An uploaded file: ``file`` is positioned at its start; close it (or use ``with``) when done."""

    file: BinaryIO
    name: str | None
    size: int

    def fileno(self) -> int | None:
        """The descriptor of the temporary file the upload is in, or ``None`` while it is in memory."""
        raw = getattr(self.file, "_file", self.file)  # a rolled-over SpooledTemporaryFile's file
        try:
            raw.flush()
            return raw.fileno()
        except (AttributeError, OSError, io.UnsupportedOperation):
            return None

    def bytes(self) -> bytes:
        """The whole upload (for small ones: held in memory anyway)."""
        self.file.seek(0)
        return self.file.read()

    @contextmanager
    def mapped(self) -> Iterator[memoryview]:
        """The whole upload without a copy in this process's memory: a read-only map of its file
        (its bytes, while it is in memory), for as long as the ``with`` block lasts."""
        fd = self.fileno()
        if fd is None or not self.size:
            yield memoryview(self.bytes())
            return
        with mmap.mmap(fd, 0, access=mmap.ACCESS_READ) as mapping, memoryview(mapping) as view:
            yield view

    def __enter__(self) -> Upload:
        return self

    def __exit__(self, *exc: object) -> None:
        self.file.close()


async def read_upload(request: Request, limit: int) -> Upload:
    """The mesh file: multipart field ``file``, or the raw body.

    Raises :class:`UploadTooLarge` as soon as more than ``limit`` bytes have arrived (or the
    declared length is larger), :class:`MalformedBody` for a multipart body that does not parse,
    :class:`~shapespectra.ParameterError` for one without a ``file`` field.
    """
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit + MULTIPART_OVERHEAD:
        raise UploadTooLarge(limit)
    content_type = request.headers.get("content-type", "")
    if content_type.startswith("multipart/form-data"):
        return await _read_multipart(request, content_type, limit)
    spool = tempfile.SpooledTemporaryFile(max_size=SPOOL_BYTES)
    try:
        size = 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                raise UploadTooLarge(limit)
            spool.write(chunk)
    except BaseException:
        spool.close()
        raise
    spool.seek(0)
    return Upload(spool, None, size)


async def _read_multipart(request: Request, content_type: str, limit: int) -> Upload:
    found: list[Upload] = []

    def on_file(part: File) -> None:
        if part.field_name == b"file" and not found:
            part.file_object.seek(0)
            name = part.file_name.decode(errors="replace") if part.file_name else None
            found.append(Upload(part.file_object, name, part.size))
        else:
            part.close()

    try:
        parser = create_form_parser(
            {"Content-Type": content_type.encode()},
            on_field=None,
            on_file=on_file,
            config={"MAX_MEMORY_FILE_SIZE": SPOOL_BYTES},
        )
        received = 0
        async for chunk in request.stream():
            received += len(chunk)
            if received > limit + MULTIPART_OVERHEAD:
                raise UploadTooLarge(limit)
            parser.write(chunk)
        parser.finalize()
    except UploadTooLarge:
        _close(found)
        raise
    except ClientDisconnect:  # answered by the app's handler (service.errors)
        _close(found)
        raise
    except Exception as exc:  # python-multipart raises its own parse errors
        _close(found)
        raise MalformedBody(f"the multipart body could not be parsed: {exc}") from None
    if not found:
        raise ParameterError("file", "the multipart body has no field named 'file'")
    if found[0].size > limit:
        _close(found)
        raise UploadTooLarge(limit)
    return found[0]


def _close(uploads: list[Upload]) -> None:
    for upload in uploads:
        upload.file.close()
