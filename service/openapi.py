"""Write the OpenAPI document of the app: ``python -m service.openapi [PATH]``.

``openapi/openapi.json`` in the repository is this command's output; a test fails when they drift.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .main import create_app
from .settings import ServiceSettings

DEFAULT_PATH = Path(__file__).resolve().parents[1] / "openapi" / "openapi.json"


def openapi_document() -> str:
    app = create_app(ServiceSettings(redis_url=None))
    return json.dumps(app.openapi(), indent=2, sort_keys=True) + "\n"


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(openapi_document())
    print(path)


if __name__ == "__main__":
    main()
