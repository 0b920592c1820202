"""Method plug-ins: a method from another installed package (tests/plugin, entry point group
``shapespectra.methods``) is in the library, a real ``python -m worker`` decomposes with it, and an
API process lists, validates and re-filters it. The package is installed by pip into this test's
own folder, put on the processes' path: the project's environment is never changed."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
import redis

import shapespectra as ss
from tests.conftest import COW, cleanup, own_settings
from tests.service.conftest import child, free_port, stop_worker, worker_env

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = ROOT / "tests" / "plugin"


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The plug-in package, installed by pip into a folder of this test's own."""
    target = tmp_path_factory.mktemp("plugin-site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index"]
        + ["--target", str(target), str(PLUGIN)],
        check=True,
        capture_output=True,
    )
    assert any(target.glob("shapespectra_plugin_toy-*.dist-info/entry_points.txt"))
    return target


def with_plugin(env: dict, site: Path) -> dict:
    return {**env, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT), env.get("PYTHONPATH", "")])}


def test_the_library_loads_an_installed_plugin_and_not_an_absent_one(installed):
    # asked for by name first: a name the registry does not hold loads the plug-ins
    code = "import shapespectra as ss; print('plugtoy' in ss.METHODS, list(ss.METHODS), ss.methods.PLUGINS)"
    seen = subprocess.run(
        [sys.executable, "-c", code],
        env=with_plugin(dict(os.environ), installed),
        capture_output=True,
        text=True,
    )
    assert seen.stdout.strip() == "True ['m3', 'm1', 'm2', 'naive', 'lb', 'ntv', 'plugtoy'] ['plugtoy']", (
        seen.stderr
    )
    assert "plugtoy" not in ss.METHODS  # this process has no such package on its path


def test_a_broken_plugin_is_skipped_with_a_warning(tmp_path):
    info = tmp_path / "broken_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[shapespectra.methods]\nbroken = no_such_module:Method\n")
    seen = subprocess.run(
        [sys.executable, "-c", "import shapespectra as ss; print(len(ss.METHODS))"],
        env=with_plugin(dict(os.environ), tmp_path),
        capture_output=True,
        text=True,
    )
    assert seen.returncode == 0 and seen.stdout.strip() == "6"
    assert "plug-in 'broken' (no_such_module:Method) was not loaded: ModuleNotFoundError" in seen.stderr


def test_a_real_worker_and_api_process_run_the_plugin(installed, redis_url, cow):
    settings = own_settings(redis_url)
    env = with_plugin(worker_env(settings), installed)
    port = free_port()
    worker = child(
        [sys.executable, "-m", "worker", "--name", f"{settings.queue_name}-plugin"], cwd=ROOT, env=env
    )
    api = child(
        [sys.executable, "-m", "uvicorn", "service.asgi:app", "--host", "127.0.0.1", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as client:
            deadline = time.time() + 60
            while True:
                try:
                    if client.get("/v1/methods").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                assert time.time() < deadline, "the API process did not start"
                time.sleep(0.2)
            listed = client.get("/v1/methods").json()
            assert list(listed)[-1] == "plugtoy" and listed["plugtoy"]["form"] == ["steps", "stiffness"]
            mesh_id = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
            bad = client.post(
                "/v1/decompositions",
                json={"mesh_id": mesh_id, "method": "plugtoy", "params": {"stiffness": 11}},
            )
            assert bad.status_code == 422 and bad.json()["detail"].startswith("stiffness:")
            params = {"steps": 5, "stiffness": 2.0}
            dec = client.post(
                "/v1/decompositions", json={"mesh_id": mesh_id, "method": "plugtoy", "params": params}
            ).json()
            deadline = time.time() + 90
            while dec["status"] in ("queued", "running"):
                assert time.time() < deadline, "the worker did not finish the plug-in's decomposition"
                time.sleep(0.2)
                dec = client.get(f"/v1/decompositions/{dec['id']}").json()
            assert dec["status"] == "finished", dec
            gains = [0.0, 1.0, 2.0, 1.0]
            out = client.post(
                f"/v1/decompositions/{dec['id']}/filter?format=json", json={"gains": gains, "untangle": False}
            )
            V = np.asarray(out.json()["vertices"])
            size = np.ptp(cow.vertices)
            assert np.abs(V - cow.vertices).max() > 1e-3 * size  # it filtered
            allpass = client.post(
                f"/v1/decompositions/{dec['id']}/filter?format=json", json={"gains": [1] * 4}
            )
            assert np.abs(np.asarray(allpass.json()["vertices"]) - cow.vertices).max() < 1e-5 * size
    finally:
        api.terminate()
        api.wait(timeout=10)
        stop_worker(worker)
        cleanup(redis.Redis.from_url(redis_url), settings)
