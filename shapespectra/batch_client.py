"""``shapespectra batch``: upload meshes to a running service, filter them all, save the results."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .errors import ShapeSpectraError


class ServiceError(ShapeSpectraError):
    """The service refused a request; the message is its own."""


def _check(response) -> dict:
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail", response.text)
        except ValueError:
            detail = response.text
        raise ServiceError(
            f"{response.request.method} {response.request.url.path}: {response.status_code} {detail}"
        )
    return response.json()


def run_batch(
    server: str,
    meshes: list[str],
    method: str,
    params: dict,
    filter_spec: dict,
    out_dir: str,
    fmt: str = "glb",
    poll_seconds: float = 0.5,
) -> list[Path]:
    """Upload ``meshes``, queue one batch, show its progress, write one result per input."""
    import httpx
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with httpx.Client(base_url=server.rstrip("/"), timeout=120) as client:
        ids = []
        for path in meshes:
            with open(path, "rb") as fh:
                ids.append(_check(client.post("/v1/meshes", files={"file": (Path(path).name, fh)}))["id"])
        batch = _check(
            client.post(
                "/v1/batches",
                json={
                    "mesh_ids": ids,
                    "method": method,
                    "params": params,
                    "filter": filter_spec,
                    "format": fmt,
                },
            )
        )
        with tqdm(total=100, desc=f"{method} on {len(ids)} mesh(es)", unit="%", file=sys.stderr) as bar:
            while batch["status"] == "running":
                time.sleep(poll_seconds)
                batch = _check(client.get(f"/v1/batches/{batch['id']}"))
                bar.n = round(100 * batch["progress"])
                bar.refresh()
            bar.n = 100
            bar.refresh()
        written = []
        for path, item in zip(meshes, batch["items"], strict=True):
            if item["status"] != "finished":
                print(f"{path}: {item['status']}: {item['error']}", file=sys.stderr)
                continue
            response = client.get(item["result"])
            if response.status_code != 200:
                _check(response)
            target = out / f"{Path(path).stem}.{method}.{fmt}"
            target.write_bytes(response.content)
            written.append(target)
    return written
