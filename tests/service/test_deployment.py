"""The deployment files: every command names a real entry point; the OpenAPI document is current."""

from __future__ import annotations

import importlib
import json
import shutil
from pathlib import Path

import pytest
import yaml

from service.openapi import DEFAULT_PATH, openapi_document

ROOT = Path(__file__).resolve().parents[2]


def check_command(command: list[str]) -> None:
    program, *args = command
    if program == "uvicorn":
        for target in [args[0]] + [args[i + 1] for i, arg in enumerate(args) if arg == "--http"]:
            module, attribute = target.split(":")
            assert hasattr(importlib.import_module(module), attribute), target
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
    assert set(services) == {"redis-queue", "redis-cache", "api", "worker"}
    for name, service in services.items():
        check_command(service["command"])
        assert service["restart"] == "unless-stopped" and service["healthcheck"]["test"][0] == "CMD"
        if not name.startswith("redis"):
            assert service["image"] == "shapespectra:latest"
            assert service["environment"]["REDIS_URL"] == "redis://redis-queue:6379/0"
            assert service["environment"]["CACHE_REDIS_URL"] == "redis://redis-cache:6379/0"
    queue, cache = services["redis-queue"]["command"], services["redis-cache"]["command"]
    assert queue[queue.index("--maxmemory-policy") + 1] == "noeviction"
    assert cache[cache.index("--maxmemory-policy") + 1] == "allkeys-lru" and "--maxmemory" in cache
    api = services["api"]["command"]
    assert api[api.index("--http") + 1] == "service.protocol:HttpProtocol" and "--workers" not in api
    check_command(services["worker"]["healthcheck"]["test"][1:])


def test_the_image_builds_where_docker_runs():
    import subprocess

    docker = shutil.which("docker")
    if docker is None or subprocess.run([docker, "info"], capture_output=True).returncode != 0:
        pytest.skip("no Docker daemon on this machine: the image is not built here")
    result = subprocess.run(
        [docker, "build", "-q", "-t", "shapespectra:test", str(ROOT)], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr[-3000:]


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
