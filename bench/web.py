"""The web page in headless Chromium (software rendering): start-up, slider to frame, and a 1M-vertex mesh.

    .venv/bin/python -m bench.web [--meshes ../shared/meshes] [--skip-large]

* start-up: from navigation to the form taking an upload (the methods loaded, the form built:
  ``window.shapespectra.startedMs``), in fresh browser contexts (no cache), median and slowest
  of :data:`START_UPS`;
* nefertiti (50k vertices), m1 with 32 bands: 20 keyboard moves of one slider; the page's own
  slider-to-frame latencies (the time from the input event to the frame that shows it);
* nefertiti subdivided to 1M vertices (``bench.scaling``'s mesh), m3: its bands (about 144 MB
  as float32) are over the page's 64 MB budget, so the page never downloads them and asks the
  service for each change; timed: upload to the mesh shown, a preset click to the filtered mesh
  shown, and the longest main-thread task meanwhile (``PerformanceObserver`` long tasks: how long
  the tab could not answer input).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import MESH_DIR, ROOT, report
from bench.machine import machine_line
from bench.service_process import running_service

LONG_TASKS = """() => {
  window.__longest = 0;
  new PerformanceObserver((list) => {
    for (const entry of list.getEntries()) window.__longest = Math.max(window.__longest, entry.duration);
  }).observe({ type: "longtask", buffered: false });
}"""


START_UPS = 7


def start_up(browser, base: str) -> dict:
    times = []
    for _ in range(START_UPS):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        page = context.new_page()
        page.goto(base + "/")
        page.wait_for_function("window.shapespectra.startedMs !== null", timeout=60_000)
        times.append(page.evaluate("window.shapespectra.startedMs"))
        context.close()
    return {"median_ms": statistics.median(times), "max_ms": max(times)}


def decompose(page, path: Path, method: str, params: dict, timeout_s: float) -> float:
    started = time.perf_counter()
    page.set_input_files("#file", str(path))
    page.wait_for_function(
        "!document.getElementById('decompose').disabled", timeout=timeout_s * 1e3, polling=100
    )
    page.wait_for_function(
        "window.shapespectra.state.mesh && document.getElementById('readout').textContent",
        timeout=timeout_s * 1e3,
    )
    shown = time.perf_counter() - started
    page.select_option("#method", method)
    for name, value in params.items():
        page.fill(f'[data-name="{name}"]', str(value))
    page.click("#decompose")
    page.wait_for_function("window.shapespectra.ready === true", timeout=timeout_s * 1e3, polling=100)
    return shown


def slider_to_frame(page, mesh: Path) -> dict:
    decompose(page, mesh, "m1", {"steps": 33, "bands": 32}, 300)
    slider = page.locator('#sliders input[data-band="3"]')
    slider.focus()
    for _ in range(20):
        page.keyboard.press("ArrowRight")
        page.wait_for_timeout(50)
    page.wait_for_function("window.shapespectra.latencies.length >= 20")
    latencies = page.evaluate("window.shapespectra.latencies")
    return {"median_ms": statistics.median(latencies), "max_ms": max(latencies), "count": len(latencies)}


def large_mesh(page, mesh_dir: Path) -> dict:
    import trimesh

    from bench.scaling import build_mesh

    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    data = np.load(build_mesh(mesh_dir, "1m", out))
    with tempfile.TemporaryDirectory() as folder:
        ply = Path(folder) / "nefertiti-1m.ply"
        trimesh.Trimesh(data["V"], data["F"], process=False).export(ply)
        page.evaluate(LONG_TASKS)
        shown = decompose(page, ply, "m3", {}, 900)
    mode = page.inner_text("#bands-mode")
    page.evaluate("window.__longest = 0")
    before = page.evaluate("window.shapespectra.shown")
    started = time.perf_counter()
    page.click("[data-preset=exaggerate]")
    page.wait_for_function(f"window.shapespectra.shown > {before}", timeout=120_000, polling=50)
    refiltered = time.perf_counter() - started
    return {
        "vertices": len(data["V"]),
        "upload_to_shown_s": shown,
        "preset_to_shown_s": refiltered,
        "longest_task_ms": page.evaluate("window.__longest"),
        "frame_ms": page.evaluate("window.shapespectra.frameMs"),
        "mode": mode,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--meshes", type=Path, default=MESH_DIR)
    parser.add_argument("--skip-large", action="store_true")
    report.add_write_flag(parser)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with running_service(workers=1) as (base, _), sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--headless", "--no-sandbox"])
        started = start_up(browser, base)
        page = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
        page.goto(base + "/")
        page.wait_for_selector("#method option", state="attached")
        slider = slider_to_frame(page, args.meshes / "nefertiti.obj")
        large = None if args.skip_large else large_mesh(page, args.meshes)
        browser.close()
    print(f"machine: {machine_line()}; headless Chromium, software rendering (SwiftShader)\n")
    with report.recorded() as tables:
        print("| measure | value |")
        print("|---|---:|")
        print(
            f"| page start-up to an upload-ready form, median of {START_UPS} | {started['median_ms']:.0f} ms |"
        )
        print(f"| page start-up, slowest | {started['max_ms']:.0f} ms |")
        print(f"| nefertiti slider to frame, median of {slider['count']} | {slider['median_ms']:.1f} ms |")
        print(f"| nefertiti slider to frame, slowest | {slider['max_ms']:.1f} ms |")
        if large:
            print(f"| {large['vertices']:,} v: upload to mesh shown | {large['upload_to_shown_s']:.1f} s |")
            print(
                f"| {large['vertices']:,} v: preset click to filtered mesh shown (by the service) | {large['preset_to_shown_s']:.1f} s |"
            )
            print(
                f"| {large['vertices']:,} v: longest main-thread task meanwhile | {large['longest_task_ms']:.0f} ms |"
            )
            print(f"| {large['vertices']:,} v: frame time | {large['frame_ms']:.0f} ms |")
            print(f"\n{large['mode']}")
    if args.write:
        report.write_section("web", tables.getvalue())


if __name__ == "__main__":
    main()
