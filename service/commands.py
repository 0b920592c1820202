"""The service's command of the ``shapespectra`` command line, ``batch`` (its HTTP client), and
:func:`require_service_extra`, the check every command of the server stack makes first (``serve``
too).

It reaches the command line through the ``shapespectra.commands`` entry point (pyproject.toml),
so the library never imports the service. This module needs only the library: without the
service extra the command is still listed, and says in one line what to install.
"""

from __future__ import annotations

import argparse
import importlib

from shapespectra.cli import add_filter_flags, add_param_flags, filter_spec, method_params
from shapespectra.errors import MissingExtra

SERVICE_EXTRA = "pip install 'shapespectra[service]'"
SERVICE_MODULES = ("fastapi", "uvicorn", "pydantic_settings", "python_multipart", "redis", "rq", "httpx")
"""What the service extra installs that the commands import."""


def require_service_extra(command: str) -> None:
    missing = []
    for module in SERVICE_MODULES:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise MissingExtra(
            f"`shapespectra {command}` needs the service extra ({', '.join(missing)} missing): {SERVICE_EXTRA}"
        )


def run_batch(args: argparse.Namespace) -> int:
    require_service_extra("batch")
    from .batch_client import run_batch

    written = run_batch(
        args.server,
        args.meshes,
        args.method,
        method_params(args),
        {**filter_spec(args), "untangle": not args.no_untangle},
        args.out,
        args.format,
    )
    for path in written:
        print(path)
    return 0 if len(written) == len(args.meshes) else 1


def add_batch(sub: argparse._SubParsersAction) -> None:
    from shapespectra import EXPORT_FORMATS

    p = sub.add_parser(
        "batch", help="upload meshes to a service, decompose and filter them all, save the results"
    )
    p.add_argument("meshes", nargs="+", metavar="MESH")
    p.add_argument("--server", required=True, help="the service's URL, e.g. http://127.0.0.1:8000")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--format", choices=list(EXPORT_FORMATS), default="glb", help="default glb")
    add_param_flags(p)
    add_filter_flags(p)
    p.set_defaults(run=run_batch)
