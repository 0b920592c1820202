"""``python -m worker``: one rq worker on the configured queue (JSON serializer, no pickle).

It rides out Redis outages and restarts its work loop by itself (:mod:`worker.resilient`).
"""

from __future__ import annotations

import argparse
import logging

from store import get_settings

from .resilient import run


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m worker", description=__doc__)
    parser.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    parser.add_argument("--name", help="worker name (default: rq's)")
    args = parser.parse_args()
    settings = get_settings()
    if not settings.redis_url:
        raise SystemExit("python -m worker: set REDIS_URL (for example redis://127.0.0.1:6379/0)")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    run(settings, args.name, args.burst)


if __name__ == "__main__":
    main()
