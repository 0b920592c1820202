"""The requirements of the project and some of its extras, read from pyproject.toml, one per line:
what the image installs (the Dockerfile's requirements stage) and what deploy/requirements.lock
must pin (tests/service/test_deployment.py). An extra that names the project's own extras
(``shapespectra[fast,plot]``) brings theirs.

    python3 deploy/requirements.py pyproject.toml service,meshopt
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path


def requirements(pyproject: Path, extras: list[str]) -> list[str]:
    """The core's requirements and those of ``extras``, the project's own extras expanded."""
    project = tomllib.loads(Path(pyproject).read_text())["project"]
    own = re.compile(rf"{re.escape(project['name'])}\[(.*)\]$")
    wanted, todo, seen = list(project["dependencies"]), list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for requirement in project["optional-dependencies"][extra]:
            if match := own.match(requirement.replace(" ", "")):
                todo += match.group(1).split(",")
            else:
                wanted.append(requirement)
    return wanted


if __name__ == "__main__":
    print("\n".join(requirements(Path(sys.argv[1]), [e for e in sys.argv[2].split(",") if e])))
