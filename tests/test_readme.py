"""Every command of the README runs as written, in a folder of its own beside a clone.

The README's code blocks are read from the file itself: the command line's and the Python
library's run as they are, the curl walkthrough and the batch command against a real
``shapespectra serve`` (the only change: its port for the README's 8000). The first block, the
two ``dev.sh`` commands, is how this suite itself is run. A block this file does not know fails
the test, so that a new one is run too.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shapespectra as ss
from tests.service.conftest import ServeProcess

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
README_URL = "http://127.0.0.1:8000"


def readme_blocks() -> list[tuple[str, str]]:
    """(language, text) of each fenced block of the README, in order."""
    return re.findall(r"^```(\w+)\n(.*?)^```", (ROOT / "README.md").read_text(), re.S | re.M)


def block(first_words: str) -> str:
    found = [text for _, text in readme_blocks() if text.lstrip().startswith(first_words)]
    assert len(found) == 1, f"one README block starting {first_words!r}, found {len(found)}"
    return found[0]


KNOWN = (
    "bash dev.sh serve",
    "S=http://127.0.0.1:8000",
    ".venv/bin/shapespectra batch",
    "import shapespectra",
    "import time\n\nimport httpx",
    "source .venv/bin/activate",
)


NOT_RUN_HERE = {
    "WORKERS=2 bash dev.sh deploy": "it starts containers: tests/containers/test_containers.py runs "
    "`bash dev.sh deploy` and `deploy down` with a project, port and state folder of its own, so that "
    "a user's deployment on 127.0.0.1:8000 is never touched",
}
"""README blocks that this file does not run, each with where it is run instead."""


def test_every_readme_block_is_run_here():
    starts = [text.lstrip() for _, text in readme_blocks()]
    known = KNOWN + tuple(NOT_RUN_HERE)
    unknown = [text.splitlines()[0] for text in starts if not text.startswith(known)]
    assert not unknown, f"README blocks no test runs (add them to tests/test_readme.py): {unknown}"
    assert len(starts) == len(known)


@pytest.fixture
def clone_dir(tmp_path) -> Path:
    """A folder that looks like a clone to the README's relative paths (the example meshes and
    ``.venv``), where the commands' outputs go."""
    work = tmp_path / "clone"
    work.mkdir()
    for name in ("shapespectra", "tests"):
        (work / name).symlink_to(ROOT / name)
    venv_bin = work / ".venv" / "bin"
    venv_bin.mkdir(parents=True)
    # the interpreter running these tests, with its commands (shapespectra) first on PATH
    (venv_bin / "activate").write_text(f'export PATH="{Path(sys.executable).parent}:$PATH"\n')
    (venv_bin / "shapespectra").symlink_to(Path(sys.executable).parent / "shapespectra")
    return work


def run_bash(script: str, cwd: Path, timeout: float = 300) -> str:
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", script],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


def test_the_command_line_block(clone_dir):
    out = run_bash(block("source .venv/bin/activate"), clone_dir)
    assert "wrote cow.npz: 9 bands of 2,903 vertices (m3)" in out
    cow = ss.load_mesh(ROOT / "shapespectra" / "data" / "cow.obj")
    same = ss.load_mesh(clone_dir / "same.ply")
    assert np.abs(same.vertices - cow.vertices).max() < 1e-5 * np.ptp(cow.vertices)
    smooth = ss.load_mesh(clone_dir / "smooth.glb")
    assert len(smooth.vertices) == len(cow.vertices) and np.abs(smooth.vertices - cow.vertices).max() > 0
    for name in ("homer.m2.npz", "spectrum.png", "smooth.obj", "detail.ply", "band.stl", "caricature.glb"):
        assert (clone_dir / name).stat().st_size > 1000, name
    assert sorted(p.suffix for p in (clone_dir / "demo-output").iterdir()).count(".glb") >= 2


def test_the_library_block(clone_dir):
    code = block("import shapespectra")
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=clone_dir, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert ss.Decomposition.load(clone_dir / "cow.m3.npz").n_bands == 9


@pytest.mark.meshopt
def test_the_service_blocks_against_a_real_serve(clone_dir):
    serve = ServeProcess(clone_dir.parent / "data", workers=1).start()
    try:
        run_bash(block("S=http://127.0.0.1:8000").replace(README_URL, serve.url), clone_dir)
        glb, meshopt = (
            (clone_dir / "caricature.glb").read_bytes(),
            (clone_dir / "caricature.meshopt.glb").read_bytes(),
        )
        assert glb[:4] == meshopt[:4] == b"glTF" and len(meshopt) < len(glb) / 2
        assert (clone_dir / "spectrum.png").read_bytes()[:4] == b"\x89PNG"
        for name in ("smooth.obj", "cow.ply"):
            assert len(ss.load_mesh(clone_dir / name).vertices) == 2903, name
        out = run_bash(block(".venv/bin/shapespectra batch").replace(README_URL, serve.url), clone_dir)
        results = sorted(p.name for p in (clone_dir / "results").iterdir())
        assert len(results) == 2 and all(name.endswith(".glb") for name in results), (results, out)
        code = block("import time\n\nimport httpx").replace(README_URL, serve.url)
        done = subprocess.run(
            [sys.executable, "-c", code], cwd=clone_dir, capture_output=True, text=True, timeout=300
        )
        assert done.returncode == 0, done.stderr[-3000:]
        assert done.stdout.startswith("9 bands; faces="), done.stdout
        assert len(ss.load_mesh(clone_dir / "cow-smooth.glb").vertices) == 2903
    finally:
        serve.stop()


def test_the_entry_pages_stay_short_and_undated():
    """README.md and bench/README.md are entries, not logs: at most 3,000 words each, and no dated
    run (history is git's)."""
    import re

    for page in (ROOT / "README.md", ROOT / "bench" / "README.md"):
        text = page.read_text()
        assert len(text.split()) <= 3000, (page.name, len(text.split()))
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), page
