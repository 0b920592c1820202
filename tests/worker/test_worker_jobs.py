"""The worker's job function, run by rq in this process: what it stores, how it fails."""

from __future__ import annotations

import numpy as np

import shapespectra as ss


def test_the_job_stores_what_the_library_computes(store, jobs, run_jobs, cow):
    store.put_mesh(cow)
    dec_id = jobs.submit(cow.hash, "m3", {"steps": 6})[0]["request"]["id"]
    run_jobs()
    meta = jobs.finished_meta(dec_id)
    local = ss.decompose(cow, method="m3", steps=6)
    table = store.table(meta)
    np.testing.assert_allclose(table.spectrum, local.spectrum, rtol=1e-9)
    gains = np.array([2.0, 0.0, 1.0, 1.0, 0.5])
    synth = store.synthesizer(dec_id, meta)
    assert np.abs(synth.vertices(gains) - local.synthesize(gains)).max() < 1e-5 * np.ptp(cow.vertices)
    assert jobs.fetch(dec_id).get_meta()["progress"] == 1.0


def test_a_mesh_gone_before_the_job_runs_is_an_input_failure(store, jobs, run_jobs, cow):
    store.put_mesh(cow)
    dec_id = jobs.submit(cow.hash, "m1", {"steps": 4})[0]["request"]["id"]
    store.delete_mesh(cow.hash)
    run_jobs()
    state = jobs.state(dec_id)
    assert state["status"] == "failed" and state["error_kind"] == "input"
    assert state["error"] == f"mesh {cow.hash} is no longer stored; upload it again"
