"""A compose deployment of its own, brought up and down with ``bash dev.sh deploy``, for the
containers tests and bench/containers.py: its own project name, API port and state folder, so a
user's deployment is never touched."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx

from store import Keys
from tests.conftest import free_port

ROOT = Path(__file__).resolve().parents[2]
TEST_COMPOSE = Path(__file__).with_name("compose.test.yml")
KEYS = Keys("shapespectra:", "shapespectra")
"""The deployment's keys: compose leaves KEY_PREFIX and QUEUE_NAME at their defaults."""


class Deployment:
    """One deployment: ``up()``, then the engine's commands on its containers, then ``down()``.

    Parameters
    ----------
    engine : path of podman or docker
    project : compose project name (every container, the network and the volumes carry it)
    state_dir : its ``DEPLOY_DIR``: the Redis password, the TLS CA and certificates
    workers : worker containers
    tls : rediss:// between every container and Redis (``REDIS_TLS=1``)
    image : the image of the API and the workers (``build_image()`` makes it from this checkout)
    more_compose : compose files on top of docker-compose.yml and compose.test.yml
    """

    def __init__(
        self,
        engine: str,
        project: str,
        state_dir: Path,
        workers: int = 2,
        tls: bool = True,
        image: str = "shapespectra:test",
        more_compose: tuple[Path, ...] = (),
    ):
        self.engine, self.project, self.state_dir = engine, project, state_dir
        self.workers, self.tls, self.image = workers, tls, image
        self.compose_files = ["docker-compose.yml", str(TEST_COMPOSE), *map(str, more_compose)]
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.network = f"{project}_default"
        self.http = httpx.Client(base_url=self.url, timeout=30)

    def env(self, workers: int | None = None) -> dict[str, str]:
        return {
            **os.environ,
            "PATH": f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}",  # its podman-compose
            "ENGINE": self.engine,
            "IMAGE": self.image,
            "DEPLOY_BUILD": "0",  # built by the fixture just before (build_image)
            "COMPOSE_PROJECT_NAME": self.project,
            "API_PORT": str(self.port),
            "WORKERS": str(self.workers if workers is None else workers),
            "DEPLOY_DIR": str(self.state_dir),
            "REDIS_TLS": "1" if self.tls else "0",
            "COMPOSE_FILE": ":".join(self.compose_files),
        }

    def dev_deploy(self, *args: str, workers: int | None = None, timeout: float = 1200) -> str:
        done = subprocess.run(
            ["bash", "dev.sh", "deploy", *args],
            cwd=ROOT,
            env=self.env(workers),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        assert done.returncode == 0, (
            f"dev.sh deploy {' '.join(args)}: {done.stdout[-2000:]}{done.stderr[-3000:]}"
        )
        return done.stdout

    def build_image(self) -> float:
        """deploy/build-image.sh of this checkout as ``image`` (seconds): under a second when nothing
        it reads changed, about half a minute when the code did, minutes when the dependencies or
        the base (where missing) must be made."""
        start = time.monotonic()
        done = self.build_script()
        assert done.returncode == 0, done.stderr[-3000:]
        return time.monotonic() - start

    def build_script(self, *args: str, **env: str) -> subprocess.CompletedProcess:
        """``bash deploy/build-image.sh args`` in this deployment's environment, plus ``env``."""
        return subprocess.run(
            ["bash", "deploy/build-image.sh", *args],
            cwd=ROOT,
            env={**self.env(), **env},
            capture_output=True,
            text=True,
            timeout=1800,
        )

    def up(self, workers: int | None = None) -> str:
        return self.dev_deploy(workers=workers)

    def down(self) -> str:
        return self.dev_deploy("down", "-v", timeout=300)

    def run(
        self, *args: str, check: bool = True, timeout: float = 120, env: dict[str, str] | None = None
    ) -> subprocess.CompletedProcess:
        done = subprocess.run([self.engine, *args], capture_output=True, text=True, timeout=timeout, env=env)
        assert not check or done.returncode == 0, f"{' '.join(args)}: {done.stderr[-2000:]}"
        return done

    def containers(self, service: str) -> list[str]:
        """Names of the service's containers, running or not."""
        out = self.run(
            "ps",
            "-a",
            "--filter",
            f"label=com.docker.compose.project={self.project}",
            "--filter",
            f"label=com.docker.compose.service={service}",
            "--format",
            "{{.Names}}",
        ).stdout
        return sorted(out.split())

    def left(self) -> list[str]:
        """The containers, networks and volumes of the project that are still here."""
        label = f"label=com.docker.compose.project={self.project}"
        containers = self.run("ps", "-a", "-q", "--filter", label).stdout.split()
        networks = self.run("network", "ls", "-q", "--filter", label).stdout.split()
        volumes = self.run("volume", "ls", "-q", "--filter", label).stdout.split()
        return containers + networks + volumes

    def inspect(self, container: str) -> dict:
        return json.loads(self.run("inspect", container).stdout)[0]

    def report(self, decomposition_id: str) -> str:
        """What a failure needs to be read: each container's state and restarts, the job's record,
        the queue's registries, and the last lines of the api's and workers' logs."""
        lines = []
        for service in ("api", "worker"):
            for name in self.containers(service):
                state = self.inspect(name)
                lines.append(f"{name}: {state['State']['Status']}, restarts {state['RestartCount']}")
                log = self.run("logs", "--tail", "40", name, check=False)
                lines += ["  " + line for line in (log.stdout + log.stderr).splitlines()]
        job = self.job_key(decomposition_id)
        lines.append(
            f"{job}: " + self.redis_cli("redis-queue", "hmget", job, "status", "worker_name", "retries_left")
        )
        queue = f"rq:queue:{KEYS.queue}"
        for command, key in (
            ("zrange", f"rq:wip:{KEYS.queue}"),
            ("lrange", queue),
            ("lrange", f"{queue}:intermediate"),
        ):
            lines.append(f"{key}: " + self.redis_cli("redis-queue", command, key, "0", "-1"))
        lines.append("rq:workers: " + self.redis_cli("redis-queue", "smembers", "rq:workers"))
        return "\n".join(lines)

    def redis_cli(self, service: str, *command: str) -> str:
        """redis-cli in the service's Redis container, authenticated (REDISCLI_AUTH), over TLS if on."""
        tls = ["--tls", "--cacert", "/tls/ca.crt"] if self.tls else []
        return self.run("exec", self.containers(service)[0], "redis-cli", *tls, *command).stdout.strip()

    @staticmethod
    def job_key(decomposition_id: str) -> str:
        """The Redis hash of the decomposition's rq job."""
        return f"rq:job:{KEYS.job_id(decomposition_id)}"

    def attempts(self, decomposition_id: str, retries: int) -> int:
        """How many times rq started the decomposition's job (``retries`` is the deployment's
        JOB_RETRIES: rq counts down ``retries_left`` at each retry)."""
        left = self.redis_cli("redis-queue", "hget", self.job_key(decomposition_id), "retries_left")
        return 1 + retries - int(left) if left else 1

    def podman_conf(self) -> dict[str, str]:
        """The environment for podman commands that take no --ulimit (kube play): a containers.conf
        with the machine's limits (podman's defaults exceed some machines')."""
        import resource

        hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
        conf = self.state_dir / "containers.conf"
        conf.write_text(f'[containers]\ndefault_ulimits = ["nofile={hard}:{hard}", "nproc=4096:4096"]\n')
        return {**os.environ, "CONTAINERS_CONF": str(conf)}

    def wait_ready(self, workers: int | None = None, timeout: float = 120) -> float:
        """Seconds until /readyz answers 200 (with at least ``workers`` workers)."""
        start = time.monotonic()
        while True:
            try:
                answer = self.http.get("/readyz", timeout=5)
                if answer.status_code == 200 and (
                    workers is None or answer.json().get("workers", 0) >= workers
                ):
                    return time.monotonic() - start
            except httpx.HTTPError:
                pass
            assert time.monotonic() - start < timeout, f"{self.url}/readyz not ready in {timeout} s"
            time.sleep(0.5)

    def wait_workers_listening(self, timeout: float = 180) -> float:
        """Seconds until every worker container's rq loop has started (its log says so): /readyz
        counts registered workers, and a container killed without a goodbye stays registered a
        while, so it can say ready while new workers still warm up."""
        start = time.monotonic()
        for worker in self.containers("worker"):
            while "started with PID" not in self.run("logs", worker).stderr + self.run("logs", worker).stdout:
                assert time.monotonic() - start < timeout, f"{worker}'s rq loop did not start in {timeout} s"
                time.sleep(0.5)
        return time.monotonic() - start

    def upload(self, path: Path) -> str:
        answer = self.http.post("/v1/meshes", files={"file": (path.name, path.read_bytes())})
        assert answer.status_code in (200, 201), answer.text
        return answer.json()["id"]

    def decompose(self, mesh_id: str, method: str = "m1", **params) -> str:
        body = {"mesh_id": mesh_id, "method": method, "params": params}
        answer = self.http.post("/v1/decompositions", json=body)
        assert answer.status_code in (200, 202), answer.text
        return answer.json()["id"]

    def status(self, decomposition_id: str) -> dict:
        answer = self.http.get(f"/v1/decompositions/{decomposition_id}")
        assert answer.status_code == 200, answer.text
        return answer.json()

    def wait_status(self, decomposition_id: str, wanted: set[str], timeout: float = 180) -> dict:
        start = time.monotonic()
        while True:
            try:
                doc = self.status(decomposition_id)
                if doc["status"] in wanted:
                    return doc
                assert doc["status"] not in ("failed", "canceled", "expired"), doc
            except httpx.HTTPError:
                pass  # the API restarting
            assert time.monotonic() - start < timeout, f"{decomposition_id} not {wanted} in {timeout} s"
            time.sleep(0.25)
