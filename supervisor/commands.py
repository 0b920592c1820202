"""The supervisor's command of the ``shapespectra`` command line: ``serve``.

It reaches the command line through the ``shapespectra.commands`` entry point (pyproject.toml),
so the library never imports the supervisor. This module needs only the library and
:mod:`service.commands`: without the service extra ``serve`` is still listed, and says in one
line what to install.
"""

from __future__ import annotations

import argparse

from service.commands import require_service_extra


def run_serve(args: argparse.Namespace) -> int:
    require_service_extra("serve")
    from .serve import serve

    return serve(args.host, args.port, args.workers, args.adopt_redis, args.api_processes)


def add_serve(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve", help="run the HTTP service, its workers and (without REDIS_URL) an embedded Redis"
    )
    p.add_argument("--host", default="127.0.0.1", help="default 127.0.0.1")
    p.add_argument("--port", type=int, default=8000, help="default 8000")
    p.add_argument("--workers", type=int, help="worker processes (default: WORKER_COUNT, 1)")
    p.add_argument(
        "--api-processes",
        type=int,
        help="API processes sharing the port (default: API_PROCESSES, 1: the API runs in this process)",
    )
    p.add_argument(
        "--adopt-redis",
        action="store_true",
        help="use an embedded Redis already serving DATA_DIR (default: refuse, it is another serve's)",
    )
    p.set_defaults(run=run_serve)
