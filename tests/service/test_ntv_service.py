"""``ntv`` through the service: listed, decomposed by an rq worker, stored on faces, re-filtered by
its own reconstruction (built once per decomposition in the re-filter cache), its bands refused to
a client that would recombine them."""

from __future__ import annotations

import numpy as np

import shapespectra as ss
from tests.service.conftest import decomposed

PARAMS = {"components": 4, "iterations": 30}


def test_listed_with_its_own_parameters(client):
    entry = client.get("/v1/methods").json()["ntv"]
    assert entry["form"] == list(ss.METHODS["ntv"].form) and entry["parts"] == ["together"]
    assert (entry["bands_on"], entry["recombine"]) == ("faces", "service")
    m1 = client.get("/v1/methods").json()["m1"]
    assert (m1["bands_on"], m1["recombine"]) == ("vertices", "client")
    assert {"alpha", "components", "shrink", "schedule", "iterations", "tol", "screening"} <= set(
        entry["params"]
    )


def test_decomposed_by_a_worker_and_re_filtered_by_the_service(client, run_jobs, cow_id, cow):
    body = decomposed(client, run_jobs, cow_id, "ntv", **PARAMS)
    assert body["layout"]["recombine"] == "service" and len(body["bands"]) == 5  # and the remainder
    assert body["layout"]["vertices"] == len(cow.vertices) and body["layout"]["faces"] == len(cow.faces)
    url = f"/v1/decompositions/{body['id']}"
    size = np.ptp(cow.vertices, axis=0).max()

    allpass = client.post(f"{url}/filter?format=json", json={"gains": [1, 1, 1, 1, 1], "untangle": False})
    assert allpass.status_code == 200, allpass.text
    # float32 bands and input: all-pass is the input to float32's precision, not to 1e-12
    assert np.abs(np.asarray(allpass.json()["vertices"]) - cow.vertices).max() < 1e-5 * size

    gains = [0.0, 2.0, 1.0, 0.5, 1.5]
    out = client.post(f"{url}/filter?format=json", json={"gains": gains, "untangle": False})
    expected = ss.decompose(cow, method="ntv", **PARAMS).synthesize(gains)
    got = np.asarray(out.json()["vertices"])
    assert np.abs(got - expected).max() < 1e-4 * size and np.abs(got - cow.vertices).max() > 1e-3 * size
    assert client.post(f"{url}/filter", json={"gains": gains}).status_code == 200  # a GLB, untangled

    refused = client.get(f"{url}/bands")
    assert refused.status_code == 422 and "not affine" in refused.json()["detail"]


def test_parts_each_is_refused(client, cow_id):
    response = client.post(
        "/v1/decompositions", json={"mesh_id": cow_id, "method": "ntv", "params": PARAMS, "parts": "each"}
    )
    assert response.status_code == 422 and "reconstruction of the whole mesh" in response.json()["detail"]


def test_a_batch_of_ntv_filters_every_item(client, run_jobs, cow_id, cow):
    spec = {"mesh_ids": [cow_id], "method": "ntv", "params": PARAMS, "filter": {"gains": [0, 1, 2, 1, 1]}}
    response = client.post("/v1/batches", json={**spec, "format": "ply"})
    assert response.status_code == 202, response.text
    run_jobs()
    batch = client.get(f"/v1/batches/{response.json()['id']}").json()
    assert batch["status"] == "finished", batch
    got = ss.load_mesh(client.get(batch["items"][0]["result"]).content, format="ply")
    expected = ss.decompose(cow, method="ntv", **PARAMS).filtered([0, 1, 2, 1, 1]).vertices
    assert np.abs(got.vertices - expected).max() < 1e-4 * np.ptp(expected)
