"""The upload readers' pool in this process, with real reader processes: its count of readers
stays true when a request is cancelled while it takes one, and when a reader cannot start."""

from __future__ import annotations

import asyncio
import errno
import os
import signal
import threading

import pytest

from service import intake
from tests.conftest import wait_until


@pytest.fixture
def pool():
    started = intake.IntakePool(processes=2, memory_bytes=2 * 1024**3, seconds=10)
    started.start()
    yield started
    started.close()


def test_a_request_cancelled_while_it_takes_a_reader_gives_it_back(pool, monkeypatch):
    inside, go_on, took = threading.Event(), threading.Event(), threading.Event()
    take = pool._take

    def take_when_cancelled(client):
        inside.set()
        go_on.wait(5)
        reader = take(client)
        took.set()
        return reader

    monkeypatch.setattr(pool, "_take", take_when_cancelled)

    async def cancelled_claim() -> None:
        claim = asyncio.create_task(pool._claim(None))
        await asyncio.to_thread(inside.wait, 5)
        claim.cancel()  # (while its thread takes a reader)
        go_on.set()
        with pytest.raises(asyncio.CancelledError):
            await claim
        await asyncio.to_thread(took.wait, 5)
        for _ in range(500):  # (until the thread's answer reaches the loop and goes back: 5 s at most)
            if pool.counts()["busy"] == 0:
                break
            await asyncio.sleep(0.01)

    asyncio.run(cancelled_claim())
    assert pool.counts() == {"idle": 2, "busy": 0, "replaced": 0}


def test_the_reaper_outlives_a_reader_that_cannot_start(pool, monkeypatch, caplog):
    start = intake._Reader.__init__
    failures = []

    def out_of_descriptors(self, memory_bytes):
        if not failures:
            failures.append(1)
            raise OSError(errno.EMFILE, "Too many open files")
        start(self, memory_bytes)

    killed = pool._idle[0].process.pid
    monkeypatch.setattr(intake._Reader, "__init__", out_of_descriptors)
    os.kill(killed, signal.SIGKILL)
    wait_until(
        lambda: pool.counts() == {"idle": 2, "busy": 0, "replaced": 1},
        10,
        lambda: f"the dead reader replaced, two idle again ({pool.counts()})",
    )
    assert failures
    assert killed not in [reader.process.pid for reader in pool._idle]
    assert "starting an upload reader failed" in caplog.text
