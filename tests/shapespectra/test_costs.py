"""The registry's cost estimates against measured runs, on the meshes that strain an estimate
(a sphere, a face-heavy soup at the upload bound, a ribbon of one face a vertex, many parts):
each method's time within twice its estimate, its memory within its estimate. The limits the
service checks before queueing are these estimates (``store.limits``): an estimate that
undercounts lets a job past them. ``python -m bench.costs`` prints the same at 4x the size."""

from __future__ import annotations

import functools

import pytest

import shapespectra as ss
from shapespectra.memory import WORKER_BYTES, peak_bytes
from shapespectra.testing import cost_extremes, measured_cost

METHODS = list(ss.METHODS)


@functools.cache
def extremes() -> dict:
    return cost_extremes(scale=0.25)


@pytest.fixture(scope="module", autouse=True)
def warmed_up():
    """The children fork from a warmed-up process, as a worker's work horses do (numba's memory
    is in ``WORKER_BYTES``, not in a job's, and its kernels are compiled before the fork: on a
    fresh install each child would otherwise compile them again)."""
    ss.warm_up()


@pytest.mark.parametrize("mesh", ["sphere", "face-heavy", "ribbon", "many parts"])
def test_each_method_costs_at_most_what_it_is_estimated_to(mesh):
    V, F = extremes()[mesh]
    report = []
    for method in METHODS:
        chosen = ss.METHODS.lookup(method)
        params = chosen.resolve(chosen.cost_params)
        seconds, added, error = measured_cost(V, F, method, chosen.cost_params)
        if error is not None:  # refused before any work: the service refuses it at POST as well
            components = ss.clean_mesh(V, F).report["components"]
            with pytest.raises(ss.ParameterError):
                chosen.check_mesh(params, len(V), components)
            assert error.startswith("ParameterError"), error
            continue
        estimated = chosen.estimated_seconds(params, len(V), len(F)) - 1.0  # (without its fixed second)
        working = peak_bytes(method, len(V), len(F), params) - WORKER_BYTES
        report.append(
            f"{method} {seconds:.2f}/{estimated:.2f} s {added / 2**20:.0f}/{working / 2**20:.0f} MB"
        )
        # with a quarter of the fixed second the estimate sets aside: what the run itself starts
        # with (ntv's four loops loaded from numba's cache) took 0.2 s on a slow machine, which
        # a small mesh's estimate, without that second, did not cover
        assert seconds <= 2 * estimated + 0.25, report
        assert added <= working, report
    print(f"\n{mesh} ({len(V):,} vertices, {len(F):,} faces), measured/estimated: " + "; ".join(report))
