"""Access control and the limits that protect the workers."""

from __future__ import annotations

import httpx
import pytest

from service.main import create_app
from tests.conftest import COW
from tests.service.conftest import LiveServer, wait_finished

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def guarded(settings, workers):
    """The same Redis and workers, an API with keys and tight limits."""
    strict = settings.model_copy(
        update={
            "api_keys": ["s3cret-key", "other-key"],
            "max_steps": 700,
            "max_active_jobs_per_client": 1,
            "max_result_bytes": 2_000_000,
            "max_job_memory_bytes": 450 * 1024**2,
        }
    )
    with LiveServer(create_app(strict)) as url:
        yield url


def test_keys_are_required_on_v1_only(guarded):
    with httpx.Client(base_url=guarded, timeout=30) as anonymous:
        for method, path in (
            ("GET", "/v1/methods"),
            ("POST", "/v1/meshes"),
            ("GET", "/v1/meshes/abc"),
            ("POST", "/v1/decompositions"),
            ("GET", "/v1/batches/x"),
        ):
            response = anonymous.request(method, path)
            assert response.status_code == 401, (path, response.text)
            assert response.headers["www-authenticate"] == "Bearer"
            assert "Authorization: Bearer" in response.json()["detail"]
        wrong = anonymous.get("/v1/methods", headers={"Authorization": "Bearer nope"})
        assert wrong.status_code == 401 and "not valid" in wrong.json()["detail"]
        assert anonymous.get("/healthz").status_code == 200
        assert anonymous.get("/readyz").status_code == 200
        assert anonymous.get("/").status_code == 200  # the page itself; it asks for the key
    with httpx.Client(base_url=guarded, timeout=30, headers={"Authorization": "Bearer s3cret-key"}) as client:
        assert client.get("/v1/methods").status_code == 200


def test_limits_and_quota(guarded):
    headers = {"Authorization": "Bearer s3cret-key"}
    with httpx.Client(base_url=guarded, timeout=60, headers=headers) as client:
        mesh_id = client.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]

        def submit(params, method="naive"):
            return client.post(
                "/v1/decompositions", json={"mesh_id": mesh_id, "method": method, "params": params}
            )

        too_many = submit({"steps": 701})
        assert too_many.status_code == 422 and "at most 700 on this service" in too_many.json()["detail"]
        too_big = submit({"steps": 61, "bands": 60}, method="m1")  # 62 x 2903 x 3 float32 > 2 MB
        assert too_big.status_code == 422 and "ask for fewer bands" in too_big.json()["detail"]
        # lb with k = 1000: 400 MiB + 2903 x (9000 + 16 x 1000 + 8 x 3 x 16) bytes = 470 MiB > 450 MiB
        too_hungry = submit({"k": 1000}, method="lb")
        assert too_hungry.status_code == 422, too_hungry.text
        assert "GB of worker memory" in too_hungry.json()["detail"]
        assert "smaller k" in too_hungry.json()["detail"]

        first = submit({"steps": 650, "bands": 4})
        assert first.status_code == 202
        second = submit({"steps": 640, "bands": 4})
        assert second.status_code == 429 and second.headers["retry-after"] == "10"
        assert "queued or running" in second.json()["detail"]
        # another key has its own quota, and asking again for the same job is no new job
        other = client.post(
            "/v1/decompositions",
            headers={"Authorization": "Bearer other-key"},
            json={"mesh_id": mesh_id, "method": "naive", "params": {"steps": 650, "bands": 4}},
        )
        assert other.status_code == 202 and other.json()["id"] == first.json()["id"]
        assert wait_finished(client, first.json()["id"], timeout=180)[0]["status"] == "finished"
        assert submit({"steps": 640, "bands": 4}).status_code in (200, 202)


def test_cors_is_off_by_default_and_configurable(settings, workers, base_url):
    preflight = {"Origin": "http://viewer.test", "Access-Control-Request-Method": "POST"}
    off = httpx.options(f"{base_url}/v1/meshes", headers=preflight)
    assert "access-control-allow-origin" not in off.headers
    open_app = create_app(settings.model_copy(update={"cors_origins": ["http://viewer.test"]}))
    with LiveServer(open_app) as url:
        on = httpx.options(f"{url}/v1/meshes", headers=preflight)
        assert on.status_code == 200 and on.headers["access-control-allow-origin"] == "http://viewer.test"
        other = httpx.options(f"{url}/v1/meshes", headers={**preflight, "Origin": "http://elsewhere.test"})
        assert "access-control-allow-origin" not in other.headers
