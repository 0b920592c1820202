"""Reading uploads in processes of their own.

Parsing a large text mesh takes memory and time, holds the GIL and needs the lock trimesh's
readers share: done in the API process it stalls every other request (``/healthz`` included).
Here the file is read by a pool of ``INTAKE_PROCESSES`` processes (spawned once, each exiting
when the API does, each with its address space capped at ``INTAKE_MEMORY_BYTES``); the API only waits for
the cleaned arrays. ``INTAKE_PROCESSES=0`` reads in a thread of the API instead.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from fastapi.concurrency import run_in_threadpool

import shapespectra as ss
from store.processes import exit_with_parent

from .upload import Upload

IN_MEMORY_BYTES = 8 * 1024 * 1024
"""Uploads held in memory are sent to the reader as bytes; larger ones as a path to their file."""

_pools: dict[tuple[int, int], ProcessPoolExecutor] = {}
_lock = threading.Lock()


def _start_reader(parent: int, memory_bytes: int) -> None:
    import resource

    exit_with_parent(parent)
    resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))


def _read(source: bytes | str, fmt: str, max_vertices: int) -> ss.Mesh:
    try:
        return ss.load_mesh(source, fmt, max_vertices)
    except MemoryError:
        raise ss.MeshError(
            "reading the file needs more memory than this service gives a reader (INTAKE_MEMORY_BYTES); "
            "decimate the mesh, or send it as binary PLY, STL or GLB"
        ) from None


def _pool(processes: int, memory_bytes: int) -> ProcessPoolExecutor:
    with _lock:
        key = (processes, memory_bytes)
        if key not in _pools:
            _pools[key] = ProcessPoolExecutor(
                processes,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_reader,
                initargs=(os.getpid(), memory_bytes),
            )
        return _pools[key]


def _source(upload: Upload) -> bytes | str:
    """What the reader opens: the upload's bytes, or a path to its (possibly unlinked) file."""
    if upload.size <= IN_MEMORY_BYTES:
        upload.file.seek(0)
        return upload.file.read()
    raw = getattr(upload.file, "_file", upload.file)  # a rolled-over SpooledTemporaryFile's file
    raw.flush()
    return f"/proc/{os.getpid()}/fd/{raw.fileno()}"


async def read_mesh(
    upload: Upload, fmt: str, max_vertices: int, processes: int, memory_bytes: int
) -> ss.Mesh:
    """The upload read, checked and cleaned, as :func:`shapespectra.load_mesh` would (same errors)."""
    if processes <= 0:
        return await run_in_threadpool(ss.load_mesh, upload.file, fmt, max_vertices)
    source = _source(upload)
    try:
        future = _pool(processes, memory_bytes).submit(_read, source, fmt, max_vertices)
        return await asyncio.wrap_future(future)
    except BrokenProcessPool:
        with _lock:
            _pools.pop((processes, memory_bytes), None)  # a reader died (killed, out of memory): start anew
        raise ss.MeshError(
            "the process reading this file died (out of memory?); decimate the mesh, or send it as binary "
            "PLY, STL or GLB"
        ) from None
