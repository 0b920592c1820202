"""What a file may refer to: the other files a glTF's ``uri`` or an OBJ's ``mtllib`` name.

A reader never opens a path it was not given. What a file refers to is looked up in a
:class:`Files`: :class:`NoFiles` for bytes and streams (an upload: only what is inside it, a GLB's
binary chunk and ``data:`` URIs, which the readers decode themselves), :class:`ZipFiles` for the
members of the zip a file came in, and :class:`DirectoryFiles` only for a path the caller gave
(the library's ``load_mesh("scene.gltf")``), limited to that file's own directory. Absolute paths,
``..``, URLs and ``file://`` are refused by all three.
"""

from __future__ import annotations

import zipfile
from pathlib import Path, PurePosixPath
from typing import Protocol
from urllib.parse import unquote

from ..errors import MeshError


class Files(Protocol):
    """The files a mesh file may refer to, by the name it uses."""

    def get(self, name: str) -> bytes: ...


def relative_name(name: str) -> PurePosixPath:
    """A referred name as a relative path inside its file's folder; raises :class:`MeshError` for
    a URL or scheme (``http:``, ``file:``, a drive letter), an absolute path or one with ``..``."""
    text = unquote(name).replace("\\", "/")
    pure = PurePosixPath(text)
    if not text or ":" in text or pure.is_absolute() or ".." in pure.parts:
        raise external(name)
    return pure


def external(name: str, where: str = "") -> MeshError:
    """The error for a reference to something outside the upload."""
    return MeshError(
        f"the file refers to an external resource {name!r}{where}; only what the upload holds is read: "
        "a GLB's binary chunk, data: URIs, or the other files of a zip it came in"
    )


class NoFiles:
    """Nothing outside the file itself: every reference is refused."""

    def get(self, name: str) -> bytes:
        relative_name(name)
        raise external(name)


class ZipFiles:
    """The members of an uploaded zip, named relative to the folder of the mesh file in it.

    Parameters
    ----------
    archive : the open zip; folder : the mesh file's folder inside it (``""`` at the top)
    """

    def __init__(self, archive: zipfile.ZipFile, folder: str = ""):
        self.archive = archive
        self.folder = PurePosixPath(folder)
        self._members = {
            PurePosixPath(info.filename): info for info in archive.infolist() if not info.is_dir()
        }

    def get(self, name: str) -> bytes:
        wanted = self.folder / relative_name(name)
        info = self._members.get(wanted)
        if info is None:
            raise external(name, ", which is not in the zip")
        return read_member(self.archive, info)


READ_CHUNK = 1 << 20
"""Bytes of a zip member unpacked at a time."""

UNPACKED = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate"}
"""The compressions a zip member may have (what zip tools write; bzip2 and LZMA cannot be
unpacked a bounded piece at a time)."""


def read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int | None = None) -> bytes:
    """A zip member's content (its first ``limit`` bytes), unpacked a chunk at a time and never
    past the size its directory declares.

    ``ZipFile.read`` unpacks a member's whole deflate stream in one call, up to 2 GiB, before it
    cuts it to the declared size: a member that declares a small size and carries a bomb would
    cost all of that. Here each call unpacks at most :data:`READ_CHUNK` bytes. Raises
    :class:`MeshError` for a compression other than stored and deflate.
    """
    if info.compress_type not in UNPACKED:
        raise MeshError(
            f"the zip member {info.filename} is compressed in a way this reader does not unpack "
            f"(method {info.compress_type}); zip it again with deflate"
        )
    wanted = info.file_size if limit is None else min(info.file_size, limit)
    parts, size = [], 0
    with archive.open(info) as member:
        while size < wanted:
            chunk = member.read(min(READ_CHUNK, wanted - size))
            if not chunk:
                break
            parts.append(chunk)
            size += len(chunk)
    return b"".join(parts)


class DirectoryFiles:
    """Files in the folder ``base`` of a file the caller named by its path (not below it
    through links)."""

    def __init__(self, base: Path):
        self.base = Path(base).resolve()

    def get(self, name: str) -> bytes:
        path = (self.base / relative_name(name)).resolve()
        if not path.is_relative_to(self.base):
            raise external(name, " (a link out of the file's folder)")
        try:
            return path.read_bytes()
        except OSError as exc:
            raise MeshError(f"the file refers to {name!r}, which cannot be read: {exc.strerror}") from None
