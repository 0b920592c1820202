"""The page at 900 x 700, at device pixel ratio 1 and 2, in four fixed views (issue 36's checks):
``docs/checks/page-900x700-{history,solo,split,heat}-dpr{1,2}.png``.

    .venv/bin/python docs/make_page_checks.py [MESH]   (default: nefertiti from ../shared/meshes)

history: m3, Exaggerate, Smooth, then m1 and Undo (m1's own history: nothing to undo); solo: m1's
band 2 soloed (the input with that band alone boosted); split and heat: Exaggerate. It prints,
per ratio, the page's errors, whether the error box is hidden, and the gains against the bands.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench import MESH_DIR  # noqa: E402
from bench.service_process import running_service  # noqa: E402


def wait(page, expression: str, timeout: float = 180_000) -> None:
    page.wait_for_function(expression, timeout=timeout)


def main() -> None:
    from playwright.sync_api import sync_playwright

    mesh = Path(sys.argv[1]) if len(sys.argv) > 1 else MESH_DIR / "nefertiti.obj"
    if not mesh.is_file():
        sys.exit(
            f"make_page_checks: {mesh} is not here; give a mesh: docs/make_page_checks.py shapespectra/data/cow.obj"
        )
    out = ROOT / "docs" / "checks" / "page-900x700"
    out.parent.mkdir(exist_ok=True)
    with running_service(workers=1) as (base, _), sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--headless", "--no-sandbox"])
        for scale in (1, 2):
            context = browser.new_context(
                viewport={"width": 900, "height": 700}, device_scale_factor=scale, bypass_csp=True
            )
            page = context.new_page()
            errors = []
            page.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
            page.goto(base + "/")
            page.wait_for_selector("#method option", state="attached")
            page.set_input_files("#file", str(mesh))
            wait(page, "!document.getElementById('decompose').disabled")
            page.select_option("#method", "m3")
            page.click("#decompose")
            wait(page, "window.shapespectra.ready === true")
            page.click("[data-preset=exaggerate]")
            page.click("[data-preset=smooth]")
            page.select_option("#method", "m1")
            page.click("#decompose")
            wait(page, "window.shapespectra.ready === true && window.shapespectra.state.dec.method === 'm1'")
            page.click("#undo", force=True)
            page.wait_for_timeout(500)
            page.screenshot(path=f"{out}-history-dpr{scale}.png")
            page.click('#sliders button[data-band="2"]')
            page.wait_for_timeout(1500)
            page.screenshot(path=f"{out}-solo-dpr{scale}.png")
            page.click('#sliders button[data-band="2"]')
            page.click("[data-preset=exaggerate]")
            for compare in ("split", "heat"):
                page.select_option("#compare", compare)
                page.wait_for_timeout(800)
                page.screenshot(path=f"{out}-{compare}-dpr{scale}.png")
            print(
                scale,
                "errors:",
                errors,
                "error box hidden:",
                page.is_hidden("#error"),
                "gains",
                len(page.evaluate("window.shapespectra.state.gains")),
                "bands",
                page.evaluate("window.shapespectra.state.dec.bands.length"),
            )
            context.close()
        browser.close()


if __name__ == "__main__":
    main()
