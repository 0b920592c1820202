"""The fault suite: ``shapespectra serve`` under real faults, with real processes and its
embedded Redis. Nothing may stay broken once its cause is gone, and nothing may outlive serve.

Each test prints what it measured (recovery times); run with ``-s`` to see them.
"""

from __future__ import annotations

import os
import signal
import time
from datetime import UTC

import httpx
import pytest

from tests.conftest import COW, perturbed_cow, wait_until
from tests.service.conftest import ALLPASS, ServeProcess, cmdline, descendants, stat_fields

pytestmark = [pytest.mark.slow, pytest.mark.faults]

LONG_JOB = {"method": "naive", "params": {"steps": 700, "bands": 8}}
"""About 1.5 s of one worker on the cow (on the project's machine, in a warm process). The tests
sharing a serve each run it with a step count of their own: a decomposition done before is
answered from the cache, not run."""


def alive(pids: list[int]) -> list[int]:
    return [pid for pid in pids if (fields := stat_fields(pid)) is not None and fields[0] != "Z"]


def processes(serve: ServeProcess) -> dict[str, list[int]]:
    """serve's workers, their work horses and its Redis servers, by kind."""
    found: dict[str, list[int]] = {"worker": [], "horse": [], "queue": [], "cache": []}
    for pid in descendants(serve.proc.pid):
        line = cmdline(pid)
        if "queue.sock" in line:
            found["queue"].append(pid)
        elif "cache.sock" in line:
            found["cache"].append(pid)
        elif "supervisor.api_process" in line:
            found.setdefault("api", []).append(pid)
        elif "-m worker" in line and (fields := stat_fields(pid)) is not None:
            found["worker" if int(fields[1]) == serve.proc.pid else "horse"].append(pid)
    return found


@pytest.fixture(scope="module")
def shared_serve(tmp_path_factory):
    """One serve for the faults it must recover from: each test finds it whole again, or fails."""
    running = ServeProcess(
        tmp_path_factory.mktemp("supervision") / "data",
        workers=2,
        JOB_HEARTBEAT_SECONDS="2",
        MAINTENANCE_SECONDS="5",
    ).start()
    yield running
    running.stop()
    assert alive(descendants(running.proc.pid)) == []


@pytest.fixture
def serve(shared_serve):
    """The shared serve once it has recovered from the test before: ready, both workers back,
    no job running; its log read from here on."""
    wait_until(
        lambda: (
            shared_serve.ready()
            and (found := processes(shared_serve))["horse"] == []
            and len(found["worker"]) == 2
        ),
        60,
        lambda: (
            f"serve whole again after the test before: {processes(shared_serve)}\n{shared_serve.log[-2000:]}"
        ),
    )
    shared_serve.new_log()
    return shared_serve


def upload_cow(api: httpx.Client) -> str:
    return api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]


def submit(api: httpx.Client, mesh_id: str, job: dict = LONG_JOB, steps: int | None = None) -> str:
    params = dict(job["params"], **({"steps": steps} if steps else {}))
    response = api.post(
        "/v1/decompositions", json={"mesh_id": mesh_id, "method": job["method"], "params": params}
    )
    assert response.status_code == 202, response.text
    return response.json()["id"]


def wait_status(api: httpx.Client, dec_id: str, wanted: set[str], seconds: float) -> tuple[str, list[str]]:
    """Poll until the status is one of ``wanted``; returns it and every status seen, in order."""
    seen: list[str] = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            status = api.get(f"/v1/decompositions/{dec_id}").json()["status"]
        except (httpx.TransportError, KeyError):
            status = "unreachable"
        if not seen or seen[-1] != status:
            seen.append(status)
        if status in wanted:
            return status, seen
        time.sleep(0.1)
    raise TimeoutError(f"{dec_id} stayed {seen} for {seconds} s")


def wait_running(api: httpx.Client, dec_id: str, progress: float = 0.05) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        body = api.get(f"/v1/decompositions/{dec_id}").json()
        if body["status"] == "running" and body["progress"] >= progress:
            return
        time.sleep(0.1)
    raise TimeoutError(f"{dec_id} did not start")


def test_a_worker_killed_mid_job_is_replaced_and_its_job_finishes(serve):
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        dec_id = submit(api, upload_cow(api), steps=701)
        wait_running(api, dec_id)
        victims = processes(serve)["worker"]
        assert len(victims) == 2
        for pid in victims:  # both workers: the busy one and the idle one
            os.kill(pid, signal.SIGKILL)
        killed = time.monotonic()
        status, seen = wait_status(api, dec_id, {"finished", "failed"}, 120)
        assert status == "finished" and "expired" not in seen and "failed" not in seen, seen
        finished = time.monotonic() - killed
        # (a job the idle worker took as it died waited a minute for rq's cleanup, then ran twice)
        assert finished < 30, f"the job finished {finished:.0f} s after the kill; {seen}"
        ready = serve.wait_ready(30)
        assert alive(victims) == [] and len(processes(serve)["worker"]) == 2
        assert serve.log.count("Successfully completed") == 1, "the job ran more than once"
        assert "exited with signal 9; starting it again" in serve.log and "released the job(s)" in serve.log
    print(
        f"\nworkers SIGKILLed: job finished {finished:.1f} s later, ready again {ready:.1f} s after that; {seen}"
    )


def test_a_work_horse_killed_mid_job_is_retried(serve):
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        dec_id = submit(api, upload_cow(api), steps=702)
        wait_running(api, dec_id)
        horses = processes(serve)["horse"]
        assert len(horses) == 1
        os.kill(horses[0], signal.SIGKILL)
        killed = time.monotonic()
        status, seen = wait_status(api, dec_id, {"finished", "failed"}, 120)
        assert status == "finished", seen
    print(f"\nwork horse SIGKILLed: job finished {time.monotonic() - killed:.1f} s later; {seen}")


def test_embedded_redis_killed_with_every_worker_busy(serve):
    """SIGKILL of the queue's Redis, then of the cache's, while both workers run a job."""
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        mesh_id = upload_cow(api)
        jobs = [submit(api, mesh_id, steps=steps) for steps in (900, 901)]
        for dec_id in jobs:
            wait_running(api, dec_id)
        time.sleep(1.5)  # past the append-only files' one-second fsync
        ready = {}
        for which in ("queue", "cache"):
            (pid,) = processes(serve)[which]
            os.kill(pid, signal.SIGKILL)
            ready[which] = serve.wait_ready(30)
            assert f"redis ({which}) (pid {pid}) exited with signal 9" in serve.log
        outcomes = [wait_status(api, dec_id, {"finished", "failed", "expired"}, 120) for dec_id in jobs]
        assert [status for status, _ in outcomes] == ["finished", "finished"], outcomes
        assert api.get(f"/v1/meshes/{mesh_id}").status_code == 200  # the mesh outlived its server
    print(
        f"\nRedis SIGKILLed with 2 busy workers: ready again {ready['queue']:.1f} s (queue), "
        f"{ready['cache']:.1f} s (cache) later; both jobs finished"
    )


def test_both_redis_killed_right_after_a_202_delay_the_job_by_the_outage_alone(serve):
    """SIGKILL of both Redis servers the moment a job is accepted (a worker has just taken it,
    or is about to): the job runs again once they are back, without using up a retry (rq alone
    left it ``queued`` in no queue for two minutes, then spent a retry on it). The delay is the
    time from the kill to the start of the job's last run: what the job computes, slower on a
    busy machine, is not the outage's."""
    import redis
    from rq.job import Job
    from rq.serializers import JSONSerializer

    with httpx.Client(base_url=serve.url, timeout=30) as api:
        mesh_id = upload_cow(api)
        time.sleep(1.5)  # the mesh past the append-only file's fsync
        outcomes = []
        for job in (
            {"method": "m1", "params": {"steps": 30}},
            {**LONG_JOB, "params": {**LONG_JOB["params"], "steps": 703}},
        ):
            dec_id = submit(api, mesh_id, job)
            found = processes(serve)
            for which in ("queue", "cache"):
                os.kill(found[which][0], signal.SIGKILL)
            killed, killed_at = time.monotonic(), time.time()
            serve.wait_ready(30)
            status, seen = wait_status(api, dec_id, {"finished", "failed", "expired"}, 120)
            took = time.monotonic() - killed
            assert status == "finished", seen
            queue = redis.Redis(unix_socket_path=str(serve.data_dir / "queue.sock"))
            job_id = f"shapespectra-{dec_id}"
            delay = took  # a job whose result a hand-back found stored is deleted: all of it counts
            if queue.exists(f"rq:job:{job_id}"):
                rq_job = Job.fetch(job_id, connection=queue, serializer=JSONSerializer)
                assert rq_job.retries_left == 2
                started = rq_job.started_at.replace(tzinfo=rq_job.started_at.tzinfo or UTC)
                delay = started.timestamp() - killed_at
            outcomes.append((seen, took, delay))
        assert all(delay < 15 for _, _, delay in outcomes), outcomes
    print(
        "\nboth Redis SIGKILLed right after a 202: the jobs' last runs started "
        f"{', '.join(f'{o[2]:.1f} s' for o in outcomes)} later, finished {', '.join(f'{o[1]:.1f} s' for o in outcomes)} later"
    )


def test_status_reads_never_see_a_finishing_job_expired(serve):
    """Tight polling of many tiny jobs: running, then finished, never expired in between."""
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        mesh_id = upload_cow(api)
        for steps in range(4, 24):
            dec_id = submit(api, mesh_id, {"method": "m1", "params": {"steps": steps}})
            status, seen = wait_status(api, dec_id, {"finished", "failed"}, 60)
            assert status == "finished" and "expired" not in seen, seen


def test_a_running_job_is_canceled(serve):
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        dec_id = submit(api, upload_cow(api), steps=704)
        wait_running(api, dec_id)
        response = api.delete(f"/v1/decompositions/{dec_id}")
        assert response.status_code == 200 and response.json()["status"] == "canceled", response.text
        # the horse is gone, the worker listens
        wait_until(
            lambda: processes(serve)["horse"] == [] and serve.ready(),
            10,
            lambda: f"the canceled job's horse gone and serve ready: {processes(serve)}",
        )
        again = submit(api, upload_cow(api), steps=704)  # the canceled one, posted again: it runs
        status, seen = wait_status(api, again, {"finished", "failed"}, 60)
        assert status == "finished", seen


def test_serve_killed_leaves_nothing_running(tmp_path):
    serve = ServeProcess(tmp_path / "data", workers=2).start()
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        dec_id = submit(api, upload_cow(api))
        wait_running(api, dec_id)
    children = serve.children()
    kinds = processes(serve)
    assert len(kinds["worker"]) == 2 and len(kinds["horse"]) == 1 and kinds["queue"] and kinds["cache"]
    serve.proc.kill()
    serve.proc.wait()
    deadline = time.monotonic() + 10
    while alive(children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert alive(children) == [], [cmdline(pid) for pid in alive(children)]
    # the next serve on the same folder starts, and finds the job the dead one left
    again = ServeProcess(tmp_path / "data", workers=1).start()
    try:
        assert "is dead; released its job(s)" in again.log
        with httpx.Client(base_url=again.url, timeout=30) as api:
            assert wait_status(api, dec_id, {"finished", "failed"}, 120)[0] == "finished"
    finally:
        again.stop()


def filter_on_a_new_connection(url: str, dec_id: str) -> bytes:
    """One re-filter on a connection of its own (so the kernel picks the API process anew)."""
    with httpx.Client(base_url=url, timeout=30) as fresh:
        response = fresh.post(f"/v1/decompositions/{dec_id}/filter", json={"gains": [2.0] + [1.0] * 7})
    assert response.status_code == 200, response.text
    return response.content


def test_api_processes_share_the_port_and_the_bands_and_come_back_when_killed(tmp_path):
    """--api-processes 2: both accept on one port; each is SIGKILLed in turn (the second one
    after the first came back, so the answers then come from a process that never saw the
    decomposition: it reads the bands the other read, from the cache Redis); /metrics counts
    the requests of every process, the dead ones' too; SIGTERM then stops them all."""
    serve = ServeProcess(tmp_path / "data", workers=1).start("--api-processes", "2")
    try:
        deadline = time.monotonic() + 20  # serve prints its line once its own probe saw the API up
        while "(1 worker(s), 2 API processes, embedded Redis in" not in serve.log:
            assert time.monotonic() < deadline, serve.log[-2000:]
            time.sleep(0.1)
        first = sorted(processes(serve)["api"])
        assert len(first) == 2
        with httpx.Client(base_url=serve.url, timeout=30) as api:
            dec_id = submit(api, upload_cow(api), {"method": "m3", "params": {"bands": 8}})
            assert wait_status(api, dec_id, {"finished", "failed"}, 120)[0] == "finished"
        expected = filter_on_a_new_connection(serve.url, dec_id)
        answered = 1
        for victim in first:
            os.kill(victim, signal.SIGKILL)
            started = time.monotonic()
            for _ in range(10):  # the other process answers alone meanwhile
                assert filter_on_a_new_connection(serve.url, dec_id) == expected
                answered += 1
            while len(alive(processes(serve).get("api", []))) < 2:
                assert time.monotonic() - started < 20, serve.log[-2000:]
                time.sleep(0.1)
            print(f"API process {victim} killed: two again after {time.monotonic() - started:.1f} s")
        assert not set(processes(serve)["api"]) & set(first)
        for _ in range(10):
            assert filter_on_a_new_connection(serve.url, dec_id) == expected
            answered += 1
        assert serve.log.count("exited with signal 9; starting it again") == 2
        metrics = httpx.get(f"{serve.url}/metrics").text
        counted = sum(
            float(line.rsplit(" ", 1)[1])
            for line in metrics.splitlines()
            if line.startswith("shapespectra_request_seconds_count{")
            and 'route="/v1/decompositions/{dec_id}/filter"' in line
            and 'status="200"' in line
        )
        assert counted == answered
        # SIGTERM (a service manager's stop; the shared serve's teardown sends SIGINT) stops
        # every child: both API processes, the worker, both Redis servers
        children = serve.children()
        serve.proc.terminate()
        started = time.monotonic()
        assert serve.proc.wait(timeout=60) == 0
        assert alive(children) == [] and time.monotonic() - started < 15
    finally:
        serve.stop()


def test_a_second_serve_on_the_same_folder_is_refused_unless_told(serve, tmp_path):
    """A second serve on the shared serve's folder (its log a file of its own) exits, saying why
    and what to add; with --adopt-redis it runs beside it on the first's Redis."""
    import redis
    from rq import Worker

    def beside(name: str) -> ServeProcess:
        other = ServeProcess(serve.data_dir, workers=1)
        other.log_path = tmp_path / f"{name}.log"
        return other

    second = beside("second").start(wait=False)
    assert second.proc.wait(timeout=60) == 2
    assert "a Redis already serves" in second.log and "--adopt-redis" in second.log
    queue = redis.Redis(unix_socket_path=str(serve.data_dir / "queue.sock"))
    adopting = beside("adopting").start("--adopt-redis")

    def registered() -> set[int]:
        """The workers of both serves registered on the first's Redis, by pid (rq's registry also
        keeps the workers a test before killed, until they expire: not counted)."""
        ours = {pid for pid in descendants(adopting.proc.pid) if "-m worker" in cmdline(pid)}
        return (ours | set(processes(serve)["worker"])) & {w.pid for w in Worker.all(connection=queue)}

    try:  # the first's two and the adopter's one
        wait_until(lambda: len(registered()) == 3, 20, lambda: f"registered workers: {registered()}")
    finally:
        adopting.stop()
    assert serve.ready()  # the adopter left the first's Redis running


def test_under_real_eviction_the_cache_forgets_data_never_its_bookkeeping(tmp_path):
    """The cache Redis at a real, small maxmemory (allkeys-lru): decompositions past it evict the
    oldest meshes and bands. An evicted mesh is 410 (not 404), an evicted decomposition
    ``expired`` (not unknown) and computed again once its mesh is back; the queue, the workers
    and the requests live in the other Redis, so /readyz stays 200 and every job runs."""
    import redis

    # one worker: the jobs below run one after another
    serve = ServeProcess(tmp_path / "data", workers=1, REDIS_MAXMEMORY=str(6 * 1024**2)).start()
    try:
        cache = redis.Redis(unix_socket_path=str(tmp_path / "data" / "cache.sock"))
        assert cache.config_get("maxmemory-policy")["maxmemory-policy"] == "allkeys-lru"
        with httpx.Client(base_url=serve.url, timeout=30) as api:
            request = {"method": "m1", "params": {"steps": 9}}  # 8 bands of 2,903 vertices: 0.35 MB
            first_mesh = api.post("/v1/meshes", files={"file": ("c.ply", perturbed_cow(0))}).json()["id"]
            first = submit(api, first_mesh, request)
            assert wait_status(api, first, {"finished"}, 60)[0] == "finished"
            ready = []
            for seed in range(1, 21):
                mesh_id = api.post("/v1/meshes", files={"file": ("c.ply", perturbed_cow(seed))}).json()["id"]
                dec_id = submit(api, mesh_id, request)
                assert wait_status(api, dec_id, {"finished", "failed"}, 60)[0] == "finished"
                ready.append(api.get("/readyz").status_code)
            evicted = cache.info("stats")["evicted_keys"]
            assert evicted > 0 and set(ready) == {200}
            assert api.get(f"/v1/meshes/{first_mesh}").status_code == 410
            assert api.get(f"/v1/decompositions/{first}").json()["status"] == "expired"
            assert api.post("/v1/decompositions", json={"mesh_id": first_mesh, **request}).status_code == 410
            assert api.post("/v1/meshes", files={"file": ("c.ply", perturbed_cow(0))}).status_code == 201
            again = api.post("/v1/decompositions", json={"mesh_id": first_mesh, **request})
            assert again.status_code == 202 and again.json()["id"] == first
            assert wait_status(api, first, {"finished"}, 60)[0] == "finished"
            assert api.post(f"/v1/decompositions/{first}/filter", json=ALLPASS).status_code == 200
            assert "warnings" not in api.get("/readyz").json()
        print(f"\n{evicted} keys evicted from a 6 MB cache; bookkeeping whole, /readyz 200 throughout")
    finally:
        serve.stop()
