"""The deployment files: every command names a real entry point; the OpenAPI document is current."""

from __future__ import annotations

import importlib
import json
import shutil
from pathlib import Path

import yaml

from service.openapi import DEFAULT_PATH, openapi_document

ROOT = Path(__file__).resolve().parents[2]


def check_command(command: list[str]) -> None:
    program, *args = command
    if program == "uvicorn":
        module, attribute = args[0].split(":")
        assert hasattr(importlib.import_module(module), attribute), args[0]
    elif program == "python":
        assert args[0] == "-m", command
        spec = importlib.util.find_spec(f"{args[1]}.__main__") or importlib.util.find_spec(args[1])
        assert spec is not None, f"no module {args[1]}"
    elif program == "redis-server":
        assert "--maxmemory-policy" in args and "--appendonly" in args
    else:
        assert shutil.which(program) or program in ("shapespectra",), f"unknown program {program}"


def test_compose_services_run_real_entry_points():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert set(services) == {"redis", "api", "worker"}
    for name, service in services.items():
        check_command(service["command"])
        if name != "redis":
            assert service["environment"]["REDIS_URL"].startswith("redis://redis:")
    assert "allkeys-lru" in services["redis"]["command"]


def test_dockerfile_default_command_is_the_api():
    text = (ROOT / "Dockerfile").read_text()
    cmd = next(line for line in text.splitlines() if line.startswith("CMD"))
    check_command(json.loads(cmd[3:].strip()))
    for package in ("shapespectra", "store", "service", "worker"):
        assert f"COPY {package} ./{package}" in text
    assert 'RUN pip install ".[service]"' in text


def test_openapi_document_is_current():
    assert DEFAULT_PATH.read_text() == openapi_document(), (
        "openapi/openapi.json is out of date: run `python -m service.openapi`"
    )
    spec = json.loads(DEFAULT_PATH.read_text())
    filter_200 = spec["paths"]["/v1/decompositions/{dec_id}/filter"]["post"]["responses"]["200"]["content"]
    assert filter_200["model/gltf-binary"]["schema"] == {"format": "binary", "type": "string"}
