"""A zip holding one mesh file and what it refers to: an OBJ with its MTL and textures, a glTF
with its buffers and images, or any one mesh file alone. A zip of an OBJ is kept (:class:`ZippedObjAsset`): its OBJ written
back as :class:`~.obj.ObjAsset` does, every other member copied as it is.

Before anything is unpacked, the zip is checked against the read's limits: its members, declared
by its end record and counted in its central directory before ``zipfile`` parses it
(:func:`check_directory`), and their unpacked sizes all together (the service counts them against
its upload limit); each image's pixels, from its header. Members are stored or deflated (what
zip tools write), and are unpacked a chunk at a time, never past the size they declare
(:func:`~shapespectra.intake.files.read_member`): a member that lies about its size gets no further. They are read
from the zip only, through :class:`~shapespectra.intake.files.ZipFiles`; nothing is written anywhere.
"""

from __future__ import annotations

import io
import struct
import zipfile
from dataclasses import dataclass
from pathlib import PurePosixPath
from typing import BinaryIO

import numpy as np

from ..assets import AssetError, Plan, object_nbytes
from ..errors import MeshError
from ..intake.files import UNPACKED, ZipFiles, read_member
from ..intake.images import check_image
from ..intake.limits import ReadLimits
from . import FORMATS, READERS, Format, Keeper, RawMesh, Reader, Source, read_source
from .obj import ObjAsset

ZIP_MAGIC = b"PK\x03\x04"
END_RECORD = b"PK\x05\x06"
ZIP64_LOCATOR = b"PK\x06\x07"
ZIP64_END_RECORD = b"PK\x06\x06"
CENTRAL_RECORD = b"PK\x01\x02"
END_BYTES, ZIP64_LOCATOR_BYTES, ZIP64_END_BYTES = 22, 20, 56
CENTRAL_BYTES = 46
"""A central directory record's fixed part; its name, extra field and comment follow it."""
CENTRAL_MOST = CENTRAL_BYTES + 3 * 0xFFFF
"""A central directory record's largest size (the three variable parts 64 KiB each)."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp", ".ktx2", ".gif", ".bmp", ".tga", ".tif", ".tiff", ".avif")
IMAGE_HEAD_BYTES = 1 << 18


@dataclass(frozen=True)
class Directory:
    """A zip's central directory as its end record places it, and as Python's zipfile reads it.

    Attributes
    ----------
    declared : the members its end record (or ZIP64 end record) declares
    start : where the directory starts in the file
    size : its length in bytes, which zipfile reads and parses whole, record after record,
        whatever ``declared`` says
    """

    declared: int
    start: int
    size: int


def end_record(source: Source) -> Directory:
    """The central directory a zip's end record declares, found as ``zipfile`` finds it (CPython
    3.11 to 3.13): the last 22 bytes when they are an end record without a comment, else the last
    end record signature in the last 64 KiB; then a ZIP64 end record right before it, when a
    ZIP64 locator points there. Nothing of the directory itself is read; raises
    :class:`MeshError` without an end record."""
    tail_size = min(source.size, (1 << 16) + END_BYTES)
    tail_start = source.size - tail_size
    source.stream.seek(tail_start)
    tail = source.stream.read(tail_size)
    at = len(tail) - END_BYTES
    if not (at >= 0 and tail[at : at + 4] == END_RECORD and tail[-2:] == b"\0\0"):
        at = tail.rfind(END_RECORD)
    if at < 0 or at + END_BYTES > len(tail):
        raise MeshError("not a readable zip: it has no end-of-directory record")
    this_disk, total, size, offset = struct.unpack_from("<HHII", tail, at + 8)
    declared, start = max(this_disk, total), tail_start + at - size
    locator = tail_start + at - ZIP64_LOCATOR_BYTES
    if locator >= ZIP64_END_BYTES:
        source.stream.seek(locator - ZIP64_END_BYTES)
        zip64 = source.stream.read(ZIP64_END_BYTES + ZIP64_LOCATOR_BYTES)
        if zip64[ZIP64_END_BYTES : ZIP64_END_BYTES + 4] == ZIP64_LOCATOR and zip64[:4] == ZIP64_END_RECORD:
            this_disk, total, size, offset = struct.unpack_from("<QQQQ", zip64, 24)
            declared, start = max(this_disk, total), locator - ZIP64_END_BYTES - size
    return Directory(int(declared), int(start), int(size))


def check_directory(source: Source, limits: ReadLimits) -> Directory:
    """The zip's central directory, checked before ``zipfile`` parses it.

    ``zipfile`` parses the directory record after record to the size the end record gives, not
    to the count it declares: an end record declaring 2 members over a directory of 300,000 took
    it 5 seconds and 150 MB. Both numbers are the file's word, so they are checked against the
    limits and each other (a record is 46 bytes to 196 KiB), and the records are counted by
    walking their headers (a seek and 46 bytes each, no more of them than the limit) before
    ``zipfile`` sees any; raises :class:`MeshError`.
    """
    directory = end_record(source)
    limits.check_count("zip members", directory.declared, "max_zip_members")
    declared, size = directory.declared, directory.size
    if not CENTRAL_BYTES * declared <= size <= CENTRAL_MOST * declared:
        raise MeshError(
            f"not a readable zip: its end record declares {declared:,} members in a central directory of "
            f"{size:,} bytes, which holds {CENTRAL_BYTES} to {CENTRAL_MOST:,} bytes a member"
        )
    if directory.start < 0:
        raise MeshError(
            f"not a readable zip: its central directory of {size:,} bytes would start before the file"
        )
    at, end, found = directory.start, directory.start + size, 0
    while at < end:
        source.stream.seek(at)
        record = source.stream.read(CENTRAL_BYTES)
        if len(record) != CENTRAL_BYTES or record[:4] != CENTRAL_RECORD:
            raise MeshError(f"not a readable zip: its central directory is broken at byte {at:,}")
        found += 1
        if found > declared:
            raise MeshError(
                f"the zip's end record declares {declared:,} members, its central directory holds more; "
                "zip it again"
            )
        names, extras, comments = struct.unpack_from("<HHH", record, 28)
        at += CENTRAL_BYTES + names + extras + comments
    if found != declared:
        raise MeshError(
            f"the zip's end record declares {declared:,} members, its central directory holds {found:,}; "
            "zip it again"
        )
    return directory


class _BoundedReads:
    """A zip's stream as ``zipfile`` reads it, refusing while :attr:`limit` is set any read of more
    bytes than that: what opening the zip reads is its end records and its central directory
    (checked by :func:`check_directory`), so a read past them is a directory this reader did not
    check (the module finds the end record as ``zipfile`` does; this holds if a later Python's
    ``zipfile`` found another)."""

    def __init__(self, stream, size: int, limit: int | None):
        self.stream, self.size, self.limit = stream, size, limit

    def read(self, n: int | None = -1) -> bytes:
        wanted = self.size - self.stream.tell() if n is None or n < 0 else n
        if self.limit is not None and wanted > self.limit:
            raise MeshError(
                "not a readable zip: Python's zipfile would read more of its central directory than "
                "its end record declares"
            )
        return self.stream.read(n)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self.stream.seek(offset, whence)

    def tell(self) -> int:
        return self.stream.tell()

    def seekable(self) -> bool:
        return True


def open_zip(source: Source, limits: ReadLimits) -> zipfile.ZipFile:
    """The zip, opened by ``zipfile`` once its central directory is checked (:func:`check_directory`)."""
    directory = check_directory(source, limits)
    stream = _BoundedReads(source.stream, source.size, max(directory.size, (1 << 16) + END_BYTES))
    source.stream.seek(0)
    try:
        archive = zipfile.ZipFile(stream)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, NotImplementedError) as exc:
        raise MeshError(f"not a readable zip: {exc}") from None
    stream.limit = None  # (its members are read a chunk at a time: files.read_member)
    return archive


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
    archive = open_zip(source, limits)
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


class ZippedObjAsset:
    """A zip of one OBJ with its MTL and textures: the OBJ written back as :class:`ObjAsset` does,
    every other member copied as it is, compressed bytes and all (a texture is never unpacked
    or packed again), in the members' order, names and compression.

    Parameters
    ----------
    source : the zip's bytes; cleaned : (n, 3) the cleaned mesh's vertices; faces : (m, 3) its faces
    """

    format = "zip"
    scene_meshes = 1
    """One mesh: the file is one shape."""

    def __init__(self, source: bytes, cleaned: np.ndarray, faces: np.ndarray):
        self.source = bytes(source)
        self.member = obj_member(self.source)
        self._layout = _ZipLayout(self.source, self.member)
        with zipfile.ZipFile(io.BytesIO(self.source)) as archive:
            self.obj = ObjAsset(read_member(archive, archive.getinfo(self.member)), cleaned, faces)
        self.notes = self.obj.notes
        self.plan = Plan("zip", {"member": self.member, "obj": self.obj.plan.meta}, self.obj.plan.arrays)

    @classmethod
    def from_plan(cls, source: bytes, plan: Plan, faces: np.ndarray) -> ZippedObjAsset:
        asset = cls.__new__(cls)
        asset.source = bytes(source)
        asset.member = plan.meta["member"]
        asset._layout = _ZipLayout(asset.source, asset.member)
        with zipfile.ZipFile(io.BytesIO(asset.source)) as archive:  # unpacked a bounded chunk at a time
            member = read_member(archive, archive.getinfo(asset.member))
        asset.obj = ObjAsset.from_plan(member, Plan("obj", plan.meta["obj"], plan.arrays), faces)
        asset.notes = asset.obj.notes
        asset.plan = plan
        return asset

    @property
    def nbytes(self) -> int:
        """Memory held: the zip, its directory's records, its OBJ unpacked and the OBJ's spans."""
        return len(self.source) + self._layout.nbytes + self.obj.nbytes

    def write(self, filtered: np.ndarray) -> bytes:
        return self._layout.with_member(self.obj.write(filtered))


class _ZipLayout:
    """Where a zip's records are, so that one member is replaced and every other one copied raw.

    A zip is its members' local records (header, data, descriptor) one after the other, then a
    central directory of one record per member pointing at its local record, then an end record:
    the replaced member gets a new local and central record, every other local record is copied
    and its central record's pointer moved. ZIP64 archives are not written back this way.
    """

    def __init__(self, source: bytes, member: str):
        end = source.rfind(b"PK\x05\x06")
        if end < 0 or end + 22 > len(source):
            raise AssetError("not a readable zip: no end-of-directory record")
        _, _, _, entries, size, offset, _ = struct.unpack_from("<HHHHIIH", source, end + 4)
        if 0xFFFFFFFF in (size, offset) or entries == 0xFFFF:
            raise AssetError("a ZIP64 archive is written back as bare geometry")
        self.source, self.end, self.directory = source, end, offset
        with zipfile.ZipFile(io.BytesIO(source)) as archive:
            infos = archive.infolist()
        # (name, date and time, attributes, system, local header offset, the central record's
        # bytes), in directory order
        self.records: list[tuple] = []
        at = offset
        for info in infos:
            if source[at : at + 4] != b"PK\x01\x02":
                raise AssetError("not a readable zip: its central directory is broken")
            names, extras, comments = struct.unpack_from("<HHH", source, at + 28)
            local = struct.unpack_from("<I", source, at + 42)[0]
            length = 46 + names + extras + comments
            attributes = (info.filename, info.date_time, info.external_attr, info.create_system)
            self.records.append((*attributes, local, source[at : at + length]))
            at += length
        if member not in {record[0] for record in self.records}:
            raise AssetError(f"the zip has no member {member!r}")
        self.member = member
        self.nbytes = object_nbytes(self.records)

    def with_member(self, data: bytes) -> bytes:
        """The zip with ``data`` as the member's content (deflated, fast), the rest as it was."""
        name, date_time, attributes, system, _, _ = next(r for r in self.records if r[0] == self.member)
        single = io.BytesIO()
        with zipfile.ZipFile(single, "w") as archive:
            written = zipfile.ZipInfo(name, date_time)
            written.external_attr, written.create_system = attributes, system
            archive.writestr(written, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)
        single = single.getvalue()
        end = single.rfind(b"PK\x05\x06")
        size, offset = struct.unpack_from("<II", single, end + 12)
        new_local, new_central = single[:offset], single[offset : offset + size]
        starts = sorted(record[4] for record in self.records) + [self.directory]
        extent = dict(zip(starts[:-1], starts[1:], strict=True))
        view = memoryview(self.source)
        pieces, moved, position = [view[: starts[0]]], {}, starts[0]
        for name, *_, local, _ in sorted(self.records, key=lambda record: record[4]):
            moved[name] = position
            piece = new_local if name == self.member else view[local : extent[local]]
            pieces.append(piece)
            position += len(piece)
        directory_start = position
        for name, *_, central in self.records:
            central = new_central if name == self.member else central
            pieces.append(central[:42] + struct.pack("<I", moved[name]) + central[46:])
            position += len(central)
        record = bytearray(self.source[self.end :])
        struct.pack_into("<II", record, 12, position - directory_start, directory_start)
        pieces.append(record)
        return b"".join(pieces)


def obj_member(source: bytes) -> str:
    """The name of the one OBJ in a zip; raises :class:`AssetError` for none or several."""
    try:
        with zipfile.ZipFile(io.BytesIO(bytes(source))) as archive:
            found = [
                info
                for info in archive.infolist()
                if info.filename.lower().endswith(".obj") and not info.filename.startswith("__MACOSX/")
            ]
    except zipfile.BadZipFile as exc:
        raise AssetError(f"not a readable zip: {exc}") from None
    if len(found) != 1:
        raise AssetError(f"a zip upload must hold exactly one .obj file, this one holds {len(found)}")
    return found[0].filename


def declines(stream: BinaryIO, report: dict) -> str | None:
    """A zip is kept when its mesh is an OBJ (with its MTL and textures: a zip holds more than the
    bare geometry); a zipped mesh of another format is not, as that format says."""
    member = (report.get("zip_member") or {}).get("format")
    if member == "obj":
        return None
    if member in FORMATS and FORMATS[member].keeper is None:
        return FORMATS[member].not_kept
    return f"a zipped {str(member).upper()} is written back as bare geometry"


FORMATS.register(
    Format(
        "zip",
        rank=6,
        reader=Reader(
            "zip",
            "a zip of one mesh file with what it refers to (MTL, textures, buffers)",
            read,
            sniff,
            sniff_order=0,
        ),
        keeper=Keeper(ZippedObjAsset, declines, media_type="application/zip", bare="obj"),
    )
)
