"""The registries: a method registered from one module reaches the library, its estimates and
the command line; a declaration that is incomplete is refused when it is registered."""

import io
from contextlib import redirect_stdout

import numpy as np
import pytest
from pydantic import BaseModel

import shapespectra as ss
from shapespectra.cli import main
from shapespectra.memory import OVERHEAD_BYTES, peak_bytes
from shapespectra.registry import Registry
from tests.conftest import COW
from tests.probe_method import Probe, probe_registered


@pytest.fixture
def probe():
    with probe_registered() as method:
        yield method


def test_a_registered_method_is_everywhere_in_the_library(probe, cow):
    others = [name for name in ss.METHODS if name != "probe"]
    assert list(ss.METHODS) == [*others, "probe"]  # by rank: the probe's is 90, after every other
    built_in = ["m3", "m1", "m2", "naive", "lb", "ntv"]  # by their ranks, whatever else is registered
    assert [name for name in others if name in built_in] == built_in
    assert ss.resolve_params("probe", steps=5)["stiffness"] == 1.0
    dec = ss.decompose(cow, method="probe", steps=6, stiffness=2.0)
    assert dec.n_bands == 5 and dec.params["stiffness"] == 2.0
    assert np.abs(dec.synthesize() - cow.vertices).max() < 1e-12 * np.ptp(cow.vertices)
    states = list(ss.flow(cow, method="probe", steps=3))
    assert [s.step for s in states] == [0, 1, 2, 3]
    assert peak_bytes("probe", 100, 196, {"bands": 2}) == OVERHEAD_BYTES + 100 * (1500 + 8 * 3 * 2)
    with pytest.raises(ss.ParameterError, match="stiffness"):
        ss.resolve_params("probe", stiffness=-1)


def test_a_registered_method_is_on_the_command_line(probe, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["decompose", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert (
        "{" + ",".join(ss.METHODS) + "}" in help_text
        and list(ss.METHODS)[-1] == "probe"
        and "probe: a probe flow for tests" in help_text
    )
    assert "--stiffness STIFFNESS" in help_text and "default 1 (probe)" in help_text
    out = tmp_path / "probe.npz"
    with redirect_stdout(io.StringIO()) as printed:
        assert (
            main(["decompose", str(COW), "-m", "probe", "--steps", "4", "--stiffness", "3", "-o", str(out)])
            == 0
        )
    assert "3 bands" in printed.getvalue()
    assert ss.Decomposition.load(out).params["stiffness"] == 3.0


def test_the_method_is_gone_once_unregistered(cow):
    with probe_registered():
        pass
    assert "probe" not in ss.METHODS
    with pytest.raises(
        ss.ParameterError, match=f"method: must be one of {', '.join(ss.METHODS)}, got 'probe'"
    ):
        ss.decompose(cow, method="probe")


def test_incomplete_declarations_are_refused():
    registered = list(ss.METHODS)

    class NoCost(ss.FlowMethod):
        name, summary, reference, Params = "x", "x", "x", Probe.Params

    with pytest.raises(
        TypeError, match="does not declare its cost: seconds_per_vertex_step or seconds_per_face_step"
    ):
        ss.register(NoCost)

    class NoMemory(NoCost):
        seconds_per_face_step = 1e-7

    with pytest.raises(TypeError, match="does not declare its cost: bytes_per_vertex or bytes_per_face"):
        ss.register(NoMemory)

    class Open(BaseModel):
        steps: int = 3

    class OpenParams(Probe):
        name, Params = "y", Open

    with pytest.raises(TypeError, match="extra='forbid'"):
        ss.register(OpenParams)

    class BadForm(Probe):
        name, form = "z", ("steps", "nope")

    with pytest.raises(TypeError, match="nope"):
        ss.register(BadForm)
    with pytest.raises(ValueError, match="registered already"):
        ss.register(type("M1Again", (Probe,), {"name": "m1"}))
    assert list(ss.METHODS) == registered  # none of them was registered


def test_registry_order_and_lookup():
    class Item:
        def __init__(self, name, rank):
            self.name, self.rank = name, rank

    items: Registry[Item] = Registry("thing")
    for name, rank in (("b", 2), ("a", 2), ("c", 1)):
        items.register(Item(name, rank))
    assert list(items) == ["c", "a", "b"] and len(items) == 3
    assert items.lookup("a").rank == 2
    with pytest.raises(ss.ParameterError, match="thing: must be one of c, a, b, got 'd'"):
        items.lookup("d")


def test_one_default_method_everywhere(cow):
    """The library, the command line, the API and the page (which selects the first method of
    /v1/methods, in listing order) name the same method when a call names none."""
    from service.schemas import BatchCreate, DecompositionCreate
    from shapespectra.cli import build_parser

    assert list(ss.METHODS)[0] == ss.DEFAULT_METHOD
    assert ss.decompose(cow, bands=2).method == ss.DEFAULT_METHOD
    assert build_parser().parse_args(["decompose", "x.obj"]).method == ss.DEFAULT_METHOD
    assert DecompositionCreate(mesh_id="a" * 64).method == ss.DEFAULT_METHOD
    assert BatchCreate.model_fields["method"].default == ss.DEFAULT_METHOD
