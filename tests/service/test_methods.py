"""/v1/methods: derived from the registry and bounded by this service's limits; a method
registered from one module is listed, validated, computed and re-filtered with no other change."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from store.limits import LIMIT_SETTINGS
from tests.probe_method import probe_registered
from tests.service.conftest import client_for, decomposed


def test_every_method_with_its_form_and_schema(client):
    listed = client.get("/v1/methods").json()
    assert list(listed) == list(ss.METHODS)
    for name, entry in listed.items():
        method = ss.METHODS[name]
        assert entry["description"] == method.summary and entry["reference"] == method.reference
        assert entry["form"] == list(method.form) and entry["channels"] == method.channels
        assert set(entry["params"]) == set(method.Params.model_fields)
        assert all(p["description"] for p in entry["params"].values())


def maximum(schema: dict) -> int:
    return max(part["maximum"] for part in [schema, *schema.get("anyOf", [])] if "maximum" in part)


BOUNDED = sorted(
    (method.name, name, kind)
    for method in ss.METHODS.values()
    for name, kind in ss.params.limit_kinds(method.Params).items()
)
"""Every (method, parameter, limit kind) a deployment bounds, read from the registry."""


@pytest.mark.parametrize(("method", "name", "kind"), BOUNDED, ids=lambda v: str(v))
def test_advertised_ranges_are_the_ones_accepted(settings, method, name, kind):
    """Each bounded parameter's maximum in /v1/methods is this service's limit: at it the request
    passes the limit check, one above it is refused naming the limit."""
    with client_for(settings, max_steps=40, max_bands=8, max_k=50) as client:
        listed = client.get("/v1/methods").json()
        limit = getattr(client.app.state.settings, LIMIT_SETTINGS[kind])
        assert maximum(listed[method]["params"][name]) == limit
        sphere = trimesh.creation.icosphere(subdivisions=2)  # 162 vertices
        mesh = ss.export_mesh(sphere.vertices, sphere.faces, "obj")
        mesh_id = client.post("/v1/meshes", files={"file": ("s.obj", mesh)}).json()["id"]
        base = {
            "lb": {"k": 40, "bands": 4},
            "ntv": {"components": limit, "iterations": 20},  # (bands at most the components)
        }.get(method, {"steps": 10, "bands": 4})

        def submit(value):
            params = {**base, name: value}
            return client.post(
                "/v1/decompositions", json={"mesh_id": mesh_id, "method": method, "params": params}
            )

        at = submit(limit)
        assert at.status_code == 202, at.text
        above = submit(limit + 1)
        assert (
            above.status_code == 422
            and f"{name}: must be at most {limit} on this service" in above.json()["detail"]
        )


def test_a_registered_method_goes_through_the_whole_service(client, run_jobs, cow_id, cow):
    with probe_registered():
        entry = client.get("/v1/methods").json()["probe"]
        assert entry["form"] == ["steps", "stiffness"] and entry["params"]["steps"]["maximum"] == 2000
        assert entry["params"]["stiffness"]["description"].startswith("how strongly")
        body = decomposed(client, run_jobs, cow_id, "probe", steps=5, stiffness=2.0)
        assert body["params"]["stiffness"] == 2.0 and len(body["bands"]) == 4
        gains = [0.0, 1.0, 2.0, 1.0]
        out = client.post(f"/v1/decompositions/{body['id']}/filter?format=json", json={"gains": gains})
        expected = ss.decompose(cow, method="probe", steps=5, stiffness=2.0).filtered(gains).vertices
        assert np.abs(np.asarray(out.json()["vertices"]) - expected).max() < 1e-5 * np.ptp(cow.vertices)
        refused = client.post(
            "/v1/decompositions", json={"mesh_id": cow_id, "method": "probe", "params": {"stiffness": 11}}
        )
        assert refused.status_code == 422 and refused.json()["detail"].startswith("stiffness:")
    assert "probe" not in client.get("/v1/methods").json()
    gone = client.post("/v1/decompositions", json={"mesh_id": cow_id, "method": "probe"})
    assert (
        gone.status_code == 422
        and f"method: must be one of {', '.join(ss.METHODS)}, got" in gone.json()["detail"]
    )


def test_formats_list_what_is_read_and_written_in_which_encodings(client, cow_id):
    """/v1/formats is the readers' and writers' registries as they are installed: every format
    read, every one written with the encodings it answers (meshopt only where meshoptimizer is)."""
    import importlib.util

    from shapespectra.formats import READERS as FORMATS

    body = client.get("/v1/formats").json()
    assert list(body["read"]) == list(FORMATS) and "zip" in body["read"]
    assert list(body["write"]) == list(ss.EXPORT_FORMATS)
    glb = body["write"]["glb"]
    assert glb["media_type"] == "model/gltf-binary" and glb["compress"][:2] == ["none", "quantize"]
    assert ("meshopt" in glb["compress"]) == (importlib.util.find_spec("meshoptimizer") is not None)
    for fmt, entry in body["write"].items():
        for compress in entry["compress"]:  # each one advertised is answered
            answer = client.get(f"/v1/meshes/{cow_id}/file?format={fmt}&compress={compress}")
            assert answer.status_code == 200, (fmt, compress, answer.text)
