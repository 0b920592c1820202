"""What /v1/methods advertises is what POST /v1/decompositions accepts: every method's every
numeric parameter at its advertised minimum and maximum is a 202 (or 200) or a 422 naming what to
change, never a 5xx, and one step past the advertised range is a 422 naming that parameter."""

from __future__ import annotations

import pytest

from tests.service.conftest import client_for


def numeric_bounds(schema: dict) -> list[tuple[str, float]]:
    """``[(which, value)]``: the advertised minimum and maximum of a numeric parameter's schema,
    the nearest accepted value where a bound is exclusive, then one past each."""
    part = next(
        (p for p in [schema, *schema.get("anyOf", [])] if p.get("type") in ("integer", "number")), None
    )
    if part is None:
        return []
    integer = part["type"] == "integer"
    out = []
    for name, exclusive, side in (
        ("minimum", "exclusiveMinimum", -1),
        ("maximum", "exclusiveMaximum", 1),
    ):
        if name in part:
            bound = part[name]
            out += [
                (name, bound),
                (f"past the {name}", bound + side * (1 if integer else max(abs(bound), 1e-9) * 1e-3)),
            ]
        elif exclusive in part:
            bound = part[exclusive]
            inside = bound - side * (1 if integer else max(abs(bound), 1e-6) * 1e-6)
            out += [(exclusive, inside), (f"at the {exclusive}", bound)]
    return out


@pytest.fixture
def roomy(settings):
    """The API with room for every request's job (they stay queued, and are deleted), and the
    tight limits of a small deployment (64 MB of bands, 20 s of worker time a job)."""
    with client_for(
        settings, max_active_jobs_per_client=10_000, max_result_bytes=64 * 1024**2, max_job_seconds=20
    ) as client:
        yield client


def test_every_parameter_at_its_advertised_bounds_is_accepted_or_refused_clearly(roomy):
    client = roomy
    cow_id = client.post(
        "/v1/meshes", files={"file": ("cow.obj", open("shapespectra/data/cow.obj", "rb").read())}
    ).json()["id"]
    failures = []
    for method, body in client.get("/v1/methods").json().items():
        for param, schema in body["params"].items():
            for which, value in numeric_bounds(schema):
                response = client.post(
                    "/v1/decompositions",
                    json={"mesh_id": cow_id, "method": method, "params": {param: value}},
                )
                where = f"{method} {param}={value!r} ({which})"
                if response.status_code >= 500:
                    failures.append(f"{where}: {response.status_code} {response.text[:200]}")
                elif which.startswith(("past", "at the exclusive")):
                    if response.status_code != 422 or param not in response.json()["detail"]:
                        failures.append(
                            f"{where}: {response.status_code} {response.text[:200]}, not a 422 naming it"
                        )
                elif response.status_code == 422 and not response.json()["detail"].startswith(f"{param}:"):
                    failures.append(f"{where}: a 422 that does not name {param}: {response.text[:300]}")
                elif response.status_code not in (200, 202, 422):
                    failures.append(f"{where}: {response.status_code} {response.text[:200]}")
                if response.status_code in (200, 202):
                    client.delete(f"/v1/decompositions/{response.json()['id']}")
    assert not failures, "\n".join(failures)


def test_a_face_heavy_mesh_is_refused_at_upload_and_its_costs_counted_by_faces(settings, roomy):
    """Every triangle among 128 vertices (341,376 faces, a 4 MB PLY) stored 270 MB of ntv bands
    where 0.2 MB was estimated, by vertices: the upload is refused by its faces a vertex, and
    where a deployment lets such meshes in, a request is refused by what its faces cost."""
    from tests.shapespectra.test_intake import face_heavy_ply

    data = face_heavy_ply(128)
    refused = roomy.post("/v1/meshes", files={"file": ("heavy.ply", data)})
    assert refused.status_code == 422 and "MAX_FACES_PER_VERTEX" in refused.json()["detail"], refused.text
    with client_for(settings, max_faces_per_vertex=10_000, max_job_seconds=20) as lenient:
        mesh = lenient.post("/v1/meshes", files={"file": ("heavy.ply", face_heavy_ply(40))}).json()
        assert mesh["faces"] == 9_880 and mesh["vertices"] == 40
        params = {"components": 4, "iterations": 40_000}  # (it ran 137 times its estimate, by vertices)
        answer = lenient.post(
            "/v1/decompositions", json={"mesh_id": mesh["id"], "method": "ntv", "params": params}
        )
        assert answer.status_code == 422 and "MAX_JOB_SECONDS" in answer.text, answer.text
        assert answer.json()["detail"].startswith("iterations:") and "9,880 faces" in answer.text
