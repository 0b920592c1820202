"""/v1/batches in this process: checked whole before anything is queued, then one result per item."""

from __future__ import annotations

import numpy as np

import shapespectra as ss
from tests.conftest import DATA


def test_a_batch_filters_every_item(client, run_jobs, cow_id, cow):
    bob = ss.load_mesh(DATA / "bob.off")
    bob_id = client.post("/v1/meshes", files={"file": ("bob.off", (DATA / "bob.off").read_bytes())}).json()[
        "id"
    ]
    spec = {
        "mesh_ids": [cow_id, bob_id],
        "method": "m1",
        "params": {"steps": 5},
        "filter": {"gains": [0, 1, 2, 1]},
        "format": "ply",
    }
    response = client.post("/v1/batches", json=spec)
    assert response.status_code == 202, response.text
    batch = response.json()
    assert batch["status"] == "running" and response.headers["location"] == f"/v1/batches/{batch['id']}"
    run_jobs()
    batch = client.get(f"/v1/batches/{batch['id']}").json()
    assert batch["status"] == "finished" and batch["progress"] == 1.0
    for item, mesh in zip(batch["items"], (cow, bob), strict=True):
        result = client.get(item["result"])
        assert result.status_code == 200 and result.headers["content-type"] == "application/x-ply"
        expected = ss.decompose(mesh, method="m1", steps=5).filtered([0, 1, 2, 1]).vertices
        got = ss.load_mesh(result.content, format="ply")
        assert np.abs(got.vertices - expected).max() < 1e-5 * np.ptp(expected)
    assert client.get(f"/v1/batches/{batch['id']}/items/2/result").status_code == 404
    assert client.get("/v1/batches/nope").status_code == 404


def test_a_batch_is_refused_whole_before_anything_is_queued(client, cow_id, jobs):
    for spec, status, message in [
        ({"mesh_ids": [cow_id, "nope"], "method": "m3"}, 404, "no mesh with id 'nope'"),
        (
            {"mesh_ids": [cow_id], "method": "m1", "params": {"steps": 5}, "filter": {"gains": [1, 1]}},
            422,
            "needs exactly 4 values",
        ),
        (
            {"mesh_ids": [cow_id], "method": "m1", "params": {"steps": 3000}},
            422,
            "at most 2000 on this service",
        ),
        ({"mesh_ids": [cow_id], "method": "m9"}, 422, "method: must be one of"),
        ({"mesh_ids": [cow_id], "format": "fbx"}, 422, "format: must be one of glb, obj, ply, stl, json"),
        ({"mesh_ids": []}, 422, "mesh_ids"),
    ]:
        response = client.post("/v1/batches", json=spec)
        assert response.status_code == status, (spec, response.text)
        assert message in response.json()["detail"]
    assert jobs.queue.count == 0


def test_a_batch_over_the_quota_queues_nothing(settings, cow_id, jobs):
    from tests.service.conftest import client_for

    with client_for(settings, max_active_jobs_per_client=2) as client:
        bob_id = client.post(
            "/v1/meshes", files={"file": ("bob.off", (DATA / "bob.off").read_bytes())}
        ).json()["id"]

        def batch(steps: int, mesh_ids: list[str]):
            return client.post(
                "/v1/batches", json={"mesh_ids": mesh_ids, "method": "m1", "params": {"steps": steps}}
            )

        assert batch(5, [cow_id] * 3).status_code == 202  # three times one decomposition: one slot
        both = batch(6, [cow_id, bob_id])  # two more: one too many
        assert both.status_code == 429 and "queued or running" in both.json()["detail"]
        assert jobs.queue.count == 1  # neither of the two was queued
        assert batch(6, [bob_id]).status_code == 202  # the slot left
