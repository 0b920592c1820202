"""schemathesis against the running app, from the published OpenAPI document, bounded examples:
no 5xx, and every response matches the schema (status, body, content type)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
CHECKS = "not_a_server_error,response_schema_conformance,content_type_conformance"


def test_api_conforms_to_its_schema(base_url, tmp_path):
    st = Path(sys.executable).with_name("st")
    result = subprocess.run(
        [
            str(st),
            "run",
            f"{base_url}/openapi.json",
            "--checks",
            CHECKS,
            "--max-examples",
            "10",
            "--request-timeout",
            "60",
            "--seed",
            "1",
            "--generation-deterministic",
            "--no-color",
        ],
        capture_output=True,
        text=True,
        timeout=540,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
