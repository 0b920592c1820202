"""The screenshots of the web page (README.md, docs/service.md, docs/methods.md):
``.venv/bin/python docs/make_screenshots.py [MESH]``.

Starts ``shapespectra serve`` on a free port (embedded Redis, one worker), opens the page in
Debian's chromium at device pixel ratio 2, uploads the mesh (default: nefertiti from
``../shared/meshes``), decomposes it with m3, applies the exaggerate preset and saves
``docs/web.png`` (studio light), ``docs/web-split.png`` (original | filtered) and
``docs/web-heat.png`` (the displacement heat map); then a textured GLB (the tests' bumpy ball
with a checker texture) before and after the exaggerate preset: ``docs/asset-before.png`` and
``docs/asset-after.png``. With ``--methods`` only the page's view of the mesh under m1, m3 and
ntv, each with its defaults and the exaggerate preset: ``docs/web-m1.png``, ``docs/web-m3.png``,
``docs/web-ntv.png``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench import MESH_DIR  # noqa: E402
from bench.service_process import running_service  # noqa: E402


def main() -> None:
    from playwright.sync_api import sync_playwright

    args = [a for a in sys.argv[1:] if a != "--methods"]
    mesh = Path(args[0]) if args else MESH_DIR / "nefertiti.obj"
    if not mesh.is_file():
        sys.exit(
            f"make_screenshots: {mesh} is not here (the README's pictures are of nefertiti, in "
            "../shared/meshes beside the checkout); give a mesh: docs/make_screenshots.py shapespectra/data/cow.obj"
        )
    with running_service(workers=1) as (base, _), sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--headless", "--no-sandbox"])
        # bypass_csp: the page's Content-Security-Policy (no 'unsafe-eval') would refuse wait_for_function's predicates
        context = browser.new_context(
            viewport={"width": 1280, "height": 760}, device_scale_factor=2, bypass_csp=True
        )
        page = context.new_page()
        page.goto(base + "/")
        page.wait_for_selector("#method option", state="attached")
        page.set_input_files("#file", str(mesh))
        page.wait_for_function("!document.getElementById('decompose').disabled", timeout=120_000)
        if "--methods" in sys.argv:
            methods(page)
            browser.close()
            print("docs/web-m1.png, docs/web-m3.png, docs/web-ntv.png")
            return
        page.select_option("#method", "m3")
        page.click("#decompose")
        page.wait_for_function("window.shapespectra.ready === true", timeout=300_000)
        page.click("[data-preset=exaggerate]")
        page.select_option("#shading", "studio")
        page.wait_for_timeout(500)
        page.screenshot(path=str(ROOT / "docs" / "web.png"))
        page.select_option("#shading", "smooth")
        for mode in ("split", "heat"):
            page.select_option("#compare", mode)
            page.wait_for_timeout(500)
            page.screenshot(path=str(ROOT / "docs" / f"web-{mode}.png"))
        textured(page, Path(tempfile.mkdtemp()))
        browser.close()
    print("docs/web.png, docs/web-split.png, docs/web-heat.png, docs/asset-before.png, docs/asset-after.png")


def methods(page) -> None:
    """The uploaded mesh decomposed by m1, m3 and ntv in turn (defaults), each under the exaggerate
    preset: the view alone, ``docs/web-<method>.png``."""
    for name in ("m1", "m3", "ntv"):
        before = page.evaluate("window.shapespectra.state.dec && window.shapespectra.state.dec.id")
        page.select_option("#method", name)
        page.click("#decompose")
        page.wait_for_function(
            f"window.shapespectra.ready === true && window.shapespectra.state.dec.id !== {json.dumps(before)}",
            timeout=300_000,
        )
        page.click("[data-preset=exaggerate]")
        page.wait_for_load_state("networkidle")  # ntv: the service's re-filter of the preset
        page.wait_for_timeout(1000)
        page.locator("#view").screenshot(path=str(ROOT / "docs" / f"web-{name}.png"))


def checker_ball() -> bytes:
    """A bumpy sphere (something to filter) with a checker texture, as trimesh writes a GLB."""
    import numpy as np
    import trimesh
    from PIL import Image

    checker = ((np.indices((64, 64)).sum(axis=0) // 8) % 2).astype(np.uint8)
    texture = np.stack([200 * checker + 40, 120 + 60 * checker, 60 + 0 * checker], axis=2).astype(np.uint8)
    ball = trimesh.creation.uv_sphere(radius=1.0, count=[48, 48])
    x, y, z = ball.vertices.T
    uv = np.column_stack([0.5 + np.arctan2(y, x) / (2 * np.pi), 0.5 + np.arcsin(np.clip(z, -1, 1)) / np.pi])
    ball.vertices *= (1 + 0.1 * np.sin(3 * x) * np.cos(2 * y))[:, None]
    ball.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(texture))
    return ball.export(file_type="glb")


def textured(page, folder: Path) -> None:
    path = folder / "checker-ball.glb"
    path.write_bytes(checker_ball())
    page.set_input_files("#file", str(path))
    page.wait_for_function("document.getElementById('mesh-info').textContent.startsWith('checker-ball.glb:')")
    page.wait_for_function("!document.getElementById('decompose').disabled")
    page.select_option("#method", "m3")
    page.click("#decompose")
    page.wait_for_function("window.shapespectra.ready === true", timeout=300_000)
    page.select_option("#compare", "original")
    page.wait_for_timeout(500)
    page.locator("#view").screenshot(path=str(ROOT / "docs" / "asset-before.png"))
    page.select_option("#compare", "filtered")
    page.evaluate("window.shapespectra.setGains(window.shapespectra.state.gains.map(() => 3))")
    page.wait_for_timeout(500)
    page.locator("#view").screenshot(path=str(ROOT / "docs" / "asset-after.png"))


if __name__ == "__main__":
    main()
