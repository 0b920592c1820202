"""Faults across hosts: the compose deployment in containers (``bash dev.sh deploy``), each worker
its own network host, Redis with a password over TLS, and its containers killed, cut off, frozen
and restarted while decompositions run. One deployment for the module, of its own project and
port; everything it started is removed at the end, whatever happens.

Each test prints what it measured (``-s`` shows it).
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
import yaml

from tests.conftest import COW, DATA, container_engine
from tests.containers.deployment import ROOT, Deployment

pytestmark = [pytest.mark.containers, pytest.mark.slow]

HOMER = DATA / "homer.obj"
CUT_SECONDS = 12
"""How long a worker is cut off or frozen: twice its heartbeat's interval and grace together
(compose.test.yml's 2 s and 4 s), so that the other worker's maintenance (every 3 s) may take its
job over."""

LONG_STEPS = 1600
"""m1 steps on homer (6,002 vertices) that make a job of several seconds with the image's compiled
kernels: long enough to hit mid-job (MAX_STEPS is 2000)."""

JOB_RETRIES = 3
"""As tests/containers/compose.test.yml sets it."""

FINISHED: list[str] = []
"""Every decomposition the module saw finish: still readable after the queue's Redis restarts."""


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    engine = container_engine()
    state = tmp_path_factory.mktemp("deploy")
    deployment = Deployment(engine, f"sstest{os.getpid()}", state, workers=2, tls=True)

    def interrupted(signum, frame):  # a SIGTERM (a CI's timeout) tears down as Ctrl-C does
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupted)
    try:
        built = deployment.build_image()
        start = time.monotonic()
        deployment.up()
        print(f"\nmeasured: image built in {built:.1f} s; deployment up in {time.monotonic() - start:.1f} s")
        deployment.wait_ready(workers=2)
        yield deployment
    finally:  # a failure, Ctrl-C or SIGTERM, in the tests or in up() itself
        signal.signal(signal.SIGTERM, previous)
        deployment.down()
        assert deployment.left() == []


@pytest.fixture(scope="module")
def homer_id(deployment) -> str:
    return deployment.upload(HOMER)


def long_job(deployment, homer_id, steps: int) -> str:
    """A fresh ~10 s decomposition (a new step count: never cached), once it runs on a worker."""
    decomposition_id = deployment.decompose(homer_id, "m1", steps=steps)
    deployment.wait_status(decomposition_id, {"running"}, timeout=60)
    time.sleep(1.5)  # into the flow
    return decomposition_id


def finish(deployment, decomposition_id: str, since: float, timeout: float = 240) -> float:
    try:
        deployment.wait_status(decomposition_id, {"finished"}, timeout=timeout)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\n{deployment.report(decomposition_id)}") from None
    FINISHED.append(decomposition_id)
    return time.monotonic() - since


def test_a_decomposition_runs_through_redis_with_a_password_over_tls(deployment):
    """The URLs say rediss:// with a password; Redis refuses plain TCP and unauthenticated clients."""
    for service in ("api", "worker"):
        env = dict(
            e.split("=", 1) for e in deployment.inspect(deployment.containers(service)[0])["Config"]["Env"]
        )
        assert env["REDIS_URL"].startswith("rediss://:") and env["REDIS_URL"].endswith("@redis-queue:6379/0")
        assert env["REDIS_CA_CERT"] == "/tls/ca.crt"
    queue = deployment.containers("redis-queue")[0]
    plain = deployment.run("exec", queue, "redis-cli", "ping", check=False)
    assert "PONG" not in plain.stdout  # no plain port
    anonymous = deployment.run(
        "exec", queue, "env", "-u", "REDISCLI_AUTH", "redis-cli", "--tls", "--cacert", "/tls/ca.crt", "ping"
    )
    assert "NOAUTH" in anonymous.stdout
    wrong = deployment.run(
        "exec", "-e", "REDISCLI_AUTH=wrong", queue, "redis-cli", "--tls", "--cacert", "/tls/ca.crt", "ping"
    )
    assert "WRONGPASS" in wrong.stdout + wrong.stderr
    assert deployment.redis_cli("redis-queue", "ping") == "PONG"
    assert "aof_enabled:1" in deployment.redis_cli("redis-queue", "info", "persistence")
    assert deployment.redis_cli("redis-cache", "config", "get", "maxmemory").split()[-1] == str(4 * 1024**3)
    start = time.monotonic()
    cow = deployment.decompose(deployment.upload(COW), "m1")
    print(f"\nmeasured: cow m1 through the deployment in {finish(deployment, cow, start):.1f} s")
    hosts = {deployment.inspect(name)["Config"]["Hostname"] for name in deployment.containers("worker")}
    assert len(hosts) == 2  # each worker its own network host


def dockerfile_healthcheck() -> list[str]:
    """The command of the Dockerfile's HEALTHCHECK (its ``CMD [...]`` line)."""
    lines = (ROOT / "Dockerfile").read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("HEALTHCHECK"))
    command = next(line.strip() for line in lines[at:] if line.strip().startswith("CMD"))
    return json.loads(command[3:].strip())


def test_the_image_runs_as_a_user_and_answers_its_own_healthcheck(deployment):
    """The API's container, of deploy/build-image.sh's image: a user other than root, the
    library, service and worker importable, the Dockerfile's HEALTHCHECK passing inside it."""
    api = deployment.containers("api")[0]
    assert deployment.run("exec", api, "id", "-u").stdout.strip() not in ("", "0")
    imports = deployment.run(
        "exec", api, "python", "-c", "import shapespectra, service.asgi, worker; print('ok')"
    )
    assert imports.stdout.strip() == "ok"
    assert deployment.run("exec", api, *dockerfile_healthcheck(), check=False).returncode == 0
    # labelled with the digest of its inputs, and so kept as it is by the next build of this checkout
    digest = deployment.build_script("app", "--digest").stdout.strip()
    labels = json.loads(
        deployment.run("image", "inspect", "--format", "{{json .Config.Labels}}", deployment.image).stdout
    )
    assert labels["org.shapespectra.inputs"] == digest
    again = deployment.build_script()
    assert again.returncode == 0 and "is up to date" in again.stderr, again.stderr[-2000:]
    # another checkout of the same inputs (a clone) takes that image under its own name
    other = f"localhost/sstest-other-{os.getpid()}:latest"
    clone = deployment.build_script(IMAGE=other)
    try:
        assert clone.returncode == 0 and "built from these very inputs" in clone.stderr, clone.stderr[-2000:]
        ids = {
            deployment.run("image", "inspect", "--format", "{{.Id}}", name).stdout
            for name in (other, deployment.image)
        }
        assert len(ids) == 1
    finally:
        deployment.run("rmi", other, check=False)


def test_every_worker_container_sigkilled_mid_job_and_the_job_finishes(deployment, homer_id):
    """``kill -s KILL`` of every worker container while a job runs: podman takes a kill for a stop
    by the user (the restart policy does not restart it); started again, as an operator or an
    orchestrator would, a worker finds the job abandoned past the heartbeat grace and re-runs it."""
    decomposition_id = long_job(deployment, homer_id, LONG_STEPS)
    workers = deployment.containers("worker")
    killed = time.monotonic()
    deployment.run("kill", "-s", "KILL", *workers)
    try:
        time.sleep(3)
        restarted_by_policy = [w for w in workers if deployment.inspect(w)["State"]["Running"]]
        assert deployment.status(decomposition_id)["status"] != "finished", "the job ended before the kill"
    finally:  # the next tests need the workers
        down = [w for w in workers if not deployment.inspect(w)["State"]["Running"]]
        if down:
            deployment.run("start", *down)
    took = finish(deployment, decomposition_id, killed)
    print(
        f"\nmeasured: every worker SIGKILLed mid-job ({len(workers)}); restarted by the policy: "
        f"{len(restarted_by_policy)}; the job finished {took:.1f} s after the kill, "
        f"attempts {deployment.attempts(decomposition_id, JOB_RETRIES)}"
    )


def test_every_worker_process_crashing_is_restarted_by_the_policy(deployment, homer_id):
    """SIGKILL of each worker container's process from the host (a crash, an OOM kill): the
    ``unless-stopped`` policy starts the containers again and the job is re-run."""
    if not deployment.engine.endswith("podman"):
        pytest.skip("the container's process is on this host with podman only")
    deployment.wait_ready(workers=2)
    decomposition_id = long_job(deployment, homer_id, LONG_STEPS + 1)
    workers = deployment.containers("worker")
    before = {w: deployment.inspect(w)["RestartCount"] for w in workers}
    killed = time.monotonic()
    for worker in workers:
        os.kill(deployment.inspect(worker)["State"]["Pid"], 9)
    assert deployment.status(decomposition_id)["status"] != "finished", "the job ended before the crash"
    took = finish(deployment, decomposition_id, killed)
    restarts = {w: deployment.inspect(w)["RestartCount"] - before[w] for w in workers}
    assert all(count >= 1 for count in restarts.values()), restarts
    print(
        f"\nmeasured: every worker process crashed mid-job; restarts {restarts}; finished {took:.1f} s after, "
        f"attempts {deployment.attempts(decomposition_id, JOB_RETRIES)}"
    )


def busy_worker(deployment) -> str:
    """The worker container whose rq work horse runs a job (a second python process in it)."""
    count = (
        "import os; print(sum(1 for p in os.listdir('/proc') if p.isdigit() and int(p) != os.getpid() "
        "and b'worker' in open(f'/proc/{p}/cmdline', 'rb').read()))"
    )
    for worker in deployment.containers("worker"):
        if int(deployment.run("exec", worker, "python", "-c", count).stdout) > 1:
            return worker
    raise AssertionError("no worker runs a job")


def test_a_worker_cut_off_from_redis_past_the_grace_loses_nothing(deployment, homer_id):
    """The busy worker's container disconnected from the network for CUT_SECONDS, past the
    heartbeat grace (compose.test.yml): the other worker may take the job over; the cut-off one
    comes back and registers again."""
    deployment.wait_ready(workers=2)
    decomposition_id = long_job(deployment, homer_id, LONG_STEPS + 2)
    worker = busy_worker(deployment)
    cut = time.monotonic()
    deployment.run("network", "disconnect", deployment.network, worker)
    try:
        # what the API reads now was written before the cut: the other worker takes a job over
        # only past the grace
        assert deployment.status(decomposition_id)["status"] != "finished", "the job ended before the cut"
        while (
            deployment.status(decomposition_id)["status"] != "finished"
            and time.monotonic() - cut < CUT_SECONDS
        ):
            time.sleep(0.25)
        finished_while_cut = time.monotonic() - cut
        time.sleep(max(0.0, CUT_SECONDS - (time.monotonic() - cut)))
    finally:
        deployment.run("network", "connect", deployment.network, worker)
    reconnected = time.monotonic()
    took = finish(deployment, decomposition_id, cut)
    doc = deployment.status(decomposition_id)
    assert doc["status"] == "finished" and doc["bands"]
    attempts = deployment.attempts(decomposition_id, JOB_RETRIES)
    # the cut-off worker is back on the queue: both registered, its container never restarted
    deployment.wait_ready(workers=2, timeout=120)
    assert deployment.inspect(worker)["State"]["Running"]
    print(
        f"\nmeasured: the busy worker cut off {CUT_SECONDS} s mid-job; the job finished {min(finished_while_cut, took):.1f} s "
        f"after the cut (attempts {attempts}); both workers ready {time.monotonic() - reconnected:.1f} s "
        "after reconnecting"
    )


def test_a_worker_paused_mid_job_and_unpaused(deployment, homer_id):
    """The busy worker frozen (cgroup freezer) for CUT_SECONDS and thawed: its heartbeats stop, the other
    worker may take the job over; the thawed one goes on, and nothing is lost."""
    deployment.wait_ready(workers=2)
    decomposition_id = long_job(deployment, homer_id, LONG_STEPS + 3)
    worker = busy_worker(deployment)
    paused = time.monotonic()
    tries = 0
    # runc's cgroup-v1 freezer gives up ("unable to freeze") when a process of the cgroup is forking
    # or exiting as it freezes (the exec that found the busy worker, a work horse): try again
    while tries < 5 and deployment.run("pause", worker, check=False).returncode != 0:
        tries += 1
        time.sleep(0.5)
    tries += 1
    assert deployment.inspect(worker)["State"]["Status"] == "paused", (
        f"{worker} would not pause in {tries} tries"
    )
    try:
        assert deployment.status(decomposition_id)["status"] != "finished", "the job ended before the pause"
        time.sleep(CUT_SECONDS)  # past the heartbeat grace: the other worker may take the job over
    finally:
        deployment.run("unpause", worker)
    took = finish(deployment, decomposition_id, paused)
    assert deployment.inspect(worker)["State"]["Running"]
    print(
        f"\nmeasured: the busy worker paused {CUT_SECONDS} s mid-job ({tries} pause tries); the job finished {took:.1f} s after the pause "
        f"(attempts {deployment.attempts(decomposition_id, JOB_RETRIES)})"
    )


def test_the_queue_redis_killed_and_started_keeps_every_finished_decomposition(deployment):
    """SIGKILL, not a clean shutdown (which would save an RDB snapshot too): only the append-only
    file (fsync every second) brings the finished work back."""
    assert FINISHED, "the tests before this one finish decompositions"
    time.sleep(1.5)  # the last writes' fsync
    queue = deployment.containers("redis-queue")[0]
    killed = time.monotonic()
    deployment.run("kill", "-s", "KILL", queue)
    deployment.run("start", queue)
    back = deployment.wait_ready(timeout=120)
    for decomposition_id in FINISHED:
        assert deployment.status(decomposition_id)["status"] == "finished", decomposition_id
    print(
        f"\nmeasured: queue Redis killed and started; ready {time.monotonic() - killed:.1f} s later ({back:.1f} s wait); {len(FINISHED)} finished decompositions all readable"
    )


def test_the_api_container_restarted_serves_a_refilter_again(deployment):
    decomposition_id = FINISHED[0]
    body = {"gains": [0.5] * len(deployment.status(decomposition_id)["bands"])}
    before = deployment.http.post(f"/v1/decompositions/{decomposition_id}/filter", json=body)
    assert before.status_code == 200, before.text
    start = time.monotonic()
    deployment.run("restart", deployment.containers("api")[0])
    back = deployment.wait_ready(timeout=120)
    first = time.monotonic()
    after = deployment.http.post(f"/v1/decompositions/{decomposition_id}/filter", json=body)
    refilter = time.monotonic() - first
    assert after.status_code == 200 and after.content == before.content
    print(
        f"\nmeasured: API restarted, ready in {time.monotonic() - start - refilter:.1f} s ({back:.1f} s wait); first re-filter from the cache Redis {refilter * 1000:.0f} ms"
    )


def rendered_for_podman(deployment, manifest: Path, replace_env: dict[str, str]) -> str:
    """A Deployment of deploy/k8s with its settings inline (podman kube play has no ConfigMap or
    Secret references to resolve here), one replica, the deployment's TLS folder as a volume,
    and the image this deployment built (the manifest names the one a user pushes; on a machine
    where none of that name was ever built, kube play would try to pull it)."""
    document = next(d for d in yaml.safe_load_all(manifest.read_text()) if d["kind"] == "Deployment")
    document["spec"]["replicas"] = 1
    pod = document["spec"]["template"]["spec"]
    for container in pod["containers"]:
        container["image"], container["imagePullPolicy"] = deployment.image, "Never"
        container.pop("envFrom", None)
        container["env"] = [{"name": k, "value": v} for k, v in replace_env.items()]
        container["volumeMounts"] = [{"name": "tls", "mountPath": "/tls", "readOnly": True}]
    pod["volumes"] = [
        {"name": "tls", "hostPath": {"path": str(deployment.state_dir / "tls"), "type": "Directory"}}
    ]
    return yaml.safe_dump(document)


def test_kube_play_of_the_api_and_worker_deployments_answers_readyz(deployment, tmp_path):
    if not deployment.engine.endswith("podman"):
        pytest.skip("podman kube play: docker has no equivalent")
    password = (deployment.state_dir / "redis-password").read_text().strip()
    env = {
        "REDIS_URL": f"rediss://:{password}@redis-queue:6379/0",
        "CACHE_REDIS_URL": f"rediss://:{password}@redis-cache:6379/0",
        "REDIS_CA_CERT": "/tls/ca.crt",
    }
    manifests = {}
    for name in ("api", "workers"):
        manifests[name] = tmp_path / f"{name}.yaml"
        manifests[name].write_text(
            rendered_for_podman(deployment, ROOT / "deploy" / "k8s" / f"{name}.yaml", env)
        )
    played = []
    try:
        for path in manifests.values():
            played.append(path)
            deployment.run(
                "kube",
                "play",
                "--network",
                deployment.network,
                str(path),
                timeout=180,
                env=deployment.podman_conf(),
            )
        api = "shapespectra-api-pod-0-api"
        readyz = "import urllib.request, json; print(json.load(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=3))['status'])"
        deadline = time.monotonic() + 120
        while True:
            answer = deployment.run("exec", api, "python", "-c", readyz, check=False)
            if answer.stdout.strip() == "ready" or time.monotonic() > deadline:
                break
            time.sleep(1)
        assert answer.stdout.strip() == "ready", answer.stderr[-2000:]
        deployment.wait_ready(workers=3, timeout=120)  # the compose workers and the played one
    finally:
        for path in played:
            deployment.run("kube", "down", str(path), check=False, env=deployment.podman_conf())
