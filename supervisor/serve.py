"""``shapespectra serve``: the API, N workers and (without REDIS_URL) two embedded Redis servers,
in one command, supervised.

* Without ``REDIS_URL``, two ``redis-server`` processes (:mod:`supervisor.embedded_redis`) keep
  their files in ``DATA_DIR`` (owner-only, with a warning when the folder itself is open to
  others; serve runs with the umask 077): ``queue`` (the queue and the bookkeeping; never evicts) and
  ``cache`` (meshes and bands; ``REDIS_MAXMEMORY`` with ``allkeys-lru``), both append-only with
  automatic rewrites, on unix sockets. A Redis already serving that folder (another ``serve``,
  say) is refused unless ``--adopt-redis``.
* Every child is started by the main thread in a process group of its own and dies with this
  process (``PR_SET_PDEATHSIG``): a SIGKILL of ``serve`` leaves nothing running. SIGINT or
  SIGTERM stop the API, then the workers (rq's warm shutdown), then Redis.
* A child that exits is started again (0.5 s, doubling to 10 s while it keeps failing), with a
  log line (:mod:`supervisor.children`); a worker's job is released at once (retried by rq's
  rule) instead of after rq's 60 s of grace.
* The API runs in a thread (uvicorn); the main thread supervises. With ``--api-processes N``
  (N > 1) it runs in N supervised processes instead (:mod:`supervisor.api`,
  :mod:`supervisor.api_process`) that accept on one listening socket bound here. They share the
  band cache through the cache Redis; each keeps its own in-memory re-filter cache
  (``REFILTER_CACHE_BYTES`` each) and its own upload readers, and their metrics are summed
  (``PROMETHEUS_MULTIPROC_DIR`` under ``DATA_DIR``).
"""

from __future__ import annotations

import logging
import os
import socket
import sys
from pathlib import Path

from store import Jobs, Store, redis_client
from store.processes import alive

from .api import serve_api_in_a_thread, serve_api_in_processes
from .children import Child, Supervisor
from .embedded_redis import AdoptionRefused, embedded_redis, private_data_dir, wait_for_redis
from .settings import SupervisorSettings

log = logging.getLogger("shapespectra.serve")


def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    workers: int | None = None,
    adopt_redis: bool = False,
    api_processes: int | None = None,
) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    settings = SupervisorSettings()
    supervisor = Supervisor()
    redis_children: list[Child] = []
    data_dir = Path(settings.data_dir).resolve()  # Redis changes to its --dir before it binds the socket
    embedded = not settings.redis_url
    # every file serve and its children write (the Redis servers' AOF and logs, the metrics) is
    # its owner's alone: they hold every tenant's meshes
    os.umask(0o077)
    api_processes = settings.api_processes if api_processes is None else api_processes
    try:
        if embedded or api_processes > 1:  # (the only users of DATA_DIR)
            for warning in private_data_dir(data_dir):
                log.warning("serve: %s", warning)
        if embedded:
            queue_child, queue_url = embedded_redis(
                data_dir, "queue", {"maxmemory-policy": "noeviction"}, adopt_redis
            )
            cache_child, cache_url = embedded_redis(
                data_dir,
                "cache",
                {
                    "maxmemory": str(settings.redis_maxmemory),
                    "maxmemory-policy": "allkeys-lru",
                    "maxmemory-samples": "10",  # closer to true LRU than the default 5
                },
                adopt_redis,
            )
            for child, url in ((queue_child, queue_url), (cache_child, cache_url)):
                if child is not None:
                    redis_children.append(supervisor.start(child))
                wait_for_redis(url, child)
            settings = settings.model_copy(update={"redis_url": queue_url, "cache_redis_url": cache_url})
            largest = settings.redis_maxmemory // 8  # a result must fit the cache beside many others
            if settings.max_result_bytes > largest:
                log.warning(
                    "serve: MAX_RESULT_BYTES lowered to %d, an eighth of the cache's REDIS_MAXMEMORY", largest
                )
                settings = settings.model_copy(update={"max_result_bytes": largest})
    except (AdoptionRefused, RuntimeError) as exc:
        supervisor.stop(redis_children, 10)
        print(f"shapespectra serve: {exc}", file=sys.stderr)
        return 2

    count = settings.worker_count if workers is None else workers
    env = dict(os.environ, REDIS_URL=settings.redis_url, QUEUE_NAME=settings.queue_name)
    if settings.cache_redis_url:
        env["CACHE_REDIS_URL"] = settings.cache_redis_url
    connection = redis_client(settings.redis_url, socket_timeout=5)
    jobs = Jobs(connection, Store.from_settings(connection, settings), settings)

    def release(child: Child, pid: int) -> None:
        released = jobs.release_dead_worker(pid, socket.gethostname())
        if released:
            log.warning("serve: released the job(s) of %s: %s", child.name, ", ".join(released))

    # workers of this machine that died without unregistering (a serve killed before this one)
    for stale in jobs.workers():
        if stale.hostname == socket.gethostname() and stale.pid and not alive(stale.pid):
            released = jobs.release_dead_worker(stale.pid)
            log.warning(
                "serve: %s (pid %d) is dead; released its job(s): %s",
                stale.name,
                stale.pid,
                released or "none",
            )

    worker_children = [
        supervisor.start(
            Child(
                f"worker {i}",
                [sys.executable, "-m", "worker", "--name", f"{settings.queue_name}-serve-{os.getpid()}-{i}"],
                env,
                release,
            )
        )
        for i in range(count)
    ]

    try:
        if api_processes > 1:
            started = serve_api_in_processes(supervisor, settings, env, host, port, api_processes, data_dir)
        else:
            started = serve_api_in_a_thread(supervisor, settings, host, port)
    except OSError as exc:
        print(f"shapespectra serve: cannot listen on {host}:{port}: {exc}", file=sys.stderr)
        supervisor.stop(worker_children, 30)
        supervisor.stop(redis_children, 30)
        return 1
    if started:
        where = f"embedded Redis in {data_dir}" if embedded else settings.redis_url
        apis = f", {api_processes} API processes" if api_processes > 1 else ""
        print(
            f"ShapeSpectra API on http://{host}:{port}/ ({count} worker(s){apis}, {where}); Ctrl-C stops it",
            flush=True,
        )
    started.wait_for_stop()
    supervisor.stop(worker_children, 30)
    supervisor.stop(redis_children, 30)
    return 0 if started else 1
