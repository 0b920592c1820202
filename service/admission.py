"""A bound on the heavy requests one API process takes on: re-filters, band and file downloads.

Each of them computes a mesh-sized answer in a thread. Past the number of cores, more threads
only take turns at the GIL (the event loop, and with it ``/healthz``, among them), so at most
as many run at once as the process has cores; up to ``MAX_CONCURRENT_REFILTERS`` in all run or
wait, and any more are shed at once with a 503 and ``Retry-After`` (:class:`~.errors.Overloaded`)
rather than queued without end.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, Request

from .errors import Overloaded


class Admission:
    """Heavy requests in flight (running or waiting), at most ``limit``; ``running`` at a time."""

    def __init__(self, limit: int, running: int | None = None):
        self.limit = limit
        self.running = running or os.cpu_count() or 1
        self.in_flight = 0
        self._turns: asyncio.Semaphore | None = None

    async def enter(self) -> None:
        """Take a place, waiting for a turn to run; raises :class:`Overloaded` when none is left."""
        if self.in_flight >= self.limit:
            raise Overloaded(
                f"this API process is serving {self.limit} re-filters and downloads already "
                "(MAX_CONCURRENT_REFILTERS); try again in a second"
            )
        self.in_flight += 1
        if self._turns is None:
            self._turns = asyncio.Semaphore(self.running)
        try:
            await self._turns.acquire()
        except BaseException:
            self.in_flight -= 1
            raise

    def leave(self) -> None:
        self._turns.release()
        self.in_flight -= 1


async def heavy_request(request: Request) -> AsyncIterator[None]:
    """A dependency: the request runs only with a place in its app's :class:`Admission`."""
    admission: Admission = request.app.state.admission
    await admission.enter()
    try:
        yield
    finally:
        admission.leave()


HeavyDep = Annotated[None, Depends(heavy_request)]
