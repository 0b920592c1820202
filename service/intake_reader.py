"""The upload reader's side of the intake (:mod:`service.intake`): the process that parses one
upload at a time, and the wire format of its answers.

A reader is ``python -P -m service.intake_reader FD PARENT MEMORY_BYTES``: it imports the library
and nothing of the service's web stack or of Redis, so that a reader started in the place of one
killed at its deadline is ready sooner and holds less (0.76 core-seconds a start, against 1.40 as a
part of :mod:`service.intake`, with the formats and the mesh cleaning loaded in both). Its answers
are JSON and raw little-endian arrays: no pickle crosses from a process that parsed hostile input.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.reduction import recv_handle

import numpy as np

import shapespectra as ss
from store.processes import exit_with_parent


@dataclass
class IntakeResult:
    """A read upload.

    Attributes
    ----------
    mesh : the cleaned mesh (its report says what was cleaned; from a reader, its arrays are what
        the store keeps: float64 vertices, int32 faces)
    summary : :meth:`shapespectra.Mesh.summary`, computed where the mesh was read
    asset : what of the file is kept (:func:`shapespectra.assets.examine`), or ``None``
    plan : the kept file's writer's plan (:class:`shapespectra.assets.Plan`, as bytes), or ``None``
    parts : (n,) the scene mesh each vertex came from, for a scene of several, else ``None``
    """

    mesh: ss.Mesh
    summary: dict
    asset: dict | None
    plan: bytes | None
    parts: np.ndarray | None


def read_upload_file(stream, fmt: str, limits: ss.ReadLimits) -> IntakeResult:
    """Read, clean and examine one upload from a binary ``stream`` (what a reader process does)."""
    mesh = ss.load_mesh(stream, fmt, limits=limits)
    asset, plan, groups = ss.formats.examine(stream, mesh.report, mesh.vertices, mesh.faces)
    parts = None if groups is None else ss.part_labels(mesh.faces, len(mesh.vertices), groups)
    return IntakeResult(mesh, mesh.summary(), asset, None if plan is None else plan.to_bytes(), parts)


def reader_main(fd: int, parent: int, memory_bytes: int) -> None:
    """A reader process (``python -m service.intake_reader``): read the uploads sent over the socket
    ``fd`` until it closes."""
    import io
    import resource

    exit_with_parent(parent)
    resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    # what reading and cleaning every mesh needs, imported before the first upload's deadline
    # runs (the library imports it where it is used: an import of shapespectra does not pay for it)
    import scipy.sparse.csgraph  # noqa: F401

    import shapespectra.formats  # noqa: F401
    import shapespectra.intake  # noqa: F401

    conn = Connection(fd)
    conn.send_bytes(json.dumps({"ready": True, "rss": rss()}).encode())
    while True:
        try:
            task = json.loads(conn.recv_bytes())
            if task["data"] == "fd":
                stream = os.fdopen(recv_handle(conn), "rb")
            else:
                stream = io.BytesIO(conn.recv_bytes())
        except (EOFError, OSError):
            return
        limits = ss.ReadLimits(**task["limits"])
        try:
            with stream:
                result = read_upload_file(stream, task["format"], limits)
        except ss.MeshError as exc:
            conn.send_bytes(json.dumps({"error": str(exc), "rss": rss()}).encode())
            continue
        except MemoryError:
            conn.send_bytes(
                json.dumps(
                    {
                        "error": "reading the file needs more memory than this service gives a reader "
                        "(INTAKE_MEMORY_BYTES); decimate the mesh, or send it as binary PLY, STL or GLB",
                        "rss": rss(),
                    }
                ).encode()
            )
            continue
        send_result(conn, result)


def send_result(conn: Connection, result: IntakeResult) -> None:
    """Send ``result`` over ``conn``: a JSON header, then its arrays as raw little-endian bytes."""
    mesh = result.mesh
    header = {
        "report": mesh.report,
        "hash": mesh.hash,
        "summary": result.summary,
        "vertices": len(mesh.vertices),
        "faces": len(mesh.faces),
        "asset": result.asset,
        "plan": result.plan is not None,
        "parts": result.parts is not None,
        "rss": rss(),
    }
    conn.send_bytes(json.dumps(header).encode())
    conn.send_bytes(np.ascontiguousarray(mesh.vertices, "<f8"))
    conn.send_bytes(np.ascontiguousarray(mesh.faces, "<i4"))  # (vertex indices below the limit, 2^31)
    if result.plan is not None:
        conn.send_bytes(result.plan)
    if result.parts is not None:
        conn.send_bytes(np.ascontiguousarray(result.parts, "<i8"))


def receive_result(conn: Connection) -> tuple[dict, IntakeResult | None]:
    """What :func:`send_result` sent (in the API process): the header, and the result unless the
    header says the read failed."""
    header = json.loads(conn.recv_bytes())
    if "error" in header:
        return header, None
    n, m = header["vertices"], header["faces"]
    vertices = np.frombuffer(conn.recv_bytes(), "<f8").reshape(n, 3)
    faces = np.frombuffer(conn.recv_bytes(), "<i4").reshape(m, 3)
    plan = conn.recv_bytes() if header["plan"] else None
    parts = np.frombuffer(conn.recv_bytes(), "<i8") if header["parts"] else None
    mesh = ss.Mesh(vertices=vertices, faces=faces, report=header["report"], hash=header["hash"])
    return header, IntakeResult(mesh, header["summary"], header["asset"], plan, parts)


def rss() -> int:
    """This process's resident memory, bytes."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return 0


if __name__ == "__main__":
    reader_main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
