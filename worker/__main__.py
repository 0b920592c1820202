"""``python -m worker``: one rq worker on the configured queue (JSON serializer, no pickle)."""

from __future__ import annotations

import argparse

import redis
from rq import Worker
from rq.serializers import JSONSerializer

from store import get_settings


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m worker", description=__doc__)
    parser.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    parser.add_argument("--name", help="worker name (default: rq's)")
    args = parser.parse_args()
    settings = get_settings()
    if not settings.redis_url:
        raise SystemExit("python -m worker: set REDIS_URL (for example redis://127.0.0.1:6379/0)")
    connection = redis.Redis.from_url(settings.redis_url)
    worker = Worker(
        [settings.queue_name],
        connection=connection,
        serializer=JSONSerializer,
        name=args.name,
        job_monitoring_interval=settings.job_heartbeat_seconds,
        maintenance_interval=settings.maintenance_seconds,
        # an idle worker wakes from its blocking dequeue this often, so maintenance (requeueing
        # the jobs of dead workers) runs on time
        worker_ttl=max(30, 2 * settings.maintenance_seconds),
    )
    worker.work(burst=args.burst, with_scheduler=True)


if __name__ == "__main__":
    main()
