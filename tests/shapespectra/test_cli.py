"""The command line, end to end on the bundled cow, in a real subprocess."""

import subprocess
import sys

import numpy as np
import pytest
import trimesh

import shapespectra as ss
from tests.conftest import COW


def run(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shapespectra", *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_decompose_filter_spectrum_info(tmp_path, cow):
    result = run("decompose", str(COW), "-m", "m3", "-o", "dec.npz", "--steps", "8", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "wrote dec.npz: 7 bands" in result.stdout
    assert "100%" in result.stderr  # the progress bar ran to the end

    result = run("filter", "dec.npz", "--gains", "0,0,0,1,1,1,1", "-o", "smooth.glb", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    glb = trimesh.load(tmp_path / "smooth.glb", force="mesh", process=False)
    dec = ss.Decomposition.load(tmp_path / "dec.npz")
    expected = dec.synthesize([0, 0, 0, 1, 1, 1, 1])
    assert np.abs(np.asarray(glb.vertices) - expected).max() < 1e-5 * np.ptp(expected)

    for flag in (["--lowpass", "1e-4"], ["--exaggerate", "1e-4", "1e-2", "2"], ["--bandpass", "0", "1e-3"]):
        result = run("filter", "dec.npz", *flag, "-o", "out.obj", cwd=tmp_path)
        assert result.returncode == 0, result.stderr
        assert len(ss.load_mesh(tmp_path / "out.obj").vertices) == len(cow.vertices)

    result = run("spectrum", "dec.npz", "-o", "spectrum.png", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "spectrum.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    result = run("info", "dec.npz", cwd=tmp_path)
    assert result.returncode == 0 and "method      m3" in result.stdout
    assert result.stdout.count("\n") >= 7 + 5  # header plus one line per band


def test_errors_are_one_line_without_a_traceback(tmp_path):
    (tmp_path / "cloud.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")
    result = run("decompose", "cloud.obj", cwd=tmp_path)
    assert result.returncode == 2
    assert "no faces" in result.stderr and "Traceback" not in result.stderr
    result = run("decompose", str(COW), "--dt", "-1", cwd=tmp_path)
    assert result.returncode == 2 and "dt: " in result.stderr
