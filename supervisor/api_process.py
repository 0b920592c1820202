"""``python -m supervisor.api_process --fd N``: one of the API processes of ``shapespectra serve
--api-processes N``, serving the listening socket it inherited as file descriptor ``N``.

Its settings come from the environment serve gives it (the Redis URLs of the embedded servers).
SIGTERM or SIGINT stop it gracefully (uvicorn's handlers). :func:`api_config` is uvicorn's
configuration of the API, here and in serve's own process (:mod:`supervisor.api`).
"""

from __future__ import annotations

import argparse
import socket

import uvicorn

from service.main import create_app
from service.protocol import protocol_with
from service.settings import ServiceSettings, get_service_settings


def api_config(settings: ServiceSettings, **where) -> uvicorn.Config:
    """uvicorn's configuration of the API with ``settings``; ``where`` is ``host=`` and ``port=``
    (ignored when the server is given sockets)."""
    return uvicorn.Config(
        create_app(settings),
        log_level="info",
        http=protocol_with(settings.request_header_timeout_seconds, settings.max_header_bytes),
        timeout_keep_alive=5,
        limit_concurrency=settings.limit_concurrency,
        **where,
    )


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m supervisor.api_process", description=__doc__)
    parser.add_argument("--fd", type=int, required=True, help="the inherited listening socket")
    args = parser.parse_args()
    listener = socket.socket(fileno=args.fd)
    uvicorn.Server(api_config(get_service_settings())).run(sockets=[listener])


if __name__ == "__main__":
    main()
