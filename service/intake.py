"""Reading uploads in processes of their own, each read bounded in time, memory and work.

Parsing an upload takes memory and time and holds the GIL: done in the API process, one file
would stall every other request (``/healthz`` included) and leave its memory behind. Here a pool
of ``INTAKE_PROCESSES`` reader processes (:mod:`service.intake_reader`, each exiting with the
API, its address space capped at ``INTAKE_MEMORY_BYTES``) reads, triangulates and cleans each
upload, and judges what of it can be kept (:func:`shapespectra.assets.examine`); the API only receives the cleaned arrays
and the verdict. An upload waits up to ``INTAKE_SECONDS`` for a free reader (with API keys, one
key holds at most all readers but one, so another key always finds one), and its read is then
the reader's for at most ``INTAKE_SECONDS`` more, and for no longer than its client waits: past
the deadline, or when the client hangs up, the reader is killed and another started in its
place, as it is after a reader dies or grows past :data:`RECYCLE_BYTES`.

The reader gets the upload's bytes (small ones) or the descriptor of its temporary file (passed
over the pipe, never a path: nothing is resolved against any folder), and answers with JSON and
raw little-endian arrays: no pickle crosses from a process that parsed hostile input.
``INTAKE_PROCESSES=0`` reads in the API's threads instead (for tests and embedding; not for an
API facing the open network).
"""

from __future__ import annotations

import asyncio
import atexit
import dataclasses
import functools
import json
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from multiprocessing.connection import Connection
from multiprocessing.reduction import send_handle
from pathlib import Path

from fastapi.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect

import shapespectra as ss

from .errors import Overloaded
from .intake_reader import IntakeResult, read_upload_file, receive_result
from .upload import Upload

log = logging.getLogger(__name__)

IN_MEMORY_BYTES = 8 * 1024 * 1024
"""Uploads held in memory are sent to the reader as bytes; larger ones by their file's descriptor."""

ROOT = str(Path(__file__).resolve().parents[1])
"""The folder the ``service`` package is in (the readers import it from there)."""

RECYCLE_BYTES = 768 * 1024**2
"""A reader holding more memory than this after a read is replaced (a large read leaves its
memory with the process: the allocator does not give it back)."""

POLL_SECONDS = 0.1
"""How often a waiting read checks its deadline and its client."""

REAP_SECONDS = 0.5
"""How often the idle readers are looked at, and a dead one replaced."""


class IntakeDenied(ss.MeshError):
    """A read stopped by the intake's own bounds (its deadline, its reader dying): the file's doing."""


def _retrieved(future: asyncio.Future) -> None:
    if not future.cancelled():
        future.exception()


# -- the pool, in the API process --------------------------------------------------------------


class _Reader:
    """One reader process (``python -m service.intake_reader``, a program of its own: nothing of the
    API's main module is imported again), its end of the socket and the thread that waits on it."""

    def __init__(self, memory_bytes: int):
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        # only the project's folder and absolute entries on its path, nothing of the working folder
        # (-P: `-m` would put it first, and an import of a plugin would find what lies there)
        inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if os.path.isabs(p)]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([ROOT, *inherited])}
        argv = [
            sys.executable, "-P", "-m", "service.intake_reader", str(theirs.fileno()), str(os.getpid()), str(memory_bytes)
        ]  # fmt: skip
        with theirs:  # a process group of its own: a Ctrl-C reaches the API, which ends the readers
            self.process = subprocess.Popen(
                argv, pass_fds=[theirs.fileno()], env=env, stdin=subprocess.DEVNULL, process_group=0, cwd=ROOT
            )
        self.conn = Connection(ours.detach())
        self.thread = ThreadPoolExecutor(1, thread_name_prefix="intake-pipe")
        self.ready = self.thread.submit(self.conn.recv_bytes)  # the reader says it is ready
        self.rss = 0

    def exchange(self, task: dict, payload: bytes | int) -> tuple[dict, IntakeResult | None]:
        """Send one read and wait for its answer (in this reader's thread); raises
        :class:`EOFError` or :class:`OSError` when the process dies."""
        self.rss = json.loads(self.ready.result())["rss"]
        self.conn.send_bytes(json.dumps(task).encode())
        if task["data"] == "fd":
            send_handle(self.conn, payload, self.process.pid)
        else:
            self.conn.send_bytes(payload)
        header, result = receive_result(self.conn)
        self.rss = header.get("rss", 0)
        return header, result

    def alive(self) -> bool:
        return self.process.poll() is None

    def kill(self) -> None:
        """Stop the process (at once: it may be in the middle of a read) and free its socket."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(5)
        self.conn.close()
        self.thread.shutdown(wait=False)


class IntakePool:
    """Reader processes for uploads (the module docstring); one per API process, shared by the
    apps of that process.

    Parameters
    ----------
    processes : readers (at most this many uploads are read at once)
    memory_bytes : each reader's address space
    seconds : the longest a read (with its wait for a reader) may take
    """

    def __init__(self, processes: int, memory_bytes: int, seconds: float):
        self.processes = processes
        self.memory_bytes = memory_bytes
        self.seconds = seconds
        self._idle: list[_Reader] = []
        self._busy = 0
        self._reading: Counter[str] = Counter()  # reads in flight by client
        self.per_client = max(1, processes - 1)
        """Readers one client may hold at once: with two or more, one is always left for the others."""
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._reaper: threading.Thread | None = None
        self.replaced = 0
        """Readers killed or lost and started again."""
        atexit.register(self.close)  # (and each reader exits by itself within a second of the API)

    def start(self) -> None:
        """Start the readers now (each takes a second to import the readers' libraries), and
        the thread that replaces an idle one that dies (killed, say) within
        :data:`REAP_SECONDS`, so that the next upload finds it ready rather than dead."""
        with self._lock:
            self._top_up()
            if self._reaper is None:
                self._reaper = threading.Thread(target=self._reap, name="intake-reaper", daemon=True)
                self._reaper.start()

    def _top_up(self) -> None:
        """Replace the dead idle readers and start readers up to :attr:`processes` (under the lock)."""
        for reader in [reader for reader in self._idle if not reader.alive()]:
            self._idle.remove(reader)
            reader.kill()
            self.replaced += 1
        while len(self._idle) + self._busy < self.processes:
            self._idle.append(_Reader(self.memory_bytes))

    def _reap(self) -> None:
        while not self._closed.wait(REAP_SECONDS):
            try:
                with self._lock:
                    self._top_up()
            except Exception:  # (a reader that cannot start now, out of descriptors say: next round)
                log.exception("starting an upload reader failed; trying again in %g s", REAP_SECONDS)

    def counts(self) -> dict[str, int]:
        """Readers by state: ``idle`` (alive, waiting for an upload), ``busy`` (reading one), and
        ``replaced`` (killed or lost and started again, since the pool started)."""
        with self._lock:
            idle = sum(reader.alive() for reader in self._idle)
            return {"idle": idle, "busy": self._busy, "replaced": self.replaced}

    def _take(self, client: str | None) -> _Reader | None:
        """A reader for one read of ``client``'s, or ``None`` while all are busy, or while the
        client holds :attr:`per_client` of them."""
        with self._lock:
            if self._busy >= self.processes or (
                client is not None and self._reading[client] >= self.per_client
            ):
                return None
            self._busy += 1
            if client is not None:
                self._reading[client] += 1
            while self._idle:
                reader = self._idle.pop()
                if reader.alive():
                    return reader
                reader.kill()
                self.replaced += 1
        return _Reader(self.memory_bytes)

    def _give_back(self, reader: _Reader, usable: bool, client: str | None) -> None:
        """A read ended: the reader is idle again, or replaced when it died, was killed or grew
        past :data:`RECYCLE_BYTES`."""
        kept: _Reader | None = reader
        try:
            if not usable or not reader.alive() or reader.rss > RECYCLE_BYTES:
                kept = None
                reader.kill()
                self.replaced += 1
                kept = _Reader(self.memory_bytes)
        finally:  # (when no reader can start now, the reaper starts one later)
            with self._lock:
                if kept is not None:
                    self._idle.append(kept)
                self._busy -= 1
                if client is not None:
                    self._reading[client] -= 1

    async def _claim(self, client: str | None) -> _Reader | None:
        """:meth:`_take` in a thread; a reader taken for a request cancelled meanwhile goes back
        to the pool (else its slot would stay busy for good)."""
        claim = asyncio.ensure_future(run_in_threadpool(self._take, client))
        try:
            return await asyncio.shield(claim)
        except asyncio.CancelledError:
            claim.add_done_callback(functools.partial(self._give_back_unclaimed, client))
            raise

    def _give_back_unclaimed(self, client: str | None, claim: asyncio.Future) -> None:
        if not claim.cancelled() and claim.exception() is None and claim.result() is not None:
            # (in a thread: a reader found dead is replaced, which the event loop must not wait on)
            claim.get_loop().run_in_executor(None, self._give_back, claim.result(), True, client)

    async def read(
        self,
        upload: Upload,
        fmt: str,
        limits: ss.ReadLimits,
        disconnected: Callable[[], Awaitable[bool]],
        client: str | None = None,
    ) -> IntakeResult:
        """The upload read, checked, cleaned and examined (:func:`read_upload_file`).

        It waits up to ``seconds`` for a free reader (one of ``client``'s at most
        :attr:`per_client`; ``None``: no tenants), then gives the read ``seconds`` of its own.
        Raises :class:`~shapespectra.MeshError` for the file, :class:`IntakeDenied` past the
        read's deadline or when its reader dies, :class:`~.errors.Overloaded` when no reader was
        free in time, :class:`ClientDisconnect` when the client hangs up meanwhile.
        """
        waited = time.monotonic() + self.seconds
        busy = Overloaded(
            f"every upload reader this client may use was busy for {self.seconds:g} s (INTAKE_SECONDS); "
            "send it again shortly"
        )
        reader = await self._claim(client)
        while reader is None:
            if time.monotonic() >= waited:
                raise busy
            await asyncio.sleep(POLL_SECONDS)
            if await disconnected():
                raise ClientDisconnect()
            reader = await self._claim(client)
        usable = False
        try:
            # a reader just started imports its libraries first: that is not the file's time
            if not await self._wait_for(asyncio.wrap_future(reader.ready), waited, disconnected):
                raise busy
            task = {"format": fmt, "limits": dataclasses.asdict(limits)}
            fd = upload.fileno() if upload.size > IN_MEMORY_BYTES else None
            if fd is None:
                task["data"], payload = "bytes", upload.bytes()
            else:
                task["data"], payload = "fd", fd
            deadline = time.monotonic() + self.seconds
            exchange = asyncio.get_running_loop().run_in_executor(
                reader.thread, reader.exchange, task, payload
            )
            exchange.add_done_callback(_retrieved)  # (an abandoned read ends in an EOFError nobody awaits)
            if not await self._wait_for(exchange, deadline, disconnected):
                raise IntakeDenied(
                    f"reading the file took longer than {self.seconds:g} s (INTAKE_SECONDS); decimate the mesh, "
                    "or send it as binary PLY, STL or GLB"
                )
            try:
                header, result = exchange.result()
            except (EOFError, OSError):
                try:
                    code = reader.process.wait(1)
                except subprocess.TimeoutExpired:
                    code = None
                how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                raise IntakeDenied(
                    f"the process reading this file died ({how}), likely out of memory (INTAKE_MEMORY_BYTES); "
                    "decimate the mesh, or send it as binary PLY, STL or GLB"
                ) from None
            usable = True
        finally:
            await run_in_threadpool(self._give_back, reader, usable, client)
        if result is None:
            raise ss.MeshError(header["error"])
        return result

    @staticmethod
    async def _wait_for(
        future: asyncio.Future, deadline: float, disconnected: Callable[[], Awaitable[bool]]
    ) -> bool:
        """Wait for ``future`` until ``deadline``; whether it finished; raises
        :class:`ClientDisconnect` when the client goes away meanwhile."""
        while not future.done():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            await asyncio.wait({future}, timeout=min(POLL_SECONDS, remaining))
            if not future.done() and await disconnected():
                raise ClientDisconnect()
        return True

    def close(self) -> None:
        self._closed.set()
        with self._lock:
            for reader in self._idle:
                reader.kill()
            self._idle.clear()


_pools: dict[tuple[int, int, float], IntakePool] = {}
_pools_lock = threading.Lock()


def intake_pool(processes: int, memory_bytes: int, seconds: float) -> IntakePool:
    """The pool of this process for these settings (the apps of one process share it)."""
    with _pools_lock:
        key = (processes, memory_bytes, seconds)
        if key not in _pools:
            _pools[key] = IntakePool(processes, memory_bytes, seconds)
        return _pools[key]


class ThreadIntake:
    """``INTAKE_PROCESSES=0``: uploads read in the API's own threads (for tests and embedding; no
    deadline, no memory cap, not for an API facing the open network)."""

    async def read(
        self,
        upload: Upload,
        fmt: str,
        limits: ss.ReadLimits,
        disconnected: Callable[[], Awaitable[bool]],
        client: str | None = None,
    ) -> IntakeResult:
        def read() -> IntakeResult:
            upload.file.seek(0)
            return read_upload_file(upload.file, fmt, limits)

        return await run_in_threadpool(read)

    def counts(self) -> dict[str, int]:
        """No reader processes: nothing to count."""
        return {}
