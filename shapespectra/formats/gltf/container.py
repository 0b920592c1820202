"""The GLB container (glTF 2.0's binary form), in one place: its magic, its two chunk types, the
writer of a container and the reader of one in memory, and the accessors' component types. The
reader of an upload, which reads a stream it must not load whole (:mod:`.reading`), the writer
(:mod:`.writing`) and the kept GLB (:mod:`.keeping`, :mod:`.compression`) use these.

A GLB is a 12-byte header (``glTF``, version 2, total length), then chunks of ``(length, type)``
and their bytes, each padded to 4 bytes: the JSON document first (padded with spaces), then the
binary buffer (padded with zeros), if any.
"""

from __future__ import annotations

import json
import struct

MAGIC = b"glTF"
VERSION = 2
JSON_CHUNK = 0x4E4F534A
"""The JSON chunk's type (``b"JSON"`` little-endian)."""
BIN_CHUNK = 0x004E4942
"""The binary chunk's type (``b"BIN\\0"`` little-endian)."""
HEADER_BYTES = 12
CHUNK_HEADER_BYTES = 8

BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT, UNSIGNED_INT, FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
"""An accessor's component types (``componentType``)."""
COMPONENT_DTYPES = {
    BYTE: "i1",
    UNSIGNED_BYTE: "u1",
    SHORT: "<i2",
    UNSIGNED_SHORT: "<u2",
    UNSIGNED_INT: "<u4",
    FLOAT: "<f4",
}
"""The NumPy type of each component type, little-endian as glTF stores it."""
INDEX_DTYPES = {
    component: COMPONENT_DTYPES[component] for component in (UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT)
}
"""The component types indices may have, and their NumPy types."""
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
"""A buffer view's targets: vertex attributes, indices."""


class NotAGlb(ValueError):
    """Bytes that are not a complete GLB of a JSON chunk and a binary one (the message says how)."""


def json_text(doc: dict) -> bytes:
    """``doc`` as the JSON chunk's bytes: compact, padded with spaces to 4 bytes."""
    text = json.dumps(doc, separators=(",", ":")).encode()
    return text + b" " * (-len(text) % 4)


def head(text: bytes, binary_bytes: int | None) -> bytes:
    """The bytes before the binary chunk's: the header, the JSON chunk (``text``, padded) and the
    binary chunk's own header for ``binary_bytes`` (a multiple of 4; ``None``: no binary chunk).
    The caller writes the binary chunk's bytes after it."""
    total = HEADER_BYTES + CHUNK_HEADER_BYTES + len(text)
    if binary_bytes is not None:
        total += CHUNK_HEADER_BYTES + binary_bytes
    parts = [struct.pack("<4sII", MAGIC, VERSION, total), struct.pack("<II", len(text), JSON_CHUNK), text]
    if binary_bytes is not None:
        parts.append(struct.pack("<II", binary_bytes, BIN_CHUNK))
    return b"".join(parts)


def glb_file(doc: dict, binary: bytes | None) -> bytes:
    """A GLB of ``doc`` and its binary chunk (padded here; ``None``: none)."""
    text = json_text(doc)
    if binary is None:
        return head(text, None)
    binary = bytes(binary) + b"\0" * (-len(binary) % 4)
    return head(text, len(binary)) + binary


def read_head(data: bytes, size: int) -> tuple[int, int]:
    """The JSON chunk's length and where the chunk after it starts, from the first 20 bytes of a
    GLB of ``size`` bytes; raises :class:`NotAGlb` for one that is not a complete GLB."""
    if len(data) < HEADER_BYTES + CHUNK_HEADER_BYTES or not data.startswith(MAGIC):
        raise NotAGlb("not a GLB file: it does not start with glTF")
    _, length = struct.unpack_from("<II", data, 4)
    json_length, json_type = struct.unpack_from("<II", data, HEADER_BYTES)
    start = HEADER_BYTES + CHUNK_HEADER_BYTES
    if length > size or json_type != JSON_CHUNK or start + json_length > size:
        raise NotAGlb(
            f"not a complete GLB file: it declares {length:,} bytes and a JSON chunk of {json_length:,}, "
            f"it has {size:,}"
        )
    return json_length, start + json_length + (-json_length % 4)


def chunks(data: bytes) -> tuple[dict, memoryview]:
    """A GLB's JSON document, parsed, and its binary chunk, a view of ``data`` (not copied);
    raises :class:`NotAGlb` for bytes that are not a complete GLB with both."""
    json_length, after = read_head(data, len(data))
    _, length = struct.unpack_from("<II", data, 4)
    if length != len(data):
        raise NotAGlb("not a complete GLB file")
    start = HEADER_BYTES + CHUNK_HEADER_BYTES
    doc = json.loads(bytes(data[start : start + json_length]))
    if after + CHUNK_HEADER_BYTES > len(data):
        raise NotAGlb("the GLB has no binary chunk")
    bin_length, bin_type = struct.unpack_from("<II", data, after)
    if bin_type != BIN_CHUNK:
        raise NotAGlb("the GLB's second chunk is not its binary chunk")
    begin = after + CHUNK_HEADER_BYTES
    return doc, memoryview(data)[begin : begin + bin_length]
