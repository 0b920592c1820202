"""``python -m worker``: one rq worker on the configured queue (JSON serializer, no pickle).

It rides out Redis outages and restarts its work loop by itself (:mod:`worker.resilient`).
"""

from __future__ import annotations

import os

# Before NumPy loads: OpenBLAS without its thread pool. rq forks a work horse per job, and a pool
# the parent had is rebuilt in each horse at its first BLAS call (a job's overhead:
# bench/README.md, "Jobs"). The flows run OpenBLAS on one thread anyway; the sparse
# factorisations are MKL's, which keeps its threads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import logging  # noqa: E402

from store import get_settings  # noqa: E402

from .resilient import run  # noqa: E402


def check(settings) -> int:
    """0 if Redis answers and a worker of this host listens on the queue, else 1 (with why)."""
    import socket

    import redis
    from rq import Worker

    from store import redis_client

    try:
        connection = redis_client(settings.redis_url, socket_timeout=5, socket_connect_timeout=5)
        ours = [
            w
            for w in Worker.all(connection=connection)
            if w.hostname == socket.gethostname() and settings.queue_name in w.queue_names()
        ]
    except redis.RedisError as exc:
        print(f"python -m worker --check: Redis is unreachable: {exc}")
        return 1
    if not ours:
        print(
            f"python -m worker --check: no worker of {socket.gethostname()} listens on {settings.queue_name!r}"
        )
        return 1
    return 0


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m worker", description=__doc__)
    parser.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    parser.add_argument("--name", help="worker name (default: rq's)")
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 0 if Redis answers and a worker of this host listens (a healthcheck)",
    )
    args = parser.parse_args()
    settings = get_settings()
    if not settings.redis_url:
        raise SystemExit("python -m worker: set REDIS_URL (for example redis://127.0.0.1:6379/0)")
    if args.check:
        raise SystemExit(check(settings))
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    run(settings, args.name, args.burst)


if __name__ == "__main__":
    main()
