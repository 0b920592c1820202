"""The paper reproduced: Brokman & Gilboa (SSVM 2021)'s six figures, drawn and measured.

``shapespectra paper [fig1 ... fig6 | all] --out DIR [--mesh PATH]`` runs each figure of
:data:`FIGURES` (:mod:`.figures`): its panels as PNG (:mod:`.render`) and ``figN.json``, the
numbers its claim rests on, with the mesh it ran on. A figure runs on the paper's mesh where it
is found (``--mesh``, ``$SHAPESPECTRA_MESHES``, or ``../shared/meshes`` beside the checkout or
the working folder), else on the bundled cow, and says so. ``--smoke`` runs every figure small
(a few steps, 100 eigenvectors), as the test suite does: the same code, the claims checked on
numbers that come in seconds.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..intake import Mesh, as_mesh, load_mesh
from ..registry import Registry

BUNDLED = Path(__file__).resolve().parents[1] / "data" / "cow.obj"
"""The mesh a figure runs on when the paper's is not here."""

SMOKE_STEPS = 10
"""A flow's steps in a smoke run."""

PAPER_UP = {
    "michael5.obj": 2,
    "michael1.obj": 2,
    "nefertiti.obj": 2,
    "vase-lion.off": 1,
    "stanford-bunny.obj": 1,
}
"""The up axis of the paper's meshes (TOSCA's bodies are Z-up); another mesh's is guessed."""


@dataclass(frozen=True)
class Figure:
    """One of the paper's figures: its caption and claim (the paper's words) and how it is made."""

    name: str
    rank: int
    caption: str
    claim: str
    make: Callable[[Run], dict]


FIGURES: Registry[Figure] = Registry("figure")
"""The paper's figures by name, fig1 to fig6."""


def mesh_folders() -> list[Path]:
    """Where the paper's meshes are looked for, in order."""
    found = [Path(p) for p in os.environ.get("SHAPESPECTRA_MESHES", "").split(os.pathsep) if p]
    checkout = Path(__file__).resolve().parents[2]
    return [*found, checkout.parent / "shared" / "meshes", Path.cwd().parent / "shared" / "meshes"]


@dataclass
class Run:
    """One figure's run: where it writes, which meshes it found, how it reports progress.

    Attributes
    ----------
    figure : the figure's name; out : its folder
    given : the mesh named on the command line, which every figure runs on instead of its own
    smoke : a small run (the test suite's)
    meshes : what each mesh the figure asked for turned out to be (its file, the paper's or not)
    """

    figure: str
    out: Path
    given: Path | None = None
    smoke: bool = False
    quiet: bool = False
    meshes: dict = field(default_factory=dict)
    ups: dict = field(default_factory=dict)
    """The up axis of each mesh handed out that has a known one, by ``id``."""

    def mesh(self, name: str, isometric_to: Mesh | None = None, stand_in_for: str | None = None) -> Mesh:
        """The paper's mesh ``name``, else the one given, else the bundled cow. With
        ``stand_in_for``, ``name`` is the shared mesh nearest to a mesh of the paper's that is
        not shared (what the paper used, in words), and the JSON says so. With
        ``isometric_to``, a second pose of that mesh: where the file is missing (or a mesh was
        given), the first turned a quarter about its up axis and moved (a rigid motion, an
        isometry)."""
        if self.given is None:
            for folder in mesh_folders():
                if (folder / name).is_file():
                    mesh = load_mesh(folder / name)
                    if isometric_to is None or len(mesh.vertices) == len(isometric_to.vertices):
                        self.meshes[name] = {"file": str(folder / name), "papers": stand_in_for is None}
                        if stand_in_for:
                            self.meshes[name]["stand_in_for"] = stand_in_for
                        if name in PAPER_UP:
                            self.ups[id(mesh)] = PAPER_UP[name]
                        return mesh
        if isometric_to is not None:
            up = self.up(isometric_to)
            a, b = [i for i in range(3) if i != up]
            turn = np.eye(3)
            turn[[a, a, b, b], [a, b, a, b]] = [0.0, -1.0, 1.0, 0.0]
            moved = isometric_to.vertices @ turn.T + np.ptp(isometric_to.vertices, axis=0)
            self.meshes[name] = {"file": None, "papers": False, "made": "the first pose under a rigid motion"}
            second = as_mesh(moved, isometric_to.faces)
            self.ups[id(second)] = up
            return second
        path = self.given or BUNDLED
        self.meshes[name] = {"file": str(path), "papers": False, "instead_of": name}
        if not self.quiet:
            why = "the mesh given" if self.given else f"{name} is not here"
            print(f"{self.figure}: runs on {path} instead of the paper's {name} ({why})", file=sys.stderr)
        return load_mesh(path)

    def up(self, mesh: Mesh) -> int:
        """The index of the mesh's up axis: the paper's mesh's own, else as guessed at intake."""
        return self.ups.get(id(mesh), "xyz".index(mesh.up_axis))

    def quick(self, method: str) -> dict:
        """The parameters of ``method`` for this run: its defaults, or few steps in a smoke run."""
        return {"steps": SMOKE_STEPS} if self.smoke else {}

    def path(self, name: str) -> Path:
        return self.out / name

    def progress(self, label: str) -> Callable[[int, int], None] | None:
        """A progress bar on stderr for one decomposition of the figure (none when quiet)."""
        if self.quiet:
            return None

        def show(step: int, total: int) -> None:
            done = int(24 * step / max(total, 1))
            end = "\n" if step >= total else ""
            print(
                f"\r{self.figure} [{'#' * done}{'.' * (24 - done)}] {step}/{total} {label}",
                end=end,
                file=sys.stderr,
            )

        return show

    def tick(self) -> None:
        """A step of a figure that runs flows of its own (a mark on stderr)."""
        if not self.quiet:
            print(f"{self.figure}: .", file=sys.stderr)


def run_figures(
    names: Sequence[str],
    out: str | os.PathLike,
    mesh: str | os.PathLike | None = None,
    smoke: bool = False,
    quiet: bool = False,
) -> dict[str, dict]:
    """Make each figure of ``names`` (``"all"``: every one) in ``out``: its PNGs and its JSON.

    Returns
    -------
    each figure's numbers by name, as written to ``out/NAME.json``
    """
    names = list(FIGURES) if "all" in names else [FIGURES.lookup(n).name for n in names]
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    results = {}
    for name in names:
        figure = FIGURES[name]
        run = Run(name, folder, Path(mesh) if mesh else None, smoke, quiet)
        started = time.perf_counter()
        numbers = figure.make(run)
        results[name] = {
            "caption": figure.caption,
            "claim": figure.claim,
            "meshes": run.meshes,
            "smoke": smoke,
            "seconds": round(time.perf_counter() - started, 2),
            "measured": numbers,
        }
        (folder / f"{name}.json").write_text(json.dumps(results[name], indent=2) + "\n")
    return results


from . import figures  # noqa: E402, F401  (registers the figures)
