"""The Khronos glTF validator (``tests/gltf``, installed by ``bash dev.sh test``), run from tests."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).parent / "gltf"


def validate_glb(paths: list[Path]) -> list[dict]:
    """The validator's report of each file: ``{"file", "errors", "warnings", "infos", "hints", "messages"}``.

    Skips the test where node is missing; fails where node is present but the validator is not
    installed (``bash dev.sh test`` installs it).
    """
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the glTF validator cannot run")
    if not (HERE / "node_modules" / "gltf-validator").is_dir():
        pytest.fail(
            f"the glTF validator is not installed: run `npm ci --prefix {HERE}` (bash dev.sh test does)"
        )
    result = subprocess.run(
        [node, str(HERE / "validate.mjs"), *map(str, paths)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    return [json.loads(line) for line in result.stdout.splitlines()]


def assert_clean(reports: list[dict]) -> None:
    """No errors, warnings or hints in any report."""
    for report in reports:
        found = {k: report[k] for k in ("errors", "warnings", "hints")}
        assert found == {"errors": 0, "warnings": 0, "hints": 0}, report
