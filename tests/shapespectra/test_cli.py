"""The command line, by its ``main`` in this process: end to end on the bundled cow, and its
errors. (``tests/test_readme.py`` runs the installed ``shapespectra`` command as written, and
``shapespectra serve`` runs as ``python -m shapespectra`` in the service tests: a process of its
own adds nothing here but Python's start-up and the imports, at each call.)"""

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from shapespectra.cli import main
from tests.conftest import COW


def in_process(capsys, monkeypatch, cwd, *args: str) -> tuple[int, str, str]:
    """``shapespectra args`` run by its ``main`` in this process, in the folder ``cwd``: exit code,
    stdout, stderr."""
    monkeypatch.chdir(cwd)
    capsys.readouterr()  # (what the test printed before: not the command's)
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse's own errors and --help
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_decompose_filter_spectrum_info(tmp_path, capsys, monkeypatch, cow):
    def run(*args: str) -> tuple[int, str, str]:
        return in_process(capsys, monkeypatch, tmp_path, *args)

    code, out, err = run("decompose", str(COW), "-m", "m3", "-o", "dec.npz", "--steps", "8")
    assert code == 0, err
    assert "wrote dec.npz: 7 bands" in out
    assert "100%" in err  # the progress bar ran to the end

    code, _, err = run("filter", "dec.npz", "--gains", "0,0,0,1,1,1,1", "-o", "smooth.glb")
    assert code == 0, err
    glb = trimesh.load(tmp_path / "smooth.glb", force="mesh", process=False)
    dec = ss.Decomposition.load(tmp_path / "dec.npz")
    expected = dec.filtered([0, 0, 0, 1, 1, 1, 1]).vertices  # untangled, as the service's
    assert np.abs(np.asarray(glb.vertices) - expected).max() < 1e-5 * np.ptp(expected)
    code, _, err = run("filter", "dec.npz", "--gains", "0,0,0,1,1,1,1", "--no-untangle", "-o", "raw.glb")
    assert code == 0, err
    glb = trimesh.load(tmp_path / "raw.glb", force="mesh", process=False)
    assert np.abs(np.asarray(glb.vertices) - dec.synthesize([0, 0, 0, 1, 1, 1, 1])).max() < 1e-5 * np.ptp(
        expected
    )

    for flag in (["--lowpass", "1e-4"], ["--exaggerate", "1e-4", "1e-2", "2"], ["--bandpass", "0", "1e-3"]):
        code, _, err = run("filter", "dec.npz", *flag, "-o", "out.obj")
        assert code == 0, err
        assert len(ss.load_mesh(tmp_path / "out.obj").vertices) == len(cow.vertices)

    code, _, err = run("spectrum", "dec.npz", "-o", "spectrum.png")
    assert code == 0, err
    assert (tmp_path / "spectrum.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    code, out, _ = run("info", "dec.npz")
    assert code == 0 and "method      m3" in out
    assert out.count("\n") >= 7 + 5  # header plus one line per band


@pytest.mark.parametrize(
    "args, message",
    [
        (["decompose", "cloud.obj"], "no faces"),
        (["decompose", str(COW), "--dt", "-1"], "dt: Input should be greater than 0"),
        (["filter", str(COW), "--allpass", "-o", "x.glb"], "is not a ShapeSpectra decomposition"),
        (["filter", "missing.npz", "--allpass", "-o", "x.glb"], "cannot read missing.npz: no such file"),
        (["decompose", "missing.obj"], "cannot read missing.obj"),
        (["decompose", str(COW), "-o", "no/such/dir/x.npz", "--steps", "3"], "No such file or directory"),
        (["filter", "dec.npz", "-o", "out.glb"], "--allpass for the unfiltered shape"),
        (["filter", "dec.npz", "--gains", "1,x", "-o", "out.glb"], "gains: must be comma-separated numbers"),
        (["filter", "dec.npz", "--transfer", "{kind", "-o", "out.glb"], "transfer: is not valid JSON"),
        (["filter", "dec.npz", "--gains", "1,2", "-o", "out.glb"], "gains: needs exactly 3 values"),
        (["decompose", str(COW), "-m", "lb", "--parts", "each"], "eigenvalue ranges"),
        (["decompose", str(COW), "-m", "m7"], "invalid choice: 'm7'"),
        (["decompose", str(COW), "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
        ([], "the following arguments are required: command"),
    ],
)
def test_errors_are_one_line(tmp_path, capsys, monkeypatch, cow, args, message):
    (tmp_path / "cloud.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")
    ss.decompose(cow, method="m1", steps=4).save(tmp_path / "dec.npz")
    code, _, err = in_process(capsys, monkeypatch, tmp_path, *args)
    lines = [  # (progress bars, and the note of a first run's compiling, aside)
        line
        for line in err.splitlines()
        if line.strip() and "step/s]" not in line and not line.startswith("shapespectra: compiling")
    ]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("shapespectra") and message in lines[0], err
    assert "usage:" not in err
    assert not (tmp_path / "out.glb").exists()


def test_filter_allpass_gives_the_input_back(tmp_path, capsys, monkeypatch, cow):
    ss.decompose(cow, method="m1", steps=4).save(tmp_path / "dec.npz")
    code, out, _ = in_process(
        capsys, monkeypatch, tmp_path, "filter", "dec.npz", "--allpass", "-o", "out.ply"
    )
    assert code == 0 and out == "wrote out.ply (gains 1, 1, 1)\n"
    back = ss.load_mesh(tmp_path / "out.ply")  # the input back, to float32 (the file's precision)
    np.testing.assert_allclose(back.vertices, cow.vertices, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(back.faces, cow.faces)


def test_help_names_each_default_and_its_methods(tmp_path, capsys, monkeypatch):
    code, out, _ = in_process(capsys, monkeypatch, tmp_path, "decompose", "--help")
    text = " ".join(out.split())
    assert code == 0
    assert "--eps EPS how much small gradients are rounded off" in text
    by_default: dict[float, list[str]] = {}  # every method with an eps, grouped by its default
    for name in ss.METHODS:
        field = ss.METHODS[name].Params.model_fields.get("eps")
        if field is not None:
            by_default.setdefault(field.default, []).append(name)
    assert "default " + "; ".join(f"{d:g} ({', '.join(names)})" for d, names in by_default.items()) in text
    # the built-in ones among them, wherever another registered method falls in
    assert "m3" in by_default[0.05] and {"m1", "m2", "naive"} <= set(by_default[0.001])
    assert "--k K how many Laplace-Beltrami eigenvectors are computed (k); default 200 (lb)" in text
    assert "--solver {pardiso,qdldl,superlu}" in text


@pytest.mark.slow
def test_demo_writes_every_file(tmp_path, capsys, monkeypatch):
    code, _, err = in_process(capsys, monkeypatch, tmp_path, "demo", "-o", "out")
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == [
        "cow-exaggerated.glb",
        "cow-original.glb",
        "cow-smooth.glb",
        "cow-spectrum.png",
        "cow.m3.npz",
    ]
    dec = ss.Decomposition.load(tmp_path / "out" / "cow.m3.npz")
    smooth = ss.load_mesh(tmp_path / "out" / "cow-smooth.glb")
    expected = dec.filtered(dec.table.presets()["smooth"]).vertices
    assert np.abs(smooth.vertices - expected).max() < 1e-5 * np.ptp(expected)


def test_decompose_each_mesh_of_a_scene_on_its_own(tmp_path, capsys, monkeypatch):
    from tests.samples import scene_glb

    (tmp_path / "scene.glb").write_bytes(scene_glb())
    code, out, _ = in_process(
        capsys, monkeypatch, tmp_path, "decompose", "scene.glb", "-m", "m1", "--steps", "6", "--parts", "each"
    )
    assert code == 0 and "wrote scene.m1.npz" in out
    mesh = ss.load_mesh(tmp_path / "scene.glb")
    want = ss.decompose_parts(mesh, ss.part_labels(mesh.faces, len(mesh.vertices)), "m1", steps=6)
    got = ss.Decomposition.load(tmp_path / "scene.m1.npz")
    assert got.info["parts"] == 2 and np.abs(got.bands - want.bands).max() == 0
    code, out, _ = in_process(
        capsys, monkeypatch, tmp_path, "decompose", str(COW), "--steps", "4", "--parts", "each"
    )
    assert code == 0 and "is not a GLB, whose scene tells its meshes apart: decomposed together" in out
