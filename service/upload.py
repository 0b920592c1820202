"""Reading an upload into a temporary file, with a byte limit checked while it streams in.

The body is never held in memory whole: a raw body goes to a spooled temporary file, and a
multipart body is parsed as it arrives (python-multipart's parser), its ``file`` part written
straight to a spooled temporary file (in memory up to :data:`SPOOL_BYTES`, on disk past it) and
every other part dropped as it arrives; a body of more than :data:`MAX_PARTS` parts is refused.
A file still being written when the upload fails is deleted there and then.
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
from python_multipart.multipart import MultipartParser, parse_options_header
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


MAX_PARTS = 16
"""Parts a multipart upload may hold (the file, and a few form fields a browser adds)."""


class _Parts:
    """The parts of a multipart body as python-multipart's parser finds them: the first named
    ``file`` is written to a spooled temporary file of its own, every other part is counted and
    dropped. Whatever happens, :meth:`close` deletes what it holds."""

    def __init__(self):
        self.count = 0
        self.headers: list[tuple[bytes, bytes]] = []
        self.field, self.value = b"", b""
        self.writing: tempfile.SpooledTemporaryFile | None = None
        self.name: str | None = None
        self.size = 0
        self.found: Upload | None = None

    def callbacks(self) -> dict:
        return {
            "on_part_begin": self.begin,
            "on_header_field": lambda data, start, end: self._add("field", data[start:end]),
            "on_header_value": lambda data, start, end: self._add("value", data[start:end]),
            "on_header_end": self.header_end,
            "on_headers_finished": self.headers_finished,
            "on_part_data": self.data,
            "on_part_end": self.end,
        }

    def begin(self) -> None:
        self.count += 1
        if self.count > MAX_PARTS:
            raise MalformedBody(
                f"the multipart body holds more than {MAX_PARTS} parts; send the mesh as its field 'file' alone"
            )
        self.headers, self.field, self.value = [], b"", b""

    def _add(self, which: str, data: bytes) -> None:
        setattr(self, which, getattr(self, which) + data)  # (python-multipart bounds a part's headers)

    def header_end(self) -> None:
        self.headers.append((self.field.lower(), self.value))
        self.field, self.value = b"", b""

    def headers_finished(self) -> None:
        disposition = dict(self.headers).get(b"content-disposition", b"")
        _, options = parse_options_header(disposition)
        if options.get(b"name") == b"file" and self.found is None:
            self.writing = tempfile.SpooledTemporaryFile(max_size=SPOOL_BYTES)
            filename = options.get(b"filename")
            self.name = filename.decode(errors="replace") if filename else None
            self.size = 0

    def data(self, data: bytes, start: int, end: int) -> None:
        if self.writing is not None:
            self.writing.write(data[start:end])
            self.size += end - start

    def end(self) -> None:
        if self.writing is not None:
            self.writing.seek(0)
            self.found, self.writing = Upload(self.writing, self.name, self.size), None

    def close(self) -> None:
        for file in (self.writing, self.found.file if self.found else None):
            if file is not None:
                file.close()
        self.writing = self.found = None


async def _read_multipart(request: Request, content_type: str, limit: int) -> Upload:
    _, options = parse_options_header(content_type)
    boundary = options.get(b"boundary")
    if not boundary:
        raise MalformedBody("the multipart body could not be parsed: its Content-Type names no boundary")
    parts = _Parts()
    try:
        parser = MultipartParser(boundary, parts.callbacks())
        received = 0
        async for chunk in request.stream():
            received += len(chunk)
            if received > limit + MULTIPART_OVERHEAD:
                raise UploadTooLarge(limit)
            parser.write(chunk)
        parser.finalize()
    except (UploadTooLarge, MalformedBody, ClientDisconnect):  # (a disconnect: answered by the app's handler)
        parts.close()
        raise
    except Exception as exc:  # python-multipart raises its own parse errors
        parts.close()
        raise MalformedBody(f"the multipart body could not be parsed: {exc}") from None
    if parts.found is None:
        parts.close()
        raise ParameterError("file", "the multipart body has no field named 'file'")
    if parts.found.size > limit:
        parts.close()
        raise UploadTooLarge(limit)
    return parts.found
