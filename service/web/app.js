// ShapeSpectra web front end: upload, decompose on the service's workers, shape the spectrum,
// see the result live. Every rule comes from the service: the methods and their forms
// (/v1/methods), the presets and the time axis (the decomposition), the gains a transfer curve
// implies (POST .../gains). Slider moves recombine the bands here, in the browser, from one
// download of GET .../bands: V = allpass + sum_b (g_b - 1) D_b, the same for every method
// (shapespectra/bands.py). The server's re-filter is used for downloads.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";

const $ = (id) => document.getElementById(id);
const GAIN_MAX = 3;

const state = {
  methods: null,
  mesh: null, // {id, vertices, faces, ...}
  dec: null, // GET /v1/decompositions/{id} body, finished
  displacements: null, // D_b per band, Float32Array (vertices x 3)
  gains: [],
  curve: null, // [{x: axis(t), h}] control points of H(t)
  mode: "sliders",
  serverSeq: 0,
  curveSeq: 0,
};
// Exposed for tests and for measuring: the filtered mesh and the slider-to-frame latencies.
window.shapespectra = {
  state,
  latencies: [],
  ready: false,
  positions: () => filteredMesh?.geometry.attributes.position.array,
  setGains: (gains) => setGains(gains),
  curveTransfer: () => curveTransfer(),
};

// ---------------------------------------------------------------- errors and the API --------

function showError(message) {
  $("error-text").textContent = message;
  $("error").hidden = false;
}
$("error-close").onclick = () => ($("error").hidden = true);
window.addEventListener("unhandledrejection", (e) => showError(String(e.reason?.message || e.reason)));

// With API_KEYS set on the service, /v1 needs a key: asked for once, kept in this browser.
const KEY_STORE = "shapespectra-api-key";
const authHeaders = () => (localStorage.getItem(KEY_STORE) ? { Authorization: `Bearer ${localStorage.getItem(KEY_STORE)}` } : {});

async function api(path, options = {}, retried = false) {
  let response;
  try {
    response = await fetch(path, { ...options, headers: { ...(options.headers || {}), ...authHeaders() } });
  } catch (err) {
    throw new Error(`cannot reach the service (${err.message})`);
  }
  if (response.status === 401 && !retried) {
    const key = window.prompt("This service needs an API key:");
    if (key) {
      localStorage.setItem(KEY_STORE, key.trim());
      return api(path, options, true);
    }
  }
  if (!response.ok) {
    let detail = response.statusText;
    try {
      detail = (await response.json()).detail ?? detail;
    } catch {
      /* not JSON */
    }
    throw new Error(`${response.status}: ${typeof detail === "string" ? detail : JSON.stringify(detail)}`);
  }
  return response;
}

// ---------------------------------------------------------------- the 3D view ---------------

const view = $("view");
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setClearColor(0xe3e7ec);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;
scene.add(new THREE.HemisphereLight(0xffffff, 0x445566, 1.2));
const keyLight = new THREE.DirectionalLight(0xffffff, 1.6);
keyLight.position.set(1, 1.5, 2);
camera.add(keyLight);
scene.add(camera);
const material = new THREE.MeshStandardMaterial({ color: 0xb9c4cf, roughness: 0.55, metalness: 0.05, side: THREE.DoubleSide });
const originalMaterial = new THREE.MeshStandardMaterial({ color: 0xd8b48a, roughness: 0.6, side: THREE.DoubleSide });
let originalMesh = null;
let filteredMesh = null;
let frameWaiters = [];

// The canvas fills the view by CSS (style.css); its drawing buffer is the view's size times the
// device pixel ratio, set again whenever the view's size or the ratio changes (a window moved to
// another screen, a zoom).
function resize() {
  const { clientWidth: w, clientHeight: h } = view;
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  drawSpectrum();
}
new ResizeObserver(resize).observe(view);
window.addEventListener("resize", resize);

function animate() {
  controls.update();
  renderer.render(scene, camera);
  const waiters = frameWaiters;
  frameWaiters = [];
  waiters.forEach((resolve) => resolve(performance.now()));
  requestAnimationFrame(animate);
}
requestAnimationFrame(animate);
const nextFrame = () => new Promise((resolve) => frameWaiters.push(resolve));

function frame(object) {
  const sphere = new THREE.Box3().setFromObject(object).getBoundingSphere(new THREE.Sphere());
  // the narrower of the two angles of view: a tall, narrow view must fit the width too
  const half = Math.min(THREE.MathUtils.degToRad(camera.fov / 2), Math.atan(Math.tan(THREE.MathUtils.degToRad(camera.fov / 2)) * camera.aspect));
  const distance = sphere.radius / Math.sin(half) * 1.1;
  controls.target.copy(sphere.center);
  camera.position.copy(sphere.center).add(new THREE.Vector3(0.35, 0.25, 1).normalize().multiplyScalar(distance));
  camera.near = distance / 100;
  camera.far = distance * 10;
  camera.updateProjectionMatrix();
  controls.update();
}

function showOriginal(flag) {
  if (originalMesh) originalMesh.visible = flag || !filteredMesh;
  if (filteredMesh) filteredMesh.visible = !flag;
}
$("show-original").onchange = (e) => showOriginal(e.target.checked);

// glTF is Y-up; many scans are Z-up. The meshes sit in one group that this turns.
const shapes = new THREE.Group();
scene.add(shapes);
$("z-up").onchange = (e) => {
  shapes.rotation.x = e.target.checked ? -Math.PI / 2 : 0;
  shapes.updateMatrixWorld(true);
  frame(shapes);
};

async function loadOriginal(meshId) {
  const gltf = await new GLTFLoader().setRequestHeader(authHeaders()).loadAsync(`/v1/meshes/${meshId}/file?format=glb`);
  if (originalMesh) shapes.remove(originalMesh);
  if (filteredMesh) shapes.remove(filteredMesh);
  filteredMesh = null;
  originalMesh = gltf.scene;
  originalMesh.traverse((node) => {
    if (node.isMesh) node.material = originalMaterial;
  });
  shapes.add(originalMesh);
  frame(shapes);
}

// ---------------------------------------------------------------- 1. mesh upload ------------

// A new mesh drops everything of the last one: its decomposition, bands, gains, curve, plot,
// sliders and result; replies still on their way for it are ignored (the sequence numbers).
function forgetDecomposition() {
  state.dec = null;
  state.displacements = null;
  state.gains = [];
  state.curve = null;
  state.serverSeq++;
  state.curveSeq++;
  window.shapespectra.ready = false;
  if (filteredMesh) {
    shapes.remove(filteredMesh);
    filteredMesh.geometry.dispose();
    filteredMesh = null;
  }
  $("sliders").innerHTML = "";
  $("spectrum-section").hidden = true;
  $("result-section").hidden = true;
  $("job-status").textContent = "";
  $("latency").textContent = "";
  $("curl").textContent = "";
  $("progress").hidden = true;
  setMode("sliders");
}

async function upload(file) {
  $("error").hidden = true;
  forgetDecomposition();
  state.mesh = null;
  $("decompose").disabled = true;
  $("mesh-info").textContent = `uploading ${file.name} (${(file.size / 1e6).toFixed(1)} MB)...`;
  const form = new FormData();
  form.append("file", file, file.name);
  try {
    const mesh = await (await api("/v1/meshes", { method: "POST", body: form })).json();
    state.mesh = mesh;
    const cleaned = Object.entries(mesh.cleaned).map(([step, count]) => `${step.replaceAll("_", " ")}: ${count}`);
    $("mesh-info").textContent = `${file.name}: ${mesh.vertices.toLocaleString()} vertices, ${mesh.faces.toLocaleString()} faces, `
      + `${mesh.components} component(s)${cleaned.length ? "; cleaned: " + cleaned.join(", ") : ""}`;
    $("decompose").disabled = false;
    await loadOriginal(mesh.id);
  } catch (err) {
    $("mesh-info").textContent = "";
    showError(`Upload failed: ${err.message}`);
  }
}
$("file").onchange = (e) => e.target.files[0] && upload(e.target.files[0]);
const drop = $("drop");
drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
drop.addEventListener("dragleave", () => drop.classList.remove("over"));
drop.addEventListener("drop", (e) => {
  e.preventDefault();
  drop.classList.remove("over");
  if (e.dataTransfer.files[0]) upload(e.dataTransfer.files[0]);
});

// ---------------------------------------------------------------- 2. method and params -------

function renderParams() {
  const method = $("method").value;
  const spec = state.methods[method];
  $("method-help").textContent = spec.description;
  const box = $("params");
  box.innerHTML = "";
  for (const name of spec.form) {
    const p = spec.params[name];
    if (!p) continue;
    const div = document.createElement("div");
    div.className = "param";
    const enumValues = p.enum || (p.anyOf || []).flatMap((a) => a.enum || []);
    const input = enumValues.length ? document.createElement("select") : document.createElement("input");
    if (enumValues.length) {
      for (const v of enumValues) input.append(new Option(String(v), String(v), false, v === p.default));
    } else {
      input.type = "number";
      input.step = "any";
      input.placeholder = p.default === null ? "default" : String(p.default);
      if (p.default !== null && p.default !== undefined) input.value = String(p.default);
    }
    input.dataset.name = name;
    input.dataset.integer = String(p.type === "integer" || (p.anyOf || []).some((a) => a.type === "integer"));
    div.innerHTML = `<label>${name}</label>`;
    div.querySelector("label").append(input);
    const help = document.createElement("div");
    help.className = "help";
    help.textContent = p.description || "";
    div.append(help);
    box.append(div);
  }
}

function readParams() {
  const params = {};
  for (const input of $("params").querySelectorAll("[data-name]")) {
    if (input.value === "") continue;
    const value = Number(input.value);
    params[input.dataset.name] = input.dataset.integer === "true" ? Math.round(value) : value;
  }
  return params;
}

async function decompose() {
  $("error").hidden = true;
  $("decompose").disabled = true;
  $("progress").hidden = false;
  $("progress-bar").style.width = "0%";
  const method = $("method").value;
  const mesh = state.mesh;
  try {
    let body = await (await api("/v1/decompositions", {
      method: "POST",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ mesh_id: state.mesh.id, method, params: readParams() }),
    })).json();
    const started = performance.now();
    while (body.status === "queued" || body.status === "running") {
      $("job-status").textContent = `${body.status}... ${Math.round(100 * body.progress)}% (${((performance.now() - started) / 1000).toFixed(1)} s)`;
      $("progress-bar").style.width = `${100 * body.progress}%`;
      await new Promise((r) => setTimeout(r, 250));
      body = await (await api(`/v1/decompositions/${body.id}`)).json();
      if (state.mesh !== mesh) return; // another mesh was uploaded meanwhile
    }
    if (body.status !== "finished") throw new Error(`the decomposition ${body.status}${body.error ? ": " + body.error : ""}`);
    $("progress-bar").style.width = "100%";
    $("job-status").textContent = `finished: ${body.bands.length} bands${body.stop_reason ? " (" + body.stop_reason + ")" : ""}`;
    await loadBands(body);
  } catch (err) {
    $("job-status").textContent = "";
    showError(`Decomposition failed: ${err.message}`);
  } finally {
    $("decompose").disabled = !state.mesh;
  }
}
$("decompose").onclick = decompose;

// ---------------------------------------------------------------- bands and recombination ----

async function loadBands(dec) {
  const buffer = await (await api(`/v1/decompositions/${dec.id}/bands`)).arrayBuffer();
  const L = dec.layout;
  const size = L.vertices * 3;
  const expected = 4 * (size * (1 + L.bands) + L.faces * 3);
  if (buffer.byteLength !== expected) throw new Error(`bands payload has ${buffer.byteLength} bytes, expected ${expected}`);
  const positions = Float32Array.from(new Float32Array(buffer, 0, size)); // the all-pass shape, moved in place
  state.displacements = Array.from({ length: L.bands }, (_, b) => new Float32Array(buffer, 4 * size * (1 + b), size));
  const faces = new Uint32Array(buffer, 4 * size * (1 + L.bands), L.faces * 3);
  state.dec = dec;
  state.gains = new Array(L.bands).fill(1);

  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.BufferAttribute(positions, 3));
  geometry.setIndex(new THREE.BufferAttribute(faces, 1));
  if (filteredMesh) shapes.remove(filteredMesh);
  filteredMesh = new THREE.Mesh(geometry, material);
  shapes.add(filteredMesh);
  positionsChanged();
  if (!originalMesh) frame(shapes);
  showOriginal($("show-original").checked);
  initCurve();
  buildSliders();
  drawSpectrum();
  $("spectrum-section").hidden = false;
  $("result-section").hidden = false;
  updateCurl();
  window.shapespectra.ready = true;
}

function positionsChanged() {
  const geometry = filteredMesh.geometry;
  geometry.attributes.position.needsUpdate = true;
  geometry.computeVertexNormals();
  geometry.computeBoundingSphere();
}

// Set new gains: the vertices move by (g_new - g_old) D_b for each changed band only.
async function setGains(gains, source = "program") {
  if (!filteredMesh || !state.dec) return;
  const started = performance.now();
  const V = filteredMesh.geometry.attributes.position.array;
  let changed = 0;
  gains.forEach((g, b) => {
    const delta = g - state.gains[b];
    if (delta === 0) return;
    const D = state.displacements[b];
    for (let i = 0; i < V.length; i++) V[i] += delta * D[i];
    state.gains[b] = g;
    changed++;
  });
  if (!changed) return;
  positionsChanged();
  syncSliders();
  drawSpectrum();
  updateCurl();
  const shown = await nextFrame();
  const latency = shown - started;
  if (source === "slider") {
    window.shapespectra.latencies.push(latency);
    $("latency").textContent = `slider to frame: ${latency.toFixed(1)} ms (${state.dec.layout.vertices.toLocaleString()} vertices)`;
  }
}

// ---------------------------------------------------------------- 3. sliders, presets, curve -

function buildSliders() {
  const box = $("sliders");
  box.innerHTML = "";
  state.dec.bands.forEach((band, b) => {
    const row = document.createElement("div");
    row.className = "slider";
    row.innerHTML = `<span title="t ${band.t_start.toPrecision(3)} .. ${band.t_end.toPrecision(3)}">band ${b}</span>`
      + `<input type="range" min="0" max="${GAIN_MAX}" step="0.05" value="1" data-band="${b}" aria-label="gain of band ${b}">`
      + `<output>1.00</output>`;
    row.querySelector("input").addEventListener("input", (e) => {
      const gains = state.gains.slice();
      gains[b] = Number(e.target.value);
      setMode("sliders");
      setGains(gains, "slider");
    });
    box.append(row);
  });
}

function syncSliders() {
  for (const input of $("sliders").querySelectorAll("input")) {
    const g = state.gains[Number(input.dataset.band)];
    input.value = String(g);
    input.nextElementSibling.textContent = g.toFixed(2);
  }
}

// The presets are the service's (shapespectra.filters.PRESETS); reset is every gain at 1.
for (const button of document.querySelectorAll("[data-preset]")) {
  button.onclick = () => {
    setMode("sliders");
    const name = button.dataset.preset;
    setGains(name === "reset" ? state.gains.map(() => 1) : state.dec.presets[name]);
  };
}

function setMode(mode) {
  state.mode = mode;
  $("mode-sliders").classList.toggle("active", mode === "sliders");
  $("mode-curve").classList.toggle("active", mode === "curve");
  $("curve-help").hidden = mode !== "curve";
  drawSpectrum();
}
$("mode-sliders").onclick = () => setMode("sliders");
$("mode-curve").onclick = () => {
  setMode("curve");
  applyCurve();
};

const logScale = () => state.dec.spectrum.time_axis === "log";
const axis = (t) => (logScale() ? Math.log(t) : t);
const fromAxis = (x) => (logScale() ? Math.exp(x) : x);

function initCurve() {
  const t = state.dec.spectrum.t;
  const lo = axis(t[0]);
  const hi = Math.max(axis(t[t.length - 1]), lo + 1e-6 * Math.max(Math.abs(lo), 1)); // one step: still increasing
  state.curve = Array.from({ length: 6 }, (_, i) => ({ x: lo + ((hi - lo) * i) / 5, h: 1 }));
}

// H(t) through the control points, straight on the plot's axis; the gains it implies are the
// service's rule (the mean of H over each band's steps), asked for as the curve moves: a reply
// that a newer request has overtaken is dropped.
function curveTransfer() {
  const points = state.curve.map((p) => [fromAxis(p.x), Math.round(p.h * 1000) / 1000]);
  return { kind: "piecewise", points, log_t: logScale() };
}

async function applyCurve(source = "program") {
  const seq = ++state.curveSeq;
  const response = await api(`/v1/decompositions/${state.dec.id}/gains`, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: JSON.stringify({ transfer: curveTransfer() }),
  });
  const { gains } = await response.json();
  if (seq === state.curveSeq && state.mode === "curve") await setGains(gains, source);
}

// ---------------------------------------------------------------- the spectrum plot ----------

const canvas = $("spectrum");
const ctx = canvas.getContext("2d");
const PAD = { l: 8, r: 8, t: 14, b: 18 };
// The plot is drawn in CSS pixels (its size in style.css); its buffer has the device's pixels.
const PLOT = { w: canvas.width, h: canvas.height };

function fitPlotToDevice() {
  const ratio = window.devicePixelRatio || 1;
  if (canvas.width !== Math.round(PLOT.w * ratio) || canvas.height !== Math.round(PLOT.h * ratio)) {
    canvas.width = Math.round(PLOT.w * ratio);
    canvas.height = Math.round(PLOT.h * ratio);
  }
  ctx.setTransform(canvas.width / PLOT.w, 0, 0, canvas.height / PLOT.h, 0, 0);
}

function plotGeometry() {
  const t = state.dec.spectrum.t;
  const xs = t.map(axis);
  const span = xs.length > 1 ? (xs[xs.length - 1] - xs[0]) / (xs.length - 1) : 1;
  const x0 = xs[0] - span / 2;
  const x1 = xs[xs.length - 1] + span / 2;
  const w = PLOT.w - PAD.l - PAD.r;
  const h = PLOT.h - PAD.t - PAD.b;
  return {
    xs, span, w, h,
    px: (x) => PAD.l + ((x - x0) / (x1 - x0)) * w,
    fromPx: (p) => x0 + ((p - PAD.l) / w) * (x1 - x0),
    pyS: (s, max) => PAD.t + h - (s / max) * h,
    pyH: (g) => PAD.t + h - (g / GAIN_MAX) * h,
    fromPyH: (p) => Math.min(GAIN_MAX, Math.max(0, ((PAD.t + h - p) / h) * GAIN_MAX)),
  };
}

function drawSpectrum() {
  if (!state.dec) return;
  fitPlotToDevice();
  const { spectrum, bands } = state.dec;
  const G = plotGeometry();
  const S = spectrum.S;
  const max = Math.max(...S) || 1;
  ctx.clearRect(0, 0, PLOT.w, PLOT.h);
  bands.forEach((band, b) => {
    const left = G.px(axis(band.t_start) - G.span / 2);
    const right = G.px(axis(band.t_end) + G.span / 2);
    ctx.fillStyle = b % 2 ? "rgba(221,132,82,0.16)" : "rgba(76,114,176,0.16)";
    ctx.fillRect(left, PAD.t, right - left, G.h);
    // the band's gain as a bar top
    ctx.strokeStyle = "rgba(43,108,176,0.9)";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(left + 1, G.pyH(state.gains[b]));
    ctx.lineTo(right - 1, G.pyH(state.gains[b]));
    ctx.stroke();
    if (bands.length <= 24) {
      ctx.fillStyle = "#5b6573";
      ctx.font = "9px sans-serif";
      ctx.textAlign = "center";
      ctx.fillText(String(b), (left + right) / 2, PAD.t - 3);
    }
  });
  ctx.strokeStyle = "#222";
  ctx.lineWidth = 1.3;
  ctx.beginPath();
  G.xs.forEach((x, k) => (k ? ctx.lineTo(G.px(x), G.pyS(S[k], max)) : ctx.moveTo(G.px(x), G.pyS(S[k], max))));
  ctx.stroke();
  ctx.fillStyle = "#5b6573";
  ctx.font = "10px sans-serif";
  ctx.textAlign = "left";
  ctx.fillText(`t ${spectrum.t[0].toPrecision(2)}`, PAD.l, PLOT.h - 4);
  ctx.textAlign = "right";
  ctx.fillText(`${spectrum.t[spectrum.t.length - 1].toPrecision(2)}${logScale() ? " (log)" : ""}`, PLOT.w - PAD.r, PLOT.h - 4);
  if (state.mode === "curve") {
    ctx.strokeStyle = "#c0392b";
    ctx.lineWidth = 2;
    ctx.beginPath();
    state.curve.forEach((p, i) => (i ? ctx.lineTo(G.px(p.x), G.pyH(p.h)) : ctx.moveTo(G.px(p.x), G.pyH(p.h))));
    ctx.stroke();
    ctx.fillStyle = "#c0392b";
    for (const p of state.curve) {
      ctx.beginPath();
      ctx.arc(G.px(p.x), G.pyH(p.h), 5, 0, 2 * Math.PI);
      ctx.fill();
    }
  }
}

let dragging = null;
canvas.addEventListener("pointerdown", (e) => {
  if (state.mode !== "curve") return;
  const G = plotGeometry();
  const r = canvas.getBoundingClientRect();
  const x = ((e.clientX - r.left) * PLOT.w) / r.width;
  const y = ((e.clientY - r.top) * PLOT.h) / r.height;
  let best = null;
  state.curve.forEach((p, i) => {
    const d = Math.hypot(G.px(p.x) - x, G.pyH(p.h) - y);
    if (d < 14 && (!best || d < best.d)) best = { i, d };
  });
  if (best) {
    dragging = best.i;
    canvas.setPointerCapture(e.pointerId);
  }
});
canvas.addEventListener("pointermove", (e) => {
  if (dragging === null) return;
  const G = plotGeometry();
  const r = canvas.getBoundingClientRect();
  state.curve[dragging].h = G.fromPyH(((e.clientY - r.top) * PLOT.h) / r.height);
  drawSpectrum();
  applyCurve("slider");
});
canvas.addEventListener("pointerup", () => (dragging = null));

// Page coordinates of curve point i (for tests and tools driving the page).
window.shapespectra.curvePoint = (i) => {
  const G = plotGeometry();
  const r = canvas.getBoundingClientRect();
  const p = state.curve[i];
  return [r.left + (G.px(p.x) * r.width) / PLOT.w, r.top + (G.pyH(p.h) * r.height) / PLOT.h];
};

// ---------------------------------------------------------------- 4. download and curl -------

function filterBody() {
  return JSON.stringify({ gains: state.gains.map((g) => Math.round(g * 1000) / 1000) });
}

function updateCurl() {
  if (!state.dec) return;
  $("curl").textContent = `curl -X POST ${location.origin}/v1/decompositions/${state.dec.id}/filter `
    + `-H 'content-type: application/json' -d '${filterBody()}' -o filtered.glb`;
}

$("download").onclick = async () => {
  const seq = ++state.serverSeq; // a stale response never overwrites a newer one
  try {
    const response = await api(`/v1/decompositions/${state.dec.id}/filter`, {
      method: "POST",
      headers: { "content-type": "application/json" },
      body: filterBody(),
    });
    const blob = await response.blob();
    if (seq !== state.serverSeq) return;
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = `${(state.mesh?.id || "mesh").slice(0, 12)}-${state.dec.method}.glb`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  } catch (err) {
    showError(`Download failed: ${err.message}`);
  }
};

$("copy-curl").onclick = async () => {
  const text = $("curl").textContent;
  try {
    await navigator.clipboard.writeText(text);
    $("copy-curl").textContent = "Copied";
  } catch {
    const range = document.createRange(); // no clipboard (plain http): select it for Ctrl-C
    range.selectNodeContents($("curl"));
    getSelection().removeAllRanges();
    getSelection().addRange(range);
    $("copy-curl").textContent = "Selected: press Ctrl-C";
  }
  setTimeout(() => ($("copy-curl").textContent = "Copy curl command"), 2000);
};

// ---------------------------------------------------------------- start -----------------------

async function start() {
  try {
    state.methods = await (await api("/v1/methods")).json();
  } catch (err) {
    showError(`The service does not answer: ${err.message}`);
    return;
  }
  for (const [name, spec] of Object.entries(state.methods)) {
    $("method").append(new Option(`${name}: ${spec.description.split(":")[0]}`, name));
  }
  $("method").onchange = renderParams;
  renderParams();
}
start();
