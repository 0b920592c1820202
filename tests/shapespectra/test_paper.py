"""`shapespectra paper`: every figure, small, on the bundled cow; its claims checked on its numbers."""

from __future__ import annotations

import json
import os

import pytest

from shapespectra.cli import main
from shapespectra.paper import BUNDLED, FIGURES


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """Every figure's smoke run, from a working folder of its own, on the bundled mesh."""
    folder = tmp_path_factory.mktemp("paper")
    before = os.getcwd()
    os.chdir(folder)
    try:
        assert main(["paper", "all", "--smoke", "-o", "out", "--mesh", str(BUNDLED)]) == 0
    finally:
        os.chdir(before)
    return folder


def measured(smoke, name: str) -> dict:
    return json.loads((smoke / "out" / f"{name}.json").read_text())["measured"]


def test_every_figure_writes_its_panels_and_numbers_and_nothing_else(smoke):
    assert sorted(p.name for p in smoke.iterdir()) == ["out"]
    written = sorted(p.name for p in (smoke / "out").iterdir())
    for name in FIGURES:
        assert f"{name}.json" in written and f"{name}.png" in written
        assert (smoke / "out" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        result = json.loads((smoke / "out" / f"{name}.json").read_text())
        assert result["smoke"] and result["claim"] and result["caption"]
        assert all(not m["papers"] for m in result["meshes"].values())  # the cow, and it says so
    assert "fig1-spectrum.png" in written


def test_the_all_pass_synthesis_is_the_input(smoke):
    assert measured(smoke, "fig1")["allpass_max_error_over_diagonal"] < 1e-12
    fig2 = measured(smoke, "fig2")
    assert (
        fig2["naive_allpass_max_error_over_diagonal"] < 1e-12
        and fig2["m1_allpass_max_error_over_diagonal"] < 1e-12
    )


def test_the_naive_flow_squares_the_shape_and_m1_does_not(smoke):
    fig2 = measured(smoke, "fig2")
    assert fig2["naive_smooth_axis_aligned_share"] > 1.5 * fig2["m1_smooth_axis_aligned_share"], fig2
    assert fig2["claim_naive_squarer_than_m1"]


def test_only_p_3_is_zero_homogeneous(smoke):
    """Scaling the shape by c scales the flow's time by c^(4 - P): c for P = 3 alone."""
    fig3 = measured(smoke, "fig3")
    for p in (1, 2, 3):
        assert fig3[f"p{p}_time_exponent"] == pytest.approx(4 - p, abs=0.15), fig3
    assert fig3["claim_p3_zero_homogeneous"] and fig3["claim_p1_p2_are_not"]


def test_an_isometric_pose_keeps_the_spectrum_and_a_stretch_moves_it(smoke):
    fig4 = measured(smoke, "fig4")
    assert fig4["isometric_pair_spectrum_distance"] < 1e-6  # (on the cow: a rigid motion of it)
    assert all(fig4[f"stretched_{axis}_spectrum_distance"] > 0.02 for axis in "xyz"), fig4
    assert fig4["claim_isometry_robust"]


def test_m3_and_lb_are_timed_side_by_side(smoke):
    fig6 = measured(smoke, "fig6")
    assert fig6["m3_seconds"] > 0 and fig6["lb_seconds"] > 0 and fig6["eigenvectors"] == 100
    assert 0 < fig6["m3_smooth_rms_over_diagonal"] < 0.05 and 0 < fig6["lb_smooth_rms_over_diagonal"] < 0.05
