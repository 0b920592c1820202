"""The API as ``shapespectra serve`` runs it, and supervises the rest meanwhile
(:class:`RunningApi`): in a thread of serve's process (uvicorn), or with ``--api-processes N``
(N > 1) in N supervised processes (:mod:`supervisor.api_process`) accepting on one listening
socket bound here. Those share the band cache through the cache Redis; each keeps its own
in-memory re-filter cache (``REFILTER_CACHE_BYTES`` each) and its own upload readers, and their
metrics are summed (``PROMETHEUS_MULTIPROC_DIR`` under ``DATA_DIR``).
"""

from __future__ import annotations

import shutil
import signal
import socket
import sys
import threading
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

import uvicorn

from service.settings import ServiceSettings

from .api_process import api_config
from .children import Child, Supervisor


class RunningApi:
    """The API while it runs: truthy once it answered, :meth:`wait_for_stop` supervises until a
    signal (or the API's end) and stops it."""

    def __init__(self, supervisor: Supervisor, is_up: Callable[[], bool], stop: Callable[[], None]):
        self.supervisor = supervisor
        self.is_up = is_up
        self.stop = stop
        self.stopping: list[int] = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, frame: self.stopping.append(signum))
        self.started = False

    def __bool__(self) -> bool:
        return self.started

    def wait_for_stop(self) -> None:
        while not self.stopping and self.is_up():
            self.supervisor.poll()
            time.sleep(0.2)
        self.stop()


def serve_api_in_a_thread(
    supervisor: Supervisor, settings: ServiceSettings, host: str, port: int
) -> RunningApi:
    server = uvicorn.Server(api_config(settings, host=host, port=port))
    api = threading.Thread(target=server.run, name="api", daemon=True)

    def stop() -> None:
        server.should_exit = True
        api.join(timeout=30)

    running = RunningApi(supervisor, api.is_alive, stop)
    api.start()
    while not server.started and api.is_alive():
        time.sleep(0.05)
    running.started = server.started
    return running


def serve_api_in_processes(
    supervisor: Supervisor,
    settings: ServiceSettings,
    env: dict[str, str],
    host: str,
    port: int,
    count: int,
    data_dir: Path,
) -> RunningApi:
    """``count`` supervised API processes accepting on one socket bound here."""
    metrics_dir = data_dir / "metrics"
    shutil.rmtree(metrics_dir, ignore_errors=True)  # counters of processes of an earlier serve
    metrics_dir.mkdir(parents=True)
    listener = socket.create_server((host, port), backlog=2048)  # OSError: the port is taken
    listener.set_inheritable(True)
    api_env = dict(
        env, MAX_RESULT_BYTES=str(settings.max_result_bytes), PROMETHEUS_MULTIPROC_DIR=str(metrics_dir)
    )

    def forget(child: Child, pid: int) -> None:
        from prometheus_client.multiprocess import mark_process_dead

        mark_process_dead(pid, str(metrics_dir))

    children: list[Child] = []

    def stop() -> None:
        supervisor.stop(children, 30)
        listener.close()

    running = RunningApi(supervisor, lambda: True, stop)  # a process that ends is started again
    argv = [sys.executable, "-m", "supervisor.api_process", "--fd", str(listener.fileno())]
    children += [
        supervisor.start(Child(f"api {i}", argv, api_env, forget, pass_fds=(listener.fileno(),)))
        for i in range(count)
    ]
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}/healthz"
    while not running.stopping and any(c.proc.poll() is None for c in children):
        try:
            with urllib.request.urlopen(url, timeout=1) as answer:
                running.started = answer.status == 200
                break
        except OSError:
            supervisor.poll()
            time.sleep(0.1)
    if not running.started:
        running.is_up = lambda: False  # none came up: stop instead of restarting them for ever
    return running
