"""The web page in a real browser (Debian's chromium driven by Playwright) against the live stack."""

from __future__ import annotations

import json
import math
import re
import shutil
import time
from io import BytesIO

import httpx
import numpy as np
import pytest
from PIL import Image

from service.main import create_app
from tests.conftest import COW, DATA
from tests.probe_method import probe_registered
from tests.service.conftest import ALLPASS, ROOT, LiveServer, wait_finished

pytestmark = pytest.mark.slow
CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = ROOT / "test-artifacts"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def browser():
    if not shutil.which(CHROMIUM):
        pytest.fail(
            f"{CHROMIUM} is missing: `bash dev.sh test` installs Debian's chromium (apt-get install chromium)"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield browser
        browser.close()


def open_page(browser, base_url, width=1280, height=820, scale=1, query=""):
    """The page (with ``query``, ``?name=value...``) in a new browser context at a ``scale``
    device pixel ratio, its errors collected."""
    context = browser.new_context(viewport={"width": width, "height": height}, device_scale_factor=scale)
    page = context.new_page()
    page.problems = []
    page.on("console", lambda m: m.type == "error" and page.problems.append(m.text))
    page.on("pageerror", lambda e: page.problems.append(str(e)))
    pending: dict = {}  # the requests the page made that have not finished: what a start waits on
    page.on("request", lambda r: pending.__setitem__(r, time.monotonic()))
    page.on("requestfinished", lambda r: pending.pop(r, None))

    def failed(request) -> None:
        page.problems.append(f"{request.url}: {request.failure}")
        pending.pop(request, None)

    page.on("requestfailed", failed)
    page.goto(base_url + "/" + query)
    try:
        # (a bound on the page starting, not a speed: beside the other worker's heavy tests on
        # this project's slowest machine the methods once took longer than Playwright's 30 s)
        page.wait_for_selector("#method option", state="attached", timeout=90_000)
    except Exception as error:
        started = time.monotonic()
        answer = httpx.get(base_url + "/v1/methods", timeout=30)
        waiting = {r.url: round(time.monotonic() - t, 1) for r, t in pending.items()}
        raise AssertionError(
            f"the page did not start: requests unfinished (s): {waiting}; problems: {page.problems}; "
            f"error panel: {page.text_content('#error-text')!r}; /v1/methods from here: "
            f"{answer.status_code} in {time.monotonic() - started:.2f} s"
        ) from error
    return page


@pytest.fixture
def page(browser, base_url):
    page = open_page(browser, base_url)
    yield page
    page.context.close()


def wait_for(page, expression: str, arg=None, timeout: float = 30_000) -> None:
    """Wait until ``expression`` (or the function it is, given ``arg``) is true in the page,
    polling it with ``page.evaluate``: Playwright's ``wait_for_function`` compiles it with
    ``eval``, which the page's Content-Security-Policy forbids (as it should)."""
    deadline = time.monotonic() + timeout / 1000
    while not page.evaluate(expression, arg):
        if time.monotonic() > deadline:
            raise AssertionError(
                f"not true within {timeout / 1000:g} s: {expression} (problems: {page.problems})"
            )
        page.wait_for_timeout(50)


def until(page, condition, what: str, timeout: float = 30) -> None:
    """Wait until ``condition()`` (Python, reading the page) is true, letting the page run
    meanwhile (``wait_for_timeout``: the sync API delivers the page's events while it waits)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout:g} s: {what} (problems: {page.problems})")
        page.wait_for_timeout(50)


def positions(page) -> np.ndarray:
    return np.array(page.evaluate("Array.from(window.shapespectra.positions())")).reshape(-1, 3)


CURL = re.compile(
    r"curl -X POST \S+/v1/decompositions/(?P<id>\w+)/filter -H 'content-type: application/json' "
    r"-d '(?P<body>[^']*)' -o filtered\.\w+"
)


def shown_curl(page) -> tuple[str, dict]:
    """The decomposition id and the filter request of the curl command the page shows below the
    result: what a user copies, and what the page itself sends for a download (its gains to
    1e-3, see :func:`as_sent`)."""
    text = page.text_content("#curl")
    found = CURL.fullmatch(text)
    assert found, f"the page shows no curl command of a filter: {text!r}"
    return found["id"], json.loads(found["body"])


def shown_dec_id(page) -> str:
    return shown_curl(page)[0]


def shown_gains(page) -> list[float]:
    return shown_curl(page)[1]["gains"]


def as_sent(gains: list[float]) -> list[float]:
    """``gains`` as the page writes them into a request (app.js, filterBody: JavaScript's
    ``Math.round(g * 1000) / 1000``, the same float operations)."""
    return [math.floor(g * 1000 + 0.5) / 1000 for g in gains]


def gains_replies(page) -> list:
    """The page's requests for the gains of its transfer curve (POST .../gains), in order, from now
    on; each ``.response()`` once answered."""
    asked = []
    page.on("request", lambda r: r.url.endswith("/gains") and asked.append(r))
    return asked


def curve_settled(page, asked: list) -> list[float]:
    """Once every request of ``asked`` is answered and the page shows the last one's gains (the
    newest wins, app.js applyCurve): those gains, as the service answered them."""

    def settled() -> bool:
        if not asked or any(r.response() is None for r in asked):
            return False
        return shown_gains(page) == as_sent(asked[-1].response().json()["gains"])

    until(page, settled, "the page showing the service's gains for its curve")
    return asked[-1].response().json()["gains"]


def test_upload_decompose_move_a_slider(page, api, tmp_path):
    page.set_input_files("#file", str(COW))
    wait_for(page, "!document.getElementById('decompose').disabled", timeout=60_000)
    assert "2,903 vertices" in page.inner_text("#mesh-info")
    page.select_option("#method", "m3")
    page.fill('[data-name="steps"]', "8")
    page.click("#decompose")
    wait_for(page, "window.shapespectra.ready === true", timeout=120_000)
    assert page.inner_text("#job-status").startswith("finished: 7 bands")
    assert page.locator("#sliders input").count() == 7

    before = positions(page)
    slider = page.locator('#sliders input[data-band="3"]')
    slider.focus()
    for _ in range(10):  # a real user's keyboard moves: 10 steps of 0.05
        page.keyboard.press("ArrowRight")
    wait_for(page, "window.shapespectra.latencies.length >= 10")
    # the service's untangling of the last gains shown on top (what /filter returns); a state
    # read: an untangling that finds no tangled face shows nothing, and this one may find none
    wait_for(page, "window.shapespectra.untangleShown === window.shapespectra.state.untangleSeq")
    after = positions(page)
    assert after.shape == before.shape == (2903, 3)
    moved = np.linalg.norm(after - before, axis=1)
    assert moved.max() > 1e-4 * np.ptp(before), "the mesh in the scene did not change"
    assert page.input_value('#sliders input[data-band="3"]') == "1.5"

    # the browser's recombination agrees with the server's re-filter of the same gains
    dec_id, gains = shown_dec_id(page), shown_gains(page)
    assert gains == [1, 1, 1, 1.5, 1, 1, 1]
    server = api.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": gains}).json()
    assert np.abs(np.asarray(server["vertices"]) - after).max() < 1e-4 * np.ptp(after)

    # the transfer curve starts from the gains as they were (nothing changes by itself); drag its
    # point of band 3 up with the mouse: the gains follow H, as the service computes them for it
    asked = gains_replies(page)
    page.click("#mode-curve")
    assert page.is_visible("#curve-help")
    assert curve_settled(page, asked) == [1, 1, 1, 1.5, 1, 1, 1]
    assert shown_gains(page) == [1, 1, 1, 1.5, 1, 1, 1]
    x, y = page.evaluate("window.shapespectra.curvePoint(3)")  # where the canvas draws the point
    asked.clear()
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x, y - 40, steps=5)
    page.mouse.up()
    curved = curve_settled(page, asked)  # the last reply of the drag
    assert max(curved) > 1.3 and min(curved) >= 1 and curved[0] == 1, curved
    transfer = page.evaluate("JSON.parse(JSON.stringify(window.shapespectra.curveTransfer()))")
    assert (
        api.post(f"/v1/decompositions/{dec_id}/gains", json={"transfer": transfer}).json()["gains"] == curved
    )
    assert np.abs(positions(page) - after).max() > 0
    page.click("[data-preset=exaggerate]")
    presets = api.get(f"/v1/decompositions/{dec_id}").json()["presets"]
    until(page, lambda: shown_gains(page) == presets["exaggerate"], "the exaggerate preset's gains shown")
    assert np.abs(positions(page) - after).max() > 0
    page.select_option("#compare", "original")
    page.select_option("#compare", "filtered")
    page.check("#z-up")
    page.uncheck("#z-up")
    assert "curl -X POST" in page.text_content("#curl") and dec_id in page.text_content("#curl")
    with page.expect_download() as download:
        page.click("#download")
    assert download.value.path().read_bytes()[:4] == b"glTF"

    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "web-e2e.png"))
    assert page.is_hidden("#error"), page.inner_text("#error")
    assert page.problems == []


def test_a_registered_method_gets_its_form(page):
    with probe_registered():
        page.reload()
        page.wait_for_selector("#method option[value=probe]", state="attached")
        page.select_option("#method", "probe")
        names = page.eval_on_selector_all(
            "#params [data-name]", "inputs => inputs.map((i) => i.dataset.name)"
        )
        assert names == ["steps", "stiffness"]
        assert page.input_value('[data-name="stiffness"]') == "1"
        # its description on hover and, once it has the focus, below the form
        assert "how strongly the probe flow smooths" in page.get_attribute('[data-name="stiffness"]', "title")
        page.focus('[data-name="stiffness"]')
        assert page.inner_text("#param-help").startswith("stiffness: how strongly the probe flow smooths")
    assert page.problems == []


def test_the_api_key_is_asked_for_once_a_session_and_kept_for_it_alone(browser, live_settings):
    with LiveServer(create_app(live_settings.model_copy(update={"api_keys": ["page-key"]}))) as url:
        context = browser.new_context()
        asked = []

        def answer(dialog):
            asked.append(dialog.message)
            dialog.accept("page-key")

        context.on("dialog", answer)
        page = context.new_page()
        page.problems = []
        page.on("pageerror", lambda e: page.problems.append(str(e)))
        page.goto(url + "/")
        page.wait_for_selector("#method option", state="attached")  # /v1/methods answered with the key
        assert asked == ["This service needs an API key:"]
        assert page.evaluate("sessionStorage.getItem('shapespectra-api-key')") == "page-key"
        assert page.evaluate("localStorage.length") == 0  # nothing that outlives the session
        page.reload()
        page.wait_for_selector("#method option", state="attached")
        assert len(asked) == 1  # the same session: not asked again
        assert page.problems == []
        context.close()


def test_api_errors_are_shown(page, tmp_path):
    cloud = tmp_path / "cloud.obj"
    cloud.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")
    page.set_input_files("#file", str(cloud))
    page.wait_for_selector("#error", state="visible")
    text = page.inner_text("#error-text")
    assert "Upload failed: 422" in text and "no faces" in text


PARSED_FILTER = """async ([url, gains]) => {
  const { GLTFLoader } = await import("three/addons/loaders/GLTFLoader.js");
  const { MeshoptDecoder } = await import("three/addons/libs/meshopt_decoder.module.js");
  const THREE = await import("three");
  const response = await fetch(url, {method: "POST", headers: {"content-type": "application/json"},
                                     body: JSON.stringify({gains})});
  const bytes = await response.arrayBuffer();
  const gltf = await new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).parseAsync(bytes, "");"""
"""The start of a page function: POST the filter of ``gains`` to ``url`` and parse its GLB with the
page's own three.js (``THREE``, ``bytes`` and ``gltf`` in scope after it)."""

LOAD_GLB = (
    PARSED_FILTER
    + """
  const mesh = gltf.scene.children[0];
  mesh.updateMatrixWorld(true);
  const attribute = mesh.geometry.getAttribute("position");
  const world = [];
  const v = new THREE.Vector3();
  for (let i = 0; i < attribute.count; i++) {
    v.fromBufferAttribute(attribute, i).applyMatrix4(mesh.matrixWorld);
    world.push(v.x, v.y, v.z);
  }
  return {bytes: bytes.byteLength, triangles: mesh.geometry.index.count / 3, world};
}"""
)


@pytest.mark.meshopt
def test_every_glb_encoding_loads_in_the_vendored_threejs(page, api):
    """The page's own three.js (GLTFLoader, with its MeshoptDecoder for meshopt) reads every
    encoding of a re-filter to the positions of the plain one, within the quantisation grid."""
    mesh_id = api.post("/v1/meshes", files={"file": (COW.name, COW.read_bytes())}).json()["id"]
    dec = api.post(
        "/v1/decompositions", json={"mesh_id": mesh_id, "method": "m3", "params": {"steps": 6}}
    ).json()
    dec, _ = wait_finished(api, dec["id"])
    assert dec["status"] == "finished", dec
    gains = [1.0, 2.0, 0.5, 1.0, 1.0]
    url = f"/v1/decompositions/{dec['id']}/filter"
    plain = api.post(f"{url}?format=json", json={"gains": gains}).json()
    expected = np.asarray(plain["vertices"])
    side = np.ptp(expected, axis=0).max()
    sizes = {}
    for compress in ("none", "quantize", "meshopt"):
        loaded = page.evaluate(LOAD_GLB, [f"{url}?compress={compress}", gains])
        world = np.asarray(loaded["world"]).reshape(-1, 3)
        assert loaded["triangles"] == len(plain["faces"])
        assert np.abs(world - expected).max() <= side / 65535 / 2 + 1e-6 * side, compress
        sizes[compress] = loaded["bytes"]
    assert sizes["meshopt"] < sizes["quantize"] < sizes["none"]
    assert page.problems == []


LOAD_KEPT_GLB = (
    PARSED_FILTER
    + """
  gltf.scene.updateMatrixWorld(true);
  const primitives = [];
  gltf.scene.traverse((node) => {
    if (!node.isMesh) return;
    const link = gltf.parser.associations.get(node);
    const position = node.geometry.getAttribute("position");
    const uv = node.geometry.getAttribute("uv");
    const world = [], uvs = [];
    const v = new THREE.Vector3();
    for (let i = 0; i < position.count; i++) {
      v.fromBufferAttribute(position, i).applyMatrix4(node.matrixWorld);
      world.push(v.x, v.y, v.z);
      uvs.push(uv.getX(i), uv.getY(i));
    }
    const map = node.material.map;
    primitives.push({mesh: link.meshes, primitive: link.primitives, world, uvs,
                     texture: map && map.image ? [map.image.width, map.image.height] : null});
  });
  return {bytes: bytes.byteLength, primitives};
}"""
)


@pytest.mark.meshopt
def test_a_kept_glb_compressed_loads_textured_in_the_vendored_threejs(page, api):
    """three.js's GLTFLoader reads a kept textured GLB in every encoding: each primitive with
    its texture, its UVs within 1/65535 of the upload's, its vertices where the service's bare
    result puts their cleaned vertices (the asset map), within the grid."""
    from tests import gltf_decode
    from tests.samples import textured_glb

    source = textured_glb()
    mesh_id = api.post("/v1/meshes", files={"file": ("ball.glb", source)}).json()["id"]
    dec = api.post(
        "/v1/decompositions", json={"mesh_id": mesh_id, "method": "m3", "params": {"steps": 6}}
    ).json()
    dec, _ = wait_finished(api, dec["id"])
    assert dec["status"] == "finished", dec
    gains = list(np.linspace(0, 2.5, len(dec["bands"])))
    url = f"/v1/decompositions/{dec['id']}/filter"
    expected = np.asarray(
        api.post(f"{url}?format=json&asset=false", json={"gains": gains}).json()["vertices"]
    )
    side = np.ptp(expected, axis=0).max()
    mapped = api.get(f"/v1/meshes/{mesh_id}/asset-map").json()["primitives"]
    doc, binary = gltf_decode.chunks(source)
    sizes = {}
    for compress in ("none", "quantize", "meshopt"):
        loaded = page.evaluate(LOAD_KEPT_GLB, [f"{url}?compress={compress}", gains])
        primitives = sorted(loaded["primitives"], key=lambda p: (p["mesh"], p["primitive"]))
        assert [(p["mesh"], p["primitive"]) for p in primitives] == [
            (m["mesh"], m["primitive"]) for m in mapped
        ]
        for got, entry in zip(primitives, mapped, strict=True):
            assert got["texture"] == [4, 4], compress
            world = np.asarray(got["world"]).reshape(-1, 3)
            assert np.abs(world - expected[entry["vertices"]]).max() <= side / 65535, compress
            attributes = doc["meshes"][entry["mesh"]]["primitives"][entry["primitive"]]["attributes"]
            uv = gltf_decode.accessor(doc, binary, attributes["TEXCOORD_0"])
            assert np.abs(np.asarray(got["uvs"]).reshape(-1, 2) - uv).max() <= 1 / 65535, compress
        sizes[compress] = loaded["bytes"]
    assert sizes["meshopt"] < sizes["quantize"] < sizes["none"]
    assert page.problems == []


VIEW_FIT = """() => {
  const view = document.getElementById("view").getBoundingClientRect();
  const canvas = document.querySelector("#scene");
  const box = canvas.getBoundingClientRect();
  const plot = document.getElementById("spectrum");
  return {
    view: [view.left, view.top, view.width, view.height],
    canvas: [box.left, box.top, box.width, box.height],
    buffer: [canvas.width, canvas.height],
    plot: [plot.getBoundingClientRect().width, plot.width],
    ratio: window.devicePixelRatio,
    scroll: [document.scrollingElement.scrollWidth, window.innerWidth,
             document.scrollingElement.scrollHeight, window.innerHeight],
  };
}"""


def view_of_the_mesh_alone(page) -> np.ndarray:
    """A screenshot of the 3D view with no toolbar, readout, labels, grid or gizmo in it, (h, w, 3)
    (the grid stays off afterwards)."""
    page.evaluate("""() => {
      for (const id of ["toolbar", "readout", "split-labels"]) document.getElementById(id).style.visibility = "hidden";
      const grid = document.getElementById("grid");
      if (grid.checked) grid.click();
    }""")
    page.wait_for_timeout(100)
    shot = np.asarray(Image.open(BytesIO(page.locator("#view").screenshot())).convert("RGB"), np.float64)
    page.evaluate("""() => {
      for (const id of ["toolbar", "readout", "split-labels"]) document.getElementById(id).style.visibility = "";
    }""")
    return shot


def assert_mesh_whole(shot: np.ndarray, where: str = "the view") -> None:
    """The mesh in ``shot`` (h, w, 3) is drawn whole (it touches no border) and centred, at a
    sensible size."""
    background = np.median(np.concatenate([shot[:4].reshape(-1, 3), shot[-4:].reshape(-1, 3)]), axis=0)
    ys, xs = np.nonzero(np.abs(shot - background).sum(axis=2) > 40)
    rows, cols = shot.shape[:2]
    assert 0.02 < len(xs) / (rows * cols) < 0.6, f"the mesh does not show at a sensible size in {where}"
    assert abs(xs.mean() / cols - 0.5) < 0.15 and abs(ys.mean() / rows - 0.5) < 0.15, (
        f"the mesh is off centre in {where}"
    )
    assert xs.min() > 0 and xs.max() < cols - 1 and ys.min() > 0 and ys.max() < rows - 1, (
        f"the mesh is cut off in {where}"
    )


def assert_view_fits(page) -> None:
    """The 3D canvas covers the view exactly, its buffer at the device's pixels, nothing scrolls,
    and the mesh is drawn whole in the middle of the view (not a zoomed corner of it)."""
    page.wait_for_timeout(300)  # a resize reaches the renderer on the next frame
    fit = page.evaluate(VIEW_FIT)
    assert fit["canvas"] == pytest.approx(fit["view"], abs=1), fit
    assert fit["buffer"] == [round(fit["view"][2] * fit["ratio"]), round(fit["view"][3] * fit["ratio"])], fit
    width, inner_width, height, inner_height = fit["scroll"]
    assert width <= inner_width and height <= inner_height, f"the page scrolls: {fit['scroll']}"
    assert_mesh_whole(view_of_the_mesh_alone(page))


@pytest.mark.parametrize("scale", [1, 2])
def test_the_view_fits_the_window_at_every_pixel_ratio_and_after_a_resize(browser, base_url, scale):
    page = open_page(browser, base_url, width=1000, height=860, scale=scale)
    try:
        page.set_input_files("#file", str(COW))
        wait_for(page, "!document.getElementById('decompose').disabled", timeout=60_000)
        assert_view_fits(page)
        page.set_viewport_size({"width": 1400, "height": 900})
        assert_view_fits(page)
        page.set_viewport_size({"width": 1000, "height": 700})  # the view shrinks again
        assert_view_fits(page)
        page.select_option("#method", "m3")
        page.fill('[data-name="steps"]', "4")
        page.click("#decompose")
        wait_for(page, "window.shapespectra.ready === true", timeout=120_000)
        css_width, buffer_width = page.evaluate(VIEW_FIT)["plot"]
        assert buffer_width == round(css_width * scale), (
            "the spectrum plot is not drawn at the device's pixels"
        )
        with page.expect_download() as download:
            page.click("#screenshot")
        png = Image.open(BytesIO(download.value.path().read_bytes()))
        view = page.evaluate(
            "[document.getElementById('view').clientWidth, document.getElementById('view').clientHeight]"
        )
        assert png.size == (round(view[0] * scale), round(view[1] * scale)), (
            "the screenshot is not at the device's pixels"
        )
        assert page.problems == []
    finally:
        page.context.close()


VISIBLE_SLIDER_ROWS = """() => {
  const sliders = document.getElementById("sliders").getBoundingClientRect();
  const result = document.getElementById("result-section").getBoundingClientRect();
  const row = document.querySelector("#sliders .slider").getBoundingClientRect().height;
  return (Math.min(sliders.bottom, result.top, window.innerHeight) - Math.max(sliders.top, 0)) / row;
}"""


@pytest.mark.parametrize("scale", [1, 2])
def test_the_form_the_halves_a_resize_and_the_curve_keep_what_matters_in_view(browser, base_url, api, scale):
    """At 1400x860 the Decompose button is on screen without scrolling; the split view shows the
    mesh whole in each half; after a resize to 900x700 the mesh is still whole and at least three
    band sliders show above the result; switching to the transfer curve keeps the preset's gains,
    its help in view above the sliders; the plot's text is legible and apart."""
    page = open_page(browser, base_url, width=1400, height=860, scale=scale)
    try:
        decompose = page.locator("#decompose").bounding_box()
        assert decompose["y"] + decompose["height"] <= 860, decompose
        decomposed_page(page)
        page.click("[data-preset=exaggerate]")
        page.select_option("#compare", "split")
        page.wait_for_timeout(300)
        shot = view_of_the_mesh_alone(page)
        half = shot.shape[1] // 2
        assert_mesh_whole(shot[:, : half - 2], "the split view's left half")
        assert_mesh_whole(shot[:, half + 2 :], "the split view's right half")
        page.select_option("#compare", "filtered")
        page.set_viewport_size({"width": 900, "height": 700})
        assert_view_fits(page)
        assert page.evaluate(VISIBLE_SLIDER_ROWS) >= 3
        preset = api.get(f"/v1/decompositions/{shown_dec_id(page)}").json()["presets"]["exaggerate"]
        asked = gains_replies(page)
        page.click("#mode-curve")
        assert curve_settled(page, asked) == preset and shown_gains(page) == preset
        help_box, sliders_box = (
            page.locator("#curve-help").bounding_box(),
            page.locator("#sliders").bounding_box(),
        )
        assert page.is_visible("#curve-help") and help_box["y"] + help_box["height"] <= sliders_box["y"]
        assert_plot_text_is_legible_and_apart(page)
        assert page.problems == []
    finally:
        page.context.close()


def test_a_second_upload_starts_afresh(page, api):
    page.set_input_files("#file", str(COW))
    wait_for(page, "!document.getElementById('decompose').disabled", timeout=60_000)
    page.select_option("#method", "m3")
    page.fill('[data-name="steps"]', "4")
    page.click("#decompose")
    wait_for(page, "window.shapespectra.ready === true", timeout=120_000)
    assert page.is_visible("#spectrum-section")

    homer = DATA / "homer.obj"
    page.set_input_files("#file", str(homer))
    wait_for(
        page, "document.getElementById('mesh-info').textContent.startsWith('homer.obj:')", timeout=60_000
    )
    wait_for(page, "!document.getElementById('decompose').disabled", timeout=60_000)
    assert page.text_content("#curl") == ""  # no decomposition to filter
    assert page.is_hidden("#spectrum-section") and page.is_hidden("#result-section")
    assert page.locator("#sliders input").count() == 0
    assert page.evaluate("window.shapespectra.positions()") is None  # the old result left the scene
    page.evaluate("window.shapespectra.setGains([0, 0, 0])")  # nothing to filter: no error either

    page.select_option("#method", "m3")
    page.fill('[data-name="steps"]', "4")
    page.click("#decompose")
    wait_for(page, "window.shapespectra.ready === true", timeout=120_000)
    # homer's id: the service answers an upload of it again with the same
    mesh_id = api.post("/v1/meshes", files={"file": (homer.name, homer.read_bytes())}).json()["id"]
    assert api.get(f"/v1/decompositions/{shown_dec_id(page)}").json()["mesh_id"] == mesh_id
    page.click("[data-preset=smooth]")
    with page.expect_download() as download:
        page.click("#download")
    assert download.value.suggested_filename == f"{mesh_id[:12]}-m3.glb"
    data = download.value.path().read_bytes()
    header = json.loads(data[20 : 20 + int.from_bytes(data[12:16], "little")])
    vertices = int(
        re.match(r"homer\.obj: ([\d,]+) vertices", page.inner_text("#mesh-info"))[1].replace(",", "")
    )
    assert header["accessors"][0]["count"] == vertices == len(positions(page))
    assert page.problems == []


def canvas_pixels(page) -> np.ndarray:
    return np.asarray(Image.open(BytesIO(page.locator("#scene").screenshot())).convert("RGB"), np.float64)


def decomposed_page(page, method="m3", path=COW, **params):
    page.set_input_files("#file", str(path))
    wait_for(page, "!document.getElementById('decompose').disabled", timeout=60_000)
    page.select_option("#method", method)
    for name, value in params.items():
        page.fill(f'[data-name="{name}"]', str(value))
    page.click("#decompose")
    wait_for(page, "window.shapespectra.ready === true", timeout=120_000)


OVERLAPS = """() => {
  const shown = (el) => el.offsetParent !== null && el.getClientRects().length > 0;
  const boxes = [...document.querySelectorAll("#toolbar > *, #readout, #legend, #split-labels span")]
    .filter(shown).map((el) => [el.id || el.textContent.trim().slice(0, 20), el.getBoundingClientRect()]);
  const clash = [];
  for (let i = 0; i < boxes.length; i++) for (let j = i + 1; j < boxes.length; j++) {
    const [a, r] = boxes[i], [b, q] = boxes[j];
    if (r.left < q.right && q.left < r.right && r.top < q.bottom && q.top < r.bottom) clash.push(`${a} / ${b}`);
  }
  const bar = [...document.querySelectorAll("#toolbar > *")].map((el) => el.getBoundingClientRect());
  const oneRow = Math.max(...bar.map((r) => r.top)) < Math.min(...bar.map((r) => r.bottom));
  return { clash, oneRow };
}"""


@pytest.mark.parametrize("scale", [1, 2])
def test_at_900_by_700_no_control_overlaps_another(browser, base_url, scale):
    """The view's toolbar on one row, and the split view's labels and the heat map's legend clear
    of the toolbar, the readout and each other."""
    page = open_page(browser, base_url, width=900, height=700, scale=scale)
    try:
        decomposed_page(page, steps=6)
        page.click("[data-preset=exaggerate]")
        for compare in ("filtered", "split", "heat"):
            page.select_option("#compare", compare)
            page.wait_for_timeout(100)
            layout = page.evaluate(OVERLAPS)
            assert layout == {"clash": [], "oneRow": True}, (compare, layout)
        assert page.problems == []
    finally:
        page.context.close()


def test_each_decomposition_has_its_own_history(page, api):
    """m3, Exaggerate, Smooth, then m1, then Undo: m1 starts a history of its own (Undo disabled,
    nothing of m3's gains put on m1's bands); a slider, a preset and Undo of m3 while m1 loads
    change nothing; no page error, no error box, one gain per band of the decomposition shown."""
    decomposed_page(page, steps=8)
    assert page.locator("#sliders input").count() == 7
    page.click("[data-preset=exaggerate]")
    page.click("[data-preset=smooth]")
    wait_for(page, "!document.getElementById('undo').disabled")
    m3_id = shown_dec_id(page)
    page.select_option("#method", "m1")
    page.fill('[data-name="steps"]', "12")
    page.click("#decompose")
    # while m1 is computed and loads: m3's slider, a preset and Undo
    slider = page.locator('#sliders input[data-band="2"]')
    slider.focus()
    page.keyboard.press("ArrowRight")
    page.click("[data-preset=enhance]")
    page.click("#undo", force=True)
    until(
        page,
        lambda: CURL.fullmatch(curl := page.text_content("#curl")) and m3_id not in curl,
        "m1's decomposition shown",
        timeout=120,
    )
    bands = len(api.get(f"/v1/decompositions/{shown_dec_id(page)}").json()["bands"])
    assert page.inner_text("#job-status").startswith(f"finished: {bands} bands")
    assert bands != 7 and page.locator("#sliders input").count() == bands
    assert page.is_disabled("#undo")
    assert shown_gains(page) == [1] * bands
    page.click("#undo", force=True)  # nothing to undo: nothing happens
    page.click("[data-preset=exaggerate]")
    page.click("#undo")
    page.wait_for_timeout(300)  # nothing arrives late: a fixed time, since nothing is awaited
    assert shown_gains(page) == [1] * bands
    assert page.is_hidden("#error"), page.inner_text("#error")
    assert page.problems == []


def test_every_view_mode_draws_something_of_its_own(browser, base_url, api):
    """Each shading and each comparison changes the picture; the heat map's legend states the
    largest distance from the original, which is the mesh's own; the readout counts the
    triangles. (At one pixel ratio: the picture at another is the view test's.)"""
    page = open_page(browser, base_url, width=1200, height=800)
    try:
        decomposed_page(page, steps=6)
        page.click("[data-preset=exaggerate]")
        page.wait_for_timeout(300)
        assert page.inner_text("#readout").startswith("5,804 triangles")
        shots = {}
        for shading in ("smooth", "flat", "wireframe", "studio"):
            page.select_option("#shading", shading)
            page.wait_for_timeout(200)
            shots[shading] = canvas_pixels(page)
        for shading in ("flat", "wireframe", "studio"):
            assert np.abs(shots[shading] - shots["smooth"]).mean() > 0.5, f"{shading} looks like smooth"
        page.select_option("#shading", "smooth")
        for compare in ("original", "split", "heat"):
            page.select_option("#compare", compare)
            page.wait_for_timeout(200)
            shots[compare] = canvas_pixels(page)
            assert np.abs(shots[compare] - shots["smooth"]).mean() > 0.5, f"{compare} looks like filtered"
        assert page.is_visible("#legend")
        allpass = np.asarray(
            api.post(
                f"/v1/decompositions/{shown_dec_id(page)}/filter?format=json",
                json=ALLPASS,
            ).json()["vertices"]
        )
        largest = np.linalg.norm(positions(page) - allpass, axis=1).max()
        assert page.evaluate("window.shapespectra.heatMax") == pytest.approx(largest, rel=1e-3)
        assert float(page.inner_text("#legend-max")) == pytest.approx(largest, rel=2e-3)
        page.select_option("#compare", "split")
        assert page.is_visible("#split-labels")
        before = canvas_pixels(page)
        page.click("#grid")  # off: no grid, no gizmo
        page.wait_for_timeout(200)
        assert np.abs(canvas_pixels(page) - before).mean() > 0.05
        page.click("#fit")
        ARTIFACTS.mkdir(exist_ok=True)
        page.select_option("#compare", "heat")
        page.screenshot(path=str(ARTIFACTS / "web-heat.png"))
        assert page.problems == []
    finally:
        page.context.close()


def assert_plot_text_is_legible_and_apart(page):
    """Every text of the spectrum plot (ticks, axis names, band numbers) lies inside it, none
    overlaps another, and its font is at least 11 CSS pixels."""
    texts = page.evaluate("window.shapespectra.plotText")
    size = page.evaluate("window.shapespectra.plotSize")  # the plot's own units: CSS pixels
    assert {t["text"] for t in texts} >= {"gain", "S(t)", "0", "3"}, texts
    for t in texts:
        assert 0 <= t["x0"] and t["x1"] <= size[0] and 0 <= t["y0"] and t["y1"] <= size[1], (t, size)
    for i, a in enumerate(texts):
        for b in texts[i + 1 :]:
            apart = a["x1"] <= b["x0"] or b["x1"] <= a["x0"] or a["y1"] <= b["y0"] or b["y1"] <= a["y0"]
            assert apart, (a, b)
    assert all(int(t["font"].split("px")[0]) >= 11 for t in texts), {t["font"] for t in texts}


def test_the_spectrum_plot_labels_never_overlap_and_its_tooltip_names_the_band(page):
    decomposed_page(page, method="m1", steps=65, bands=64)
    # the spectrum came into view, and 64 sliders scroll in their own list above a Download button
    # that stays on screen
    layout = page.evaluate("""() => {
      const box = (id) => document.getElementById(id).getBoundingClientRect();
      const list = document.getElementById("sliders");
      return {spectrum: box("spectrum").top, download: box("download").bottom, height: window.innerHeight,
              scrolls: list.scrollHeight > list.clientHeight};
    }""")
    assert 0 <= layout["spectrum"] < layout["height"] / 2 and layout["download"] <= layout["height"], layout
    assert layout["scrolls"], layout
    labels = sorted(page.evaluate("window.shapespectra.plotLabels"))
    assert 4 <= len(labels) < 64  # not every one of 64 fits in 290 px
    assert all(a[1] < b[0] for a, b in zip(labels, labels[1:], strict=False)), labels
    assert_plot_text_is_legible_and_apart(page)
    box = page.locator("#spectrum").bounding_box()
    before = page.locator("#spectrum").screenshot()
    page.check("#log-s")
    assert page.locator("#spectrum").screenshot() != before
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
    page.wait_for_selector("#tooltip", state="visible")
    text = page.inner_text("#tooltip")
    band = int(text.split(":")[0].split()[1])
    # the band's times as its slider's label gives them on hover
    t_range = page.get_attribute(f"#sliders .slider:nth-child({band + 1}) span", "title")
    assert t_range.startswith("t ") and " .. " in t_range
    assert text.startswith(f"band {band}: {t_range} ·"), text
    assert "energy" in text and "gain 1.00" in text
    page.mouse.move(box["x"] - 20, box["y"])
    page.wait_for_selector("#tooltip", state="hidden")
    assert page.problems == []


def test_five_hundred_slider_moves_do_not_drift_from_the_services_filter(page, api):
    """The page moves the vertices by (g_new - g_old) D_b for each change; after 500 random moves
    they are the service's re-filter of the gains they ended at, to 1e-5 of the mesh's size."""
    decomposed_page(page, steps=6)
    page.uncheck("#untangle")  # the bare recombination, as the service's with untangle off
    B = page.locator("#sliders input").count()
    rng = np.random.default_rng(7)
    moves = [[float(g) for g in rng.choice([1.0, rng.uniform(0, 3)], size=B)] for _ in range(500)]
    # each move recombines at once (only the frame that shows it is awaited): all 500 in one task
    page.evaluate("(moves) => Promise.all(moves.map((gains) => window.shapespectra.setGains(gains)))", moves)
    # a state read: the exact gains, which the sliders (0.05) and the curl command (1e-3) round
    gains = page.evaluate("window.shapespectra.state.gains")
    assert gains == moves[-1]
    dec_id = shown_dec_id(page)
    server = api.post(
        f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": gains, "untangle": False}
    ).json()
    want = np.asarray(server["vertices"])
    error = np.abs(positions(page) - want).max() / np.ptp(want, axis=0).max()
    assert error < 1e-5, error
    print(f"after 500 moves: {error:.2e} of the box from the service's filter")


def test_solo_undo_and_redo(page, api):
    decomposed_page(page, steps=6)
    dec_id = shown_dec_id(page)
    B = page.locator("#sliders input").count()
    presets = api.get(f"/v1/decompositions/{dec_id}").json()["presets"]
    page.click("[data-preset=smooth]")
    page.click("[data-preset=exaggerate]")
    assert shown_gains(page) == presets["exaggerate"]
    page.click("#undo")
    assert shown_gains(page) == presets["smooth"]
    page.keyboard.press("Control+z")
    assert shown_gains(page) == [1] * B and page.is_disabled("#undo")
    page.keyboard.press("Control+Shift+z")
    assert shown_gains(page) == presets["smooth"]
    page.click("#redo")
    assert shown_gains(page) == presets["exaggerate"]
    # solo band 2: the input with band 2 alone boosted (doubled at least), as the service
    # filters those gains, and the page says so
    page.click('#sliders button[data-band="2"]')
    alone = [1.0] * B
    alone[2] = max(presets["exaggerate"][2], 2.0)
    assert shown_gains(page) == alone
    assert "the input with band 2 alone boosted to 2.00" in page.inner_text("#solo-status")
    page.wait_for_timeout(100)
    server = np.asarray(
        api.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": alone}).json()["vertices"]
    )
    assert np.abs(positions(page) - server).max() < 1e-4 * np.ptp(server)
    page.click('#sliders button[data-band="2"]')  # again: back
    assert shown_gains(page) == presets["exaggerate"]
    assert page.is_hidden("#solo-status")
    assert page.problems == []


def recording_page(browser, base_url: str, query: str = ""):
    """:func:`open_page` at 1200 x 800, and the list of the URLs it requests from then on."""
    page = open_page(browser, base_url, 1200, 800, query=query)
    requested: list[str] = []
    page.on("request", lambda r: requested.append(r.url))
    return page.context, page, requested


def shows_the_service_filter(page, api, requested: list[str]) -> None:
    """The page's mesh becomes the service's re-filter of its gains (within meshopt's 16-bit
    steps of the box), fetched by the page itself at least twice."""
    dec_id, body = shown_curl(page)  # the gains as the page sends them
    want = np.asarray(
        api.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": body["gains"]}).json()[
            "vertices"
        ]
    )
    deadline = 50
    while deadline and np.abs(positions(page) - want).max() > 2e-3 * np.ptp(want):
        page.wait_for_timeout(100)
        deadline -= 1
    assert np.abs(positions(page) - want).max() < 2e-3 * np.ptp(want)
    assert sum("/filter?compress=meshopt" in url for url in requested) >= 2


@pytest.mark.meshopt
def test_a_mesh_over_the_band_budget_is_filtered_by_the_service(browser, base_url, api):
    """With the budget below the cow's bands (as a 1M-vertex mesh is below 64 MB) the page never
    downloads the bands and shows the service's re-filter of every change."""
    context, page, requested = recording_page(browser, base_url, "?bands_budget_mb=0.05")
    try:
        decomposed_page(page, steps=6)
        assert "over this page's budget of 0.05 MB" in page.inner_text("#bands-mode")
        assert not any("/bands?" in url or url.endswith("/bands") for url in requested), requested
        page.click("[data-preset=exaggerate]")
        wait_for(page, "window.shapespectra.latencies !== null && !document.hidden")
        shows_the_service_filter(page, api, requested)
        assert page.problems == []
    finally:
        context.close()


def test_ntv_is_offered_and_every_change_is_filtered_by_the_service(browser, base_url, api):
    """ntv's synthesis is its own (not a sum of bands): the page offers its parameters, never
    downloads bands and shows the service's re-filter of every change, whatever the budget."""
    context, page, requested = recording_page(browser, base_url)
    page.wait_for_selector("#method option[value=ntv]", state="attached")
    try:
        decomposed_page(page, method="ntv", components=4, iterations=30)
        assert "synthesis is its own" in page.inner_text("#bands-mode")
        assert not any("/bands?" in url or url.endswith("/bands") for url in requested), requested
        page.click("[data-preset=exaggerate]")
        shows_the_service_filter(page, api, requested)
        assert page.problems == []
    finally:
        context.close()


def test_the_up_axis_is_guessed_at_upload(page, tmp_path):
    import trimesh

    cone = tmp_path / "cone.obj"
    trimesh.creation.cone(radius=1.0, height=2.0, sections=48).export(cone)
    page.set_input_files("#file", str(cone))
    wait_for(page, "document.getElementById('mesh-info').textContent.startsWith('cone.obj:')", timeout=60_000)
    wait_for(page, "document.getElementById('z-up').checked", timeout=10_000)
    page.set_input_files("#file", str(COW))
    wait_for(page, "document.getElementById('mesh-info').textContent.startsWith('cow.obj:')", timeout=60_000)
    wait_for(page, "!document.getElementById('z-up').checked", timeout=10_000)
    assert page.problems == []


def test_a_textured_glb_is_shown_textured_and_downloaded_whole(page, api, tmp_path):
    """The page keeps an uploaded GLB's own materials (its texture) for the original and for a
    copy that follows the sliders, vertex by vertex as the service maps it; the download is the
    whole asset."""
    from tests.samples import textured_glb

    path = tmp_path / "ball.glb"
    path.write_bytes(textured_glb())
    decomposed_page(page, path=path, steps=6)
    assert page.evaluate(TEXTURED_MESHES) == 2
    page.click("[data-preset=exaggerate]")
    page.wait_for_timeout(200)
    # the ball's id: the service answers an upload of it again with the same
    mesh_id = api.post("/v1/meshes", files={"file": (path.name, path.read_bytes())}).json()["id"]
    mapped = api.get(f"/v1/meshes/{mesh_id}/asset-map").json()["primitives"]
    filtered = positions(page)
    copies = page.evaluate("window.shapespectra.assetPositions()")
    assert len(copies) == 2
    for entry, copy in zip(mapped, copies, strict=True):
        want = filtered[np.asarray(entry["vertices"])]
        assert np.abs(np.asarray(copy) - want).max() < 1e-5 * np.ptp(filtered)
    with page.expect_download() as download:
        page.click("#download")
    data = download.value.path().read_bytes()
    length = int.from_bytes(data[12:16], "little")
    gltf = json.loads(data[20 : 20 + length])
    assert gltf["materials"][0]["name"] == "painted" and len(gltf["images"]) == 1
    assert page.problems == []


# state reads: which of the scene's meshes have a texture, and in what array three.js holds their
# positions, are seen in the canvas only as pixels
TEXTURED_MESHES = """(() => {
  let maps = 0;
  window.shapespectra.state.gltf.scene.traverse((n) => n.isMesh && n.material.map && maps++);
  return maps;
})()"""
POSITION_ARRAYS = """(() => {
  const kinds = [];
  window.shapespectra.state.gltf.scene.traverse((n) => {
    if (!n.isMesh) return;
    const position = n.geometry.attributes.position;
    kinds.push((position.isInterleavedBufferAttribute ? position.data.array : position.array).constructor.name);
  });
  return kinds;
})()"""


@pytest.mark.meshopt
def test_a_large_textured_glb_is_shown_compressed_and_its_copy_follows_the_sliders(
    browser, base_url, api, tmp_path
):
    """Over the page's large-mesh size the original comes as a meshopt GLB; for a kept GLB that is
    the upload itself compressed (quantised positions and normals), and the textured copy still
    follows the sliders vertex for vertex; over the bands budget too, the service's re-filters
    are the bare shape (every primitive of it, not the asset's first)."""
    from tests.samples import textured_glb

    path = tmp_path / "ball.glb"
    path.write_bytes(textured_glb())
    for query, remote in (
        ("large_mesh_vertices=10", False),
        ("large_mesh_vertices=10&bands_budget_mb=0.001", True),
    ):
        page = open_page(browser, base_url, query=f"?{query}")
        try:
            decomposed_page(page, path=path, steps=6)
            assert page.evaluate(TEXTURED_MESHES) == 2
            assert page.evaluate(POSITION_ARRAYS) == ["Uint16Array"] * 2  # the kept GLB, quantised
            said = "each change is filtered by the service" if remote else "every change is recombined here"
            assert said in page.inner_text("#bands-mode")
            page.click("[data-preset=exaggerate]")
            page.wait_for_timeout(200)
            mesh_id = api.post("/v1/meshes", files={"file": (path.name, path.read_bytes())}).json()["id"]
            dec_id, gains = shown_dec_id(page), shown_gains(page)
            filtered = positions(page)
            want = np.asarray(
                api.post(
                    f"/v1/decompositions/{dec_id}/filter?format=json&asset=false", json={"gains": gains}
                ).json()["vertices"]
            )
            side = np.ptp(want, axis=0).max()
            if remote:  # the service's bare re-filter, every vertex of it
                wait_for(page, "window.shapespectra.shown >= 2", timeout=30_000)
                filtered = positions(page)
                assert (
                    filtered.shape == want.shape
                    and np.abs(filtered - want).max() <= side / 65535 + 2e-3 * side
                )
            else:
                mapped = api.get(f"/v1/meshes/{mesh_id}/asset-map").json()["primitives"]
                copies = page.evaluate("window.shapespectra.assetPositions()")
                assert len(copies) == 2
                for entry, copy in zip(mapped, copies, strict=True):
                    assert (
                        np.abs(np.asarray(copy) - filtered[np.asarray(entry["vertices"])]).max() < 1e-5 * side
                    )
            assert page.problems == []
        finally:
            page.context.close()


def test_a_zipped_asset_is_offered_picked_and_downloaded_as_a_zip(page, tmp_path):
    """The file picker offers every format the service reads (zip too); a zipped OBJ with its
    materials is kept, so the curl command and the Download both name a zip, as the service
    answers one."""
    import io
    import zipfile

    from shapespectra.formats import READERS as FORMATS
    from tests.samples import textured_obj

    accept = page.get_attribute("#file", "accept")
    assert sorted(accept.split(",")) == sorted(f".{fmt}" for fmt in FORMATS), accept
    obj, mtl, png = textured_obj()
    path = tmp_path / "ball.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("ball.obj", obj)
        archive.writestr("ball.mtl", mtl)
        archive.writestr("ball.png", png)
    decomposed_page(page, path=path, steps=6)
    assert page.text_content("#curl").endswith("-o filtered.zip")
    with page.expect_download() as download:
        page.click("#download")
    assert download.value.suggested_filename.endswith(".zip")
    names = zipfile.ZipFile(io.BytesIO(download.value.path().read_bytes())).namelist()
    assert sorted(names) == ["ball.mtl", "ball.obj", "ball.png"], names
    assert page.problems == []


def test_a_scene_of_several_meshes_can_be_decomposed_each_on_its_own(page, api, tmp_path):
    """The choice shows for a scene of several meshes and a method that takes it; checked, the
    page's decomposition is the service's parts=each one (its filtered shape is that one's)."""
    from tests.samples import scene_glb

    path = tmp_path / "scene.glb"
    path.write_bytes(scene_glb())
    page.set_input_files("#file", str(path))
    wait_for(page, "!document.getElementById('decompose').disabled", timeout=60_000)
    assert page.is_visible("#parts-row")
    page.select_option("#method", "lb")
    assert not page.is_visible("#parts-row")
    page.select_option("#method", "m3")
    assert page.is_visible("#parts-row")
    page.check("#each-mesh")
    page.fill('[data-name="steps"]', "6")
    page.click("#decompose")
    wait_for(page, "window.shapespectra.ready === true", timeout=120_000)
    dec = api.get(f"/v1/decompositions/{shown_dec_id(page)}").json()
    assert dec["parts"] == "each"
    page.click("[data-preset=exaggerate]")
    page.wait_for_timeout(300)
    gains = shown_gains(page)
    served = api.post(f"/v1/decompositions/{dec['id']}/filter?format=json&asset=false", json={"gains": gains})
    want = np.asarray(served.json()["vertices"])
    assert np.abs(positions(page) - want).max() < 1e-4 * np.ptp(want, axis=0).max()
    page.set_input_files("#file", str(COW))
    wait_for(page, "document.getElementById('mesh-info').textContent.startsWith('cow.obj:')", timeout=60_000)
    assert not page.is_visible("#parts-row")
    assert page.problems == []


def test_the_view_shows_the_untangled_mesh_the_download_gets(page, api):
    """Smooth on the cow with naive TV turns faces over; the page shows what /filter returns (its
    recombination with the service's untangling on top), says how many faces it untangled, and
    with the box unchecked shows and downloads the raw recombination."""
    decomposed_page(page, method="naive", steps=16)
    dec_id = shown_dec_id(page)
    page.click("[data-preset=smooth]")
    # the one untangling asked for (every gain was 1 before: nothing to untangle), said on the page
    until(page, lambda: page.inner_text("#untangle-status").startswith("untangled "), "the untangling shown")
    gains = shown_gains(page)
    untangled = api.post(f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": gains})
    found = int(untangled.headers["x-untangled"].split(";")[0].split("=")[1])
    assert found > 0 and page.evaluate("window.shapespectra.untangled.faces_found") == found
    assert f"untangled {found:,} faces" in page.inner_text("#untangle-status")
    want = np.asarray(untangled.json()["vertices"])
    shown = positions(page)
    assert np.abs(shown - want).max() < 1e-4 * np.ptp(want)

    raw = np.asarray(
        api.post(
            f"/v1/decompositions/{dec_id}/filter?format=json", json={"gains": gains, "untangle": False}
        ).json()["vertices"]
    )
    assert np.abs(raw - want).max() > 1e-3 * np.ptp(want)  # untangling moved something
    page.uncheck("#untangle")
    wait_for(page, "window.shapespectra.untangled === null")
    assert np.abs(positions(page) - raw).max() < 1e-4 * np.ptp(raw)
    assert '"untangle":false' in page.text_content("#curl")
    assert page.inner_text("#untangle-status") == ""
    assert page.problems == []
