"""A scene of several meshes: decomposed as one shape (the default) or each mesh on its own."""

from __future__ import annotations

import numpy as np

import shapespectra as ss
from tests.samples import scene_glb, textured_glb

GLB = {"content-type": "model/gltf-binary"}


def test_each_mesh_of_a_scene_is_filtered_on_its_own(client, run_jobs):
    source = scene_glb()
    mesh = client.post("/v1/meshes?format=glb", content=source, headers=GLB).json()
    assert mesh["scene_meshes"] == 2 and mesh["components"] == 2
    params = {"steps": 8, "bands": 4}
    posted = {}
    for parts in ("together", "each"):
        response = client.post(
            "/v1/decompositions",
            json={"mesh_id": mesh["id"], "method": "m3", "params": params, "parts": parts},
        )
        assert response.status_code == 202, response.text
        assert response.json()["parts"] == parts
        posted[parts] = response.json()["id"]
    assert posted["together"] != posted["each"]
    run_jobs()
    gains = [0.0, 2.0, 1.5, 0.5]
    answers = {}
    for parts, dec_id in posted.items():
        body = client.get(f"/v1/decompositions/{dec_id}").json()
        assert body["status"] == "finished", body
        filtered = client.post(
            f"/v1/decompositions/{dec_id}/filter?format=json&asset=false", json={"gains": gains}
        )
        answers[parts] = np.asarray(filtered.json()["vertices"])
    # each mesh on its own is each mesh decomposed alone; together, the small one filters otherwise
    cleaned = ss.load_mesh(source, format="glb")
    labels = ss.part_labels(cleaned.faces, len(cleaned.vertices))
    sizes = [np.ptp(cleaned.vertices[labels == part], axis=0).max() for part in (0, 1)]
    small = int(np.argmin(sizes))
    assert max(sizes) > 5 * min(sizes)
    for part in (0, 1):
        rows = labels == part
        remap = np.cumsum(rows) - 1
        alone = ss.Mesh(cleaned.vertices[rows], remap[cleaned.faces[rows[cleaned.faces[:, 0]]]])
        want = ss.decompose(alone, method="m3", **params).filtered(gains).vertices
        size = np.ptp(alone.vertices, axis=0).max()
        assert np.abs(answers["each"][rows] - want).max() < 1e-5 * size  # float32 bands
        if part == small:
            assert np.abs(answers["together"][rows] - want).max() > 1e-2 * size


def test_each_is_together_for_one_mesh_and_not_for_lb(client):
    mesh = client.post("/v1/meshes?format=glb", content=textured_glb(), headers=GLB).json()
    assert mesh["scene_meshes"] == 1
    ids = []
    for parts in ("together", "each"):
        response = client.post(
            "/v1/decompositions",
            json={"mesh_id": mesh["id"], "method": "m1", "params": {"steps": 4}, "parts": parts},
        )
        assert response.status_code in (200, 202) and response.json()["parts"] == "together"
        ids.append(response.json()["id"])
    assert ids[0] == ids[1]  # one mesh: the same decomposition, computed once
    scene = client.post("/v1/meshes?format=glb", content=scene_glb(), headers=GLB).json()
    refused = client.post(
        "/v1/decompositions", json={"mesh_id": scene["id"], "method": "lb", "parts": "each"}
    )
    assert refused.status_code == 422 and "eigenvalue ranges" in refused.text
    unknown = client.post(
        "/v1/decompositions", json={"mesh_id": scene["id"], "method": "m1", "parts": "every"}
    )
    assert unknown.status_code == 422


def test_a_batch_takes_parts_too(client, run_jobs):
    scene = client.post("/v1/meshes?format=glb", content=scene_glb(), headers=GLB).json()
    spec = {
        "mesh_ids": [scene["id"]],
        "method": "m1",
        "params": {"steps": 5},
        "parts": "each",
        "format": "json",
    }
    batch = client.post("/v1/batches", json=spec)
    assert batch.status_code == 202, batch.text
    run_jobs()
    item = client.get(f"/v1/batches/{batch.json()['id']}").json()["items"][0]
    assert client.get(f"/v1/decompositions/{item['decomposition_id']}").json()["parts"] == "each"
    direct = client.post(
        "/v1/decompositions",
        json={"mesh_id": scene["id"], "method": "m1", "params": {"steps": 5}, "parts": "each"},
    )
    assert direct.status_code == 200 and direct.json()["id"] == item["decomposition_id"]  # the same, cached
