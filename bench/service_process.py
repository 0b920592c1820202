"""``shapespectra serve`` in a subprocess for the HTTP benchmarks: embedded Redis, a free port."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def running_service(
    workers: int = 1, api_processes: int = 1, **settings: str
) -> Iterator[tuple[str, subprocess.Popen]]:
    """The service's base URL and its process (the API runs in it; workers and Redis do not).

    ``settings`` are service settings as environment variables (``MAX_VERTICES="5000000"``).
    """
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k != "REDIS_URL"}
    data_dir = tempfile.mkdtemp(prefix="shapespectra-bench-")
    env.update(DATA_DIR=data_dir, KEY_PREFIX="bench:", QUEUE_NAME="bench")
    env.update(settings)
    server = subprocess.Popen(
        [sys.executable, "-m", "shapespectra", "serve", "--port", str(port), "--workers", str(workers)]
        + ["--api-processes", str(api_processes)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                # without workers /readyz stays 503; the embedded Redis starts before the API
                if httpx.get(f"{base}/readyz" if workers else f"{base}/healthz").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        else:
            raise RuntimeError("the service did not become ready in 30 s")
        yield base, server
    finally:
        server.terminate()
        server.wait(timeout=60)
        shutil.rmtree(data_dir, ignore_errors=True)
