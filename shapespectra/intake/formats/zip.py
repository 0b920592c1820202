"""A zip holding one mesh file and what it refers to: an OBJ with its MTL and textures, a glTF
with its buffers and images, or any one mesh file alone.

Before anything is unpacked, the zip is checked against the read's limits: its members, counted
from its end record before the directory is parsed, and their unpacked sizes all together (the
service counts them against its upload limit); each image's pixels, from its header. Members
are stored or deflated (what zip tools write), and are unpacked a chunk at a time, never past
the size they declare (:func:`~..files.read_member`): a member that lies about its size gets no
further. They are read from the zip only, through :class:`~..files.ZipFiles`; nothing is written
anywhere.
"""

from __future__ import annotations

import struct
import zipfile
from pathlib import PurePosixPath

from ...errors import MeshError
from ..files import UNPACKED, ZipFiles, read_member
from ..images import check_image
from ..limits import ReadLimits
from . import READERS, RawMesh, Reader, Source, read_source

ZIP_MAGIC = b"PK\x03\x04"
END_RECORD = b"PK\x05\x06"
ZIP64_LOCATOR = b"PK\x06\x07"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp", ".ktx2", ".gif", ".bmp", ".tga", ".tif", ".tiff", ".avif")
IMAGE_HEAD_BYTES = 1 << 18


def declared_members(source: Source) -> int:
    """How many members a zip's end record declares (read from its last 64 KiB, before any of
    its directory is parsed); raises :class:`MeshError` without one."""
    tail_size = min(source.size, (1 << 16) + 22)
    source.stream.seek(source.size - tail_size)
    tail = source.stream.read(tail_size)
    at = tail.rfind(END_RECORD)
    if at < 0 or at + 22 > len(tail):
        raise MeshError("not a readable zip: it has no end-of-directory record")
    count = struct.unpack_from("<H", tail, at + 10)[0]
    locator = at - 20
    if count == 0xFFFF and locator >= 0 and tail[locator : locator + 4] == ZIP64_LOCATOR:
        record = struct.unpack_from("<Q", tail, locator + 8)[0]
        source.stream.seek(record)
        zip64 = source.stream.read(56)
        if len(zip64) == 56:
            count = struct.unpack_from("<Q", zip64, 32)[0]
    return count


def mesh_members(archive: zipfile.ZipFile) -> list[zipfile.ZipInfo]:
    """The members that are mesh files (by suffix; a zip in the zip is not one)."""
    formats = {f".{name}" for name in READERS if name != "zip"}
    return [
        info
        for info in archive.infolist()
        if not info.is_dir()
        and PurePosixPath(info.filename).suffix.lower() in formats
        and not info.filename.startswith("__MACOSX/")
    ]


def read(source: Source, limits: ReadLimits) -> RawMesh:
    limits.check_count("zip members", declared_members(source), "max_zip_members")
    source.stream.seek(0)
    try:
        archive = zipfile.ZipFile(source.stream)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError) as exc:
        raise MeshError(f"not a readable zip: {exc}") from None
    members = [info for info in archive.infolist() if not info.is_dir()]
    limits.check_count("zip members", len(members), "max_zip_members")
    inflated = sum(info.file_size for info in members)
    if inflated > limits.max_inflated_bytes:
        raise MeshError(
            f"the zip's members unpack to {inflated:,} bytes, more than the limit of "
            f"{limits.max_inflated_bytes:,} (MAX_UPLOAD_BYTES counts a zip unpacked)"
        )
    if any(info.flag_bits & 0x1 for info in members):
        raise MeshError("the zip is encrypted; send it without a password")
    packed = [info.filename for info in members if info.compress_type not in UNPACKED]
    if packed:
        raise MeshError(
            f"the zip's member {packed[0]} is compressed with other than deflate (bzip2, LZMA, ...), which "
            "this reader does not unpack; zip it again with deflate"
        )
    meshes = mesh_members(archive)
    if len(meshes) != 1:
        names = ", ".join(info.filename for info in meshes[:5])
        raise MeshError(
            f"a zip upload must hold exactly one mesh file ({', '.join(n for n in READERS if n != 'zip')}), "
            f"this one holds {len(meshes)}{': ' + names if names else ''}"
        )
    for info in members:
        if PurePosixPath(info.filename).suffix.lower() in IMAGE_SUFFIXES:
            check_image(info.filename, read_member(archive, info, IMAGE_HEAD_BYTES), limits.max_image_pixels)
    member = meshes[0]
    member_format = PurePosixPath(member.filename).suffix.lower().lstrip(".")
    files = ZipFiles(archive, str(PurePosixPath(member.filename).parent))
    inner = Source.of_bytes(read_member(archive, member), files)
    raw = read_source(inner, member_format, limits)
    raw.report = {"format": "zip", "zip_member": {"name": member.filename, "format": member_format}}
    return raw


def sniff(head: bytes, size: int) -> bool:
    return head.startswith(ZIP_MAGIC)


READERS.register(
    Reader(
        "zip",
        "a zip of one mesh file with what it refers to (MTL, textures, buffers)",
        read,
        sniff,
        rank=6,
        sniff_order=0,
    )
)
