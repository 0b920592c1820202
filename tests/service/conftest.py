"""The API in this process (FastAPI's TestClient, jobs run by rq's SimpleWorker) for the fast
tests, and the real stack for the end-to-end ones: ``python -m worker`` processes and uvicorn on
loopback, on the test Redis (see tests/conftest.py), under a prefix and queue of their own."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
import redis
import uvicorn
from fastapi.testclient import TestClient

from service.main import create_app
from service.settings import ServiceSettings
from store.processes import die_with_parent
from tests.conftest import COW, cleanup, free_port, own_settings

ROOT = Path(__file__).resolve().parents[2]

ALLPASS = {"transfer": {"kind": "piecewise", "points": [[0.0, 1.0]]}}
"""A filter request that keeps every band (H = 1 everywhere): an empty filter is refused."""


# -- in this process ---------------------------------------------------------------------------


@pytest.fixture
def client(settings):
    """The API on this test's own deployment; jobs stay queued until ``run_jobs()``."""
    with TestClient(create_app(settings)) as client:
        yield client


def client_for(settings: ServiceSettings, **overrides) -> TestClient:
    """Another API on the same Redis, prefix and queue, with other settings."""
    return TestClient(create_app(settings.model_copy(update=overrides)))


@pytest.fixture
def cow_id(client) -> str:
    response = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())})
    assert response.status_code == 201, response.text
    return response.json()["id"]


def decomposed(client, run_jobs, mesh_id: str, method: str = "m1", **params) -> dict:
    """POST a decomposition, run the queue, and return its finished body."""
    response = client.post(
        "/v1/decompositions", json={"mesh_id": mesh_id, "method": method, "params": params}
    )
    assert response.status_code in (200, 202), response.text
    run_jobs()
    body = client.get(f"/v1/decompositions/{response.json()['id']}").json()
    assert body["status"] == "finished", body
    return body


# -- real processes ----------------------------------------------------------------------------


@pytest.fixture(scope="session")
def live_settings(redis_url):
    settings = own_settings(redis_url)
    yield settings
    cleanup(redis.Redis.from_url(redis_url), settings)


def child(argv: list[str], **kwargs) -> subprocess.Popen:
    """A process of the tests' own that ends with them (SIGTERM when this process goes, however
    it goes: a killed pytest leaves no serve, worker or Redis behind)."""
    parent = os.getpid()
    return subprocess.Popen(argv, preexec_fn=lambda: die_with_parent(parent, signal.SIGTERM), **kwargs)


def worker_env(settings: ServiceSettings) -> dict:
    env = dict(os.environ)
    env.update(REDIS_URL=settings.redis_url, KEY_PREFIX=settings.key_prefix, QUEUE_NAME=settings.queue_name)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture(scope="session")
def workers(live_settings):
    """Two real rq worker processes (``python -m worker``) on the live stack's queue."""
    settings = live_settings
    procs = [
        child(
            [sys.executable, "-m", "worker", "--name", f"{settings.queue_name}-w{i}"],
            cwd=ROOT,
            env=worker_env(settings),
        )
        for i in range(2)
    ]
    connection = redis.Redis.from_url(settings.redis_url)
    from rq import Worker

    deadline = time.time() + 60
    while time.time() < deadline:
        names = {w.name for w in Worker.all(connection=connection)}
        if all(f"{settings.queue_name}-w{i}" in names for i in range(2)):
            break
        time.sleep(0.2)
    else:
        raise RuntimeError("the rq workers did not start")
    yield procs
    for p in procs:
        stop_worker(p)


def stop_worker(proc: subprocess.Popen) -> None:
    """rq's warm shutdown (SIGTERM), then its cold one (a second SIGTERM), then SIGKILL."""
    for action, wait in ((proc.terminate, 10), (proc.terminate, 5), (proc.kill, 5)):
        if proc.poll() is not None:
            return
        action()
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue


class LiveServer:
    """uvicorn serving an app in a thread, on a free loopback port."""

    def __init__(self, app):
        self.port = free_port()
        self.server = uvicorn.Server(
            uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning")
        )
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> str:
        self.thread.start()
        deadline = time.time() + 20
        while not self.server.started and time.time() < deadline:
            time.sleep(0.05)
        return f"http://127.0.0.1:{self.port}"

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


@pytest.fixture(scope="session")
def base_url(live_settings, workers):
    with LiveServer(create_app(live_settings)) as url:
        yield url


@pytest.fixture
def api(base_url):
    with httpx.Client(base_url=base_url, timeout=60) as client:
        yield client


def wait_finished(api: httpx.Client, dec_id: str, timeout: float = 120) -> tuple[dict, list[float]]:
    """Poll until the decomposition leaves queued/running; returns its body and the progress seen."""
    seen = []
    deadline = time.time() + timeout
    while time.time() < deadline:
        body = api.get(f"/v1/decompositions/{dec_id}").json()
        seen.append(body["progress"])
        if body["status"] not in ("queued", "running"):
            return body, seen
        time.sleep(0.05)
    raise TimeoutError(f"decomposition {dec_id} did not finish in {timeout} s")


class ServeProcess:
    """``shapespectra serve`` as a process of its own (embedded Redis unless ``REDIS_URL`` is
    given), its output in a file; ready once ``/readyz`` answers 200."""

    def __init__(self, data_dir: Path, workers: int = 1, **env: str):
        self.data_dir = data_dir
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = data_dir.parent / f"{data_dir.name}-serve.log"
        self.env = {k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "KEY_PREFIX", "QUEUE_NAME")}
        self.env.update(DATA_DIR=str(data_dir), PYTHONPATH=str(ROOT), **env)
        self.args = ["--port", str(self.port), "--workers", str(workers)]
        self.proc: subprocess.Popen | None = None
        self.log_start = 0
        """Where :attr:`log` starts in the file (a test of a shared serve reads its own lines)."""

    def start(self, *extra: str, wait: bool = True) -> ServeProcess:
        """Start serve (it ends with the test process, SIGTERM); wait until ready unless told not to
        (a serve that does not become ready is stopped before the error is raised)."""
        with open(self.log_path, "ab") as log:
            self.proc = child(
                [sys.executable, "-m", "shapespectra", "serve", *self.args, *extra],
                cwd=self.data_dir.parent,
                env=self.env,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        if wait:
            try:
                self.wait_ready(60)
            except BaseException:
                self.stop()
                raise
        return self

    @property
    def log(self) -> str:
        with open(self.log_path, "rb") as log:
            log.seek(self.log_start)
            return log.read().decode(errors="replace")

    def new_log(self) -> None:
        """From now on :attr:`log` holds only what serve writes after this."""
        self.log_start = self.log_path.stat().st_size

    def ready(self) -> bool:
        try:
            return httpx.get(f"{self.url}/readyz", timeout=5).status_code == 200
        except httpx.TransportError:
            return False

    def wait_ready(self, seconds: float) -> float:
        """Seconds until ready; raises after ``seconds``."""
        start = time.monotonic()
        while not self.ready():
            if self.proc.poll() is not None:
                raise RuntimeError(f"serve exited with {self.proc.returncode}:\n{self.log[-3000:]}")
            if time.monotonic() - start > seconds:
                raise TimeoutError(f"serve was not ready in {seconds} s:\n{self.log[-3000:]}")
            time.sleep(0.1)
        return time.monotonic() - start

    def children(self) -> list[int]:
        """Pids of every process below serve (workers, their horses, Redis)."""
        return descendants(self.proc.pid)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def cmdline(pid: int) -> str:
    """A process's command line, words joined by spaces; "" once it is gone."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def stat_fields(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command's name (state, parent, ...), None once the
    process is gone: processes come and go while a test reads them."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of a process so far (0 once it is gone)."""
    fields = stat_fields(pid)
    return 0.0 if fields is None else (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle(pid: int, seconds: float = 0.5) -> bool:
    """Whether ``pid`` sleeps now and used (next to) no CPU for ``seconds``: it waits for
    something. (Its state too, not the CPU time alone: on a loaded machine a process still
    computing can get little CPU for a while, but it stays runnable, R, not S.)"""
    before = cpu_seconds(pid)
    time.sleep(seconds)
    return cpu_seconds(pid) - before < 0.05 and (stat_fields(pid) or ["gone"])[0] == "S"


def descendants(pid: int) -> list[int]:
    """Pids of every process below ``pid``, from /proc, each after its parent."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
        for child in children:
            found += [child, *descendants(child)]
    return found
