"""A PEP 517 backend that builds this folder's one package into a wheel, with its entry points
(read from pyproject.toml): enough for ``pip install`` of the plug-in test package, offline."""

from __future__ import annotations

import base64
import hashlib
import tomllib
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PACKAGE = "shapespectra_plugin_toy"


def _project() -> dict:
    return tomllib.loads((HERE / "pyproject.toml").read_text())["project"]


def _dist_info(project: dict) -> dict[str, str]:
    name = project["name"].replace("-", "_")
    info = f"{name}-{project['version']}.dist-info"
    entry_points = "".join(
        f"[{group}]\n" + "".join(f"{key} = {value}\n" for key, value in entries.items())
        for group, entries in project.get("entry-points", {}).items()
    )
    return {
        f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n"
        f"Summary: {project['description']}\n",
        f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: wheel_backend\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
        f"{info}/entry_points.txt": entry_points,
    }


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None) -> str:
    project = _project()
    name = project["name"].replace("-", "_")
    wheel = f"{name}-{project['version']}-py3-none-any.whl"
    files = {str(p.relative_to(HERE)): p.read_text() for p in (HERE / PACKAGE).glob("*.py")}
    files.update(_dist_info(project))
    record_name = f"{name}-{project['version']}.dist-info/RECORD"
    records = []
    with zipfile.ZipFile(Path(wheel_directory) / wheel, "w") as archive:
        for path, text in files.items():
            data = text.encode()
            digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
            records.append(f"{path},sha256={digest},{len(data)}")
            archive.writestr(path, data)
        archive.writestr(record_name, "\n".join([*records, f"{record_name},,"]) + "\n")
    return wheel


def get_requires_for_build_wheel(config_settings=None) -> list[str]:
    return []
