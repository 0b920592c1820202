"""`shapespectra serve` with its embedded Redis, as a process (serve under faults:
test_supervision.py; the batch client against a serve: tests/service/test_batch_client.py)."""

from __future__ import annotations

import httpx
import pytest

from tests.service.conftest import ServeProcess

pytestmark = pytest.mark.slow


def test_serve_prints_the_url_and_is_ready(tmp_path):
    """The whole stack from one command, REDIS_URL unset: embedded Redis, API, one worker."""
    serve = ServeProcess(tmp_path / "data").start()
    try:
        url, log, data_dir = serve.url, serve.log, serve.data_dir
        assert (
            f"ShapeSpectra API on {url}/ (1 worker(s), embedded Redis in {data_dir}); Ctrl-C stops it" in log
        )
        ready = httpx.get(f"{url}/readyz").json()
        assert ready == {"status": "ready", "workers": 1}
        assert any(data_dir.iterdir())  # the embedded Redis keeps its files there
    finally:
        serve.stop()


def test_serve_with_the_default_data_dir_relative_to_where_it_runs(tmp_path):
    """As `bash dev.sh serve` on a fresh checkout: DATA_DIR unset, so ``.shapespectra`` under the
    working directory (Redis changes to its folder before it binds its socket: a relative socket
    path failed there)."""
    serve = ServeProcess(tmp_path / ".shapespectra")
    del serve.env["DATA_DIR"]
    serve.start()
    try:
        assert httpx.get(f"{serve.url}/readyz").json() == {"status": "ready", "workers": 1}
        assert (tmp_path / ".shapespectra" / "queue.sock").is_socket()
    finally:
        serve.stop()
