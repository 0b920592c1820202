"""`shapespectra batch` (service/batch_client.py) and the batches API against a real
`shapespectra serve` with its embedded Redis, as a process; the command itself by its ``main``
in this process (its entry point, the service's ``add`` of ``shapespectra.commands``, loaded as
the installed command loads it)."""

from __future__ import annotations

from dataclasses import dataclass

import httpx
import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.cli import main
from tests.conftest import COW, DATA, wait_until
from tests.service.conftest import ServeProcess, free_port

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """The whole stack from one command, REDIS_URL unset: embedded Redis, API, one worker."""
    serve = ServeProcess(tmp_path_factory.mktemp("serve") / "data").start()
    yield serve.url, serve.log, serve.data_dir, serve.proc
    serve.stop()


@dataclass
class Ran:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def run_batch(capsys, monkeypatch):
    """``run_batch(url, *args, cwd=...)``: ``shapespectra batch --server url args...`` run by its
    ``main`` in this process, in the folder ``cwd``; its exit code and output."""

    def run(url: str, *args, cwd) -> Ran:
        monkeypatch.chdir(cwd)
        capsys.readouterr()  # only this command's output
        try:
            code = main(["batch", "--server", url, *map(str, args)])
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
        out = capsys.readouterr()
        return Ran(code, out.out, out.err)

    return run


def test_batch_cli_writes_one_result_per_input(served, run_batch, tmp_path):
    url = served[0]
    out = tmp_path / "out"
    result = run_batch(
        url,
        COW,
        DATA / "bob.off",
        "-m",
        "m1",
        "--steps",
        "5",
        "--gains",
        "0,1,2,1",
        "--out",
        out,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "100%" in result.stderr and "2.0/2 items" in result.stderr
    written = sorted(out.iterdir())
    assert [p.name for p in written] == ["bob.m1.glb", "cow.m1.glb"]
    for path, source in ((out / "cow.m1.glb", COW), (out / "bob.m1.glb", DATA / "bob.off")):
        mesh = ss.load_mesh(source)
        expected = ss.decompose(mesh, method="m1", steps=5).filtered([0, 1, 2, 1]).vertices
        glb = trimesh.load(path, force="mesh", process=False)
        assert np.abs(np.asarray(glb.vertices) - expected).max() < 1e-5 * np.ptp(expected)


def test_batch_with_an_unusable_mesh_fails_clearly(served, run_batch, tmp_path):
    cloud = tmp_path / "cloud.obj"
    cloud.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")
    result = run_batch(served[0], cloud, "--allpass", "--out", tmp_path, cwd=tmp_path)
    assert result.returncode == 2
    assert "422" in result.stderr and "no faces" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["missing.obj", "--allpass"], "missing.obj: no such file"),
        (
            [str(COW), "-m", "m1", "--steps", "5", "--gains", "1,2"],
            "gains: needs exactly 4 values (one per band of m1), got 2",
        ),
        (
            [str(COW), "--steps", "1", "--allpass"],
            "steps: Input should be greater than or equal to 2 (got 1)",
        ),
        (
            [str(COW)],
            "filter: give one of --gains, --lowpass, --highpass, --bandpass, --bandstop, --exaggerate, --transfer, or --allpass for the unfiltered shape",
        ),
    ],
)
def test_batch_checks_before_anything_is_uploaded(served, run_batch, tmp_path, args, message):
    url = served[0]
    before = httpx.get(f"{url}/metrics").text.count('route="/v1/meshes"')
    result = run_batch(url, *args, "--out", tmp_path / "out", cwd=tmp_path)
    assert result.returncode == 2 and result.stderr.strip() == f"shapespectra: error: {message}", (
        result.stderr
    )
    assert httpx.get(f"{url}/metrics").text.count('route="/v1/meshes"') == before  # nothing was sent
    assert not (tmp_path / "out").exists()


def test_batch_against_a_server_that_is_down(run_batch, tmp_path):
    result = run_batch(f"http://127.0.0.1:{free_port()}", COW, "--allpass", "--out", tmp_path, cwd=tmp_path)
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert (
        "cannot reach the service at http://127.0.0.1:" in result.stderr and "is it running?" in result.stderr
    )


def test_batch_api_reports_items(served):
    url = served[0]
    with httpx.Client(base_url=url, timeout=60) as api:
        mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
        response = api.post(
            "/v1/batches",
            json={
                "mesh_ids": [mesh_id],
                "method": "m3",
                "params": {"steps": 4},
                "filter": {"transfer": {"kind": "lowpass", "cutoff": 1e-3}},
                "format": "obj",
            },
        )
        assert response.status_code == 202, response.text
        batch_id = response.json()["id"]
        batch = wait_until(
            lambda: (b := api.get(f"/v1/batches/{batch_id}").json())["status"] != "running" and b,
            120,
            "the batch done",
            every=0.2,
        )
        assert batch["status"] == "finished" and batch["progress"] == 1.0
        item = batch["items"][0]
        obj = api.get(item["result"])
        assert obj.status_code == 200
        assert (
            len(trimesh.load(trimesh.util.wrap_as_stream(obj.content), file_type="obj", force="mesh").faces)
            == 5804
        )
        bad = api.post("/v1/batches", json={"mesh_ids": [mesh_id, "nope"], "method": "m3"})
        assert bad.status_code == 404 and "nope" in bad.json()["detail"]
        assert api.get("/v1/batches/nope").status_code == 404
