"""The deployment files: every command names a real entry point; the OpenAPI document is current."""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
from pathlib import Path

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
            assert service["image"] == "${IMAGE:-shapespectra:latest}"
            password = "${REDIS_PASSWORD:?set REDIS_PASSWORD"
            assert service["environment"]["REDIS_URL"].startswith(f"${{REDIS_SCHEME:-redis}}://:{password}")
            assert service["environment"]["REDIS_URL"].endswith("}@redis-queue:6379/0")
            assert service["environment"]["CACHE_REDIS_URL"].endswith("}@redis-cache:6379/0")
        else:
            assert service["image"] == "${REDIS_IMAGE:-redis:7}"
            assert service["environment"]["REDISCLI_AUTH"].startswith("${REDIS_PASSWORD:?")
    # the Redis servers' own command line follows the shell that writes their password's config
    queue, cache = services["redis-queue"]["command"][4:], services["redis-cache"]["command"][4:]
    for name in ("redis-queue", "redis-cache"):
        shell = services[name]["command"]
        assert shell[:2] == ["sh", "-c"] and "requirepass" in shell[2] and "exec redis-server" in shell[2]
    assert queue[queue.index("--maxmemory-policy") + 1] == "noeviction"
    assert cache[cache.index("--maxmemory-policy") + 1] == "allkeys-lru" and "--maxmemory" in cache
    api = services["api"]["command"]
    assert api[api.index("--http") + 1] == "service.protocol:HttpProtocol" and "--workers" not in api
    check_command(services["worker"]["healthcheck"]["test"][1:])


def test_dockerfile_default_command_is_the_api():
    text = (ROOT / "Dockerfile").read_text()
    cmd = next(line for line in text.splitlines() if line.startswith("CMD"))
    check_command(json.loads(cmd[3:].strip()))
    for package in ("shapespectra", "store", "service", "worker", "supervisor"):
        assert f"COPY {package} ./{package}" in text
    assert "ARG BASE=python:3.11-slim" in text and "FROM ${BASE}" in text
    assert "--only-binary :all:" in text and "ARG EXTRAS=service" in text
    # the extras' dependencies from pyproject.toml in a layer before the code, then the code alone
    assert "deploy/requirements.py" in text and "wheel --no-deps --only-binary :all: -w /wheel ." in text
    assert "-c /tmp/requirements.lock" in text  # the lock's versions
    assert text.index("-r /tmp/requirements.txt") < text.index("COPY shapespectra ./shapespectra")
    assert "USER 10001" in text and "/healthz" in text.split("HEALTHCHECK", 1)[1]
    assert "--mount=type=secret,id=ca" in text and "COPY --from=dependencies /opt/venv /opt/venv" in text
    # the dependencies' venv copied before the project's wheel: a change of the code leaves it cached
    assert text.index("COPY --from=dependencies /opt/venv") < text.index("COPY --from=wheel /wheel")


def test_an_image_is_kept_only_when_everything_its_build_reads_is_the_same(tmp_path):
    """deploy/build-image.sh keeps an image whose label is the digest of its inputs: the digest
    changes with every file a COPY line takes (content and mode), the Containerfile and the build
    arguments, and not with the bytecode the build context leaves out."""
    for name in ("Dockerfile", ".dockerignore", "pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, tmp_path / name)
    for package in ("deploy", "shapespectra", "store", "service", "worker", "supervisor"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))

    def digest(target: str = "app", **env: str) -> str:
        done = subprocess.run(
            ["bash", "deploy/build-image.sh", target, "--digest"],
            cwd=tmp_path,
            env={**os.environ, "ENGINE": "true", **env},  # an engine that knows every image, by its name
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    first = digest()
    assert len(first) == 64 and digest() == first
    (tmp_path / "store" / "__pycache__").mkdir()
    (tmp_path / "store" / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"bytecode")
    assert digest() == first  # left out of the context as of the digest
    seen = {first}
    changes = [
        lambda: (tmp_path / "worker" / "__init__.py").write_text("# another worker\n"),
        lambda: (tmp_path / "store" / "new_module.py").write_text(""),
        lambda: (tmp_path / "deploy" / "requirements.lock").chmod(0o755),
        lambda: (tmp_path / "Dockerfile").write_text((tmp_path / "Dockerfile").read_text() + "# more\n"),
    ]
    for change in changes:
        change()
        seen.add(digest())
    seen.add(digest(EXTRAS="service"))
    seen.add(digest(BASE="python:3.11-slim"))
    assert len(seen) == 1 + len(changes) + 2
    # the Redis image copies nothing from its context: its digest is of the Containerfile alone
    redis = digest("redis")
    assert len(redis) == 64 and redis not in seen


def test_openapi_document_is_current():
    assert DEFAULT_PATH.read_text() == openapi_document(), (
        "openapi/openapi.json is out of date: run `python -m service.openapi`"
    )
    spec = json.loads(DEFAULT_PATH.read_text())
    filter_200 = spec["paths"]["/v1/decompositions/{dec_id}/filter"]["post"]["responses"]["200"]["content"]
    assert filter_200["model/gltf-binary"]["schema"] == {"format": "binary", "type": "string"}


def test_the_image_lock_pins_every_requirement_within_its_range():
    """deploy/requirements.lock holds one version of each distribution the image installs: every
    requirement of the core and of the image's extras (service, meshopt) is pinned, inside the
    range pyproject.toml asks for (a requirement added or raised without `deploy/lock.sh` fails)."""
    import runpy

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    requirements = runpy.run_path(str(ROOT / "deploy" / "requirements.py"))["requirements"]
    lines = (ROOT / "deploy" / "requirements.lock").read_text().splitlines()
    pins = {}
    for line in lines:
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[canonicalize_name(name)] = version
    assert len(pins) == sum(1 for line in lines if line and not line.startswith("#")), "a name pinned twice"
    wanted = [Requirement(r) for r in requirements(ROOT / "pyproject.toml", ["service", "meshopt"])]
    assert {"matplotlib", "pypardiso"} <= {canonicalize_name(r.name) for r in wanted}  # through [fast,plot]
    for requirement in wanted:
        if requirement.marker is not None and not requirement.marker.evaluate():
            continue
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{requirement.name} is not in deploy/requirements.lock: run deploy/lock.sh"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"{requirement.name}=={pins[name]} is outside {requirement.specifier}: run deploy/lock.sh"
        )
