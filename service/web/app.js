// ShapeSpectra web front end: upload, decompose on the service's workers, shape the spectrum,
// see the result live. Every rule comes from the service: the methods and their forms
// (/v1/methods), the presets and the time axis (the decomposition), the gains a transfer curve
// implies (POST .../gains), the up axis (the upload's guess). Slider moves recombine the bands
// here, in the browser, from one download of GET .../bands?encoding=int16: V = allpass +
// sum_b (g_b - 1) D_b, the same for every method (shapespectra/bands.py; the int16 layout is
// shapespectra/compact.py's, exact to 1e-3 of an edge for every gain the sliders offer). Bands
// that would exceed BANDS_BUDGET_MB are not downloaded: the service re-filters every change
// instead. The server's re-filter is used for downloads.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "three/addons/libs/meshopt_decoder.module.js";
import { RoomEnvironment } from "three/addons/environments/RoomEnvironment.js";
import { ViewHelper } from "three/addons/helpers/ViewHelper.js";

const $ = (id) => document.getElementById(id);
// The largest gain the sliders offer: the service's (layout.gain_range, shapespectra.compact's
// GAIN_RANGE), over which its int16 bands keep their error bound; set from each decomposition.
let GAIN_MAX = 3;
const BANDS_BUDGET_MB = Number(new URLSearchParams(location.search).get("bands_budget_mb") || 64);
// Uploads over this many vertices are shown from a meshopt GLB (?large_mesh_vertices= changes it).
const LARGE_MESH_VERTICES = Number(new URLSearchParams(location.search).get("large_mesh_vertices") || 200000);
MeshoptDecoder.useWorkers(2); // meshopt GLBs decode in web workers, not in the page's thread
const loader = () => new GLTFLoader().setRequestHeader(authHeaders()).setMeshoptDecoder(MeshoptDecoder);

const state = {
  methods: null,
  mesh: null, // {id, vertices, faces, ...}
  dec: null, // GET /v1/decompositions/{id} body, finished
  displacements: null, // D_b per band, Float32Array (vertices x 3); null when the service re-filters
  allpass: null, // the all-pass (= input) vertices, Float32Array
  remote: false, // bands over the budget: every change is filtered by the service
  gains: [],
  undo: [], // earlier gain vectors (each edit pushes the one before it)
  redo: [],
  solo: null, // the band shown alone over the base, or null
  soloGains: null, // the gains before solo
  curve: null, // [{x: axis(t), h}] control points of H(t)
  mode: "sliders",
  serverSeq: 0,
  curveSeq: 0,
  recombined: null, // allpass + sum (g_b - 1) D_b here, Float32Array; what is shown is this untangled
  untangleSeq: 0,
};
// Exposed for tests and for measuring: the filtered mesh and the slider-to-frame latencies.
window.shapespectra = {
  heatMax: 0,
  shown: 0, // filtered meshes received from the service (remote mode)
  state,
  latencies: [],
  ready: false,
  untangled: null, // the last untangling shown: {faces_found, faces_left, vertices} (what /filter does)
  positions: null, // set below: the filtered vertices
  assetPositions: () => { // the textured copy's world positions, per primitive (tests)
    if (!assetCopy) return null;
    assetCopy.updateMatrixWorld(true);
    const inverse = assetCopy.matrixWorld.clone().invert();
    return assetCopy.userData.targets.map(({ node }) => {
      const m = node.matrixWorld.clone().premultiply(inverse);
      const a = node.geometry.attributes.position;
      const p = new THREE.Vector3();
      return Array.from({ length: a.count }, (_, i) => p.fromBufferAttribute(a, i).applyMatrix4(m).toArray());
    });
  },
  setGains: (gains) => setGains(gains),
  curveTransfer: () => curveTransfer(),
  plotLabels: [], // the band labels drawn on the plot, [x0, x1] in CSS px
  plotText: [], // every text of the plot: {text, x0, x1, y0, y1} in CSS px
  frameMs: 0,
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
renderer.autoClear = false; // the split view and the axis gizmo draw into one frame
renderer.domElement.id = "scene";
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;
const hemisphere = new THREE.HemisphereLight(0xffffff, 0x445566, 1.2);
scene.add(hemisphere);
const keyLight = new THREE.DirectionalLight(0xffffff, 1.6);
keyLight.position.set(1, 1.5, 2);
camera.add(keyLight);
scene.add(camera);
// The studio environment light, built when first chosen: rendering it takes seconds in software
// rendering (headless, or a machine without a GPU), where the page is otherwise ready in one.
let studio = null;
const studioLight = () => (studio ??= new THREE.PMREMGenerator(renderer).fromScene(new RoomEnvironment(), 0.04).texture);
const material = new THREE.MeshStandardMaterial({ color: 0xb9c4cf, roughness: 0.55, metalness: 0.05, side: THREE.DoubleSide });
const originalMaterial = new THREE.MeshStandardMaterial({ color: 0xd8b48a, roughness: 0.6, side: THREE.DoubleSide });
const heatMaterial = new THREE.MeshStandardMaterial({ vertexColors: true, roughness: 0.7, side: THREE.DoubleSide });
let originalMesh = null; // the uploaded mesh (a glTF scene)
let assetCopy = null; // a textured copy of an uploaded GLB that follows the filtered mesh
const assetMaterials = [];
let filteredMesh = null;
let grid = null;
const gizmo = new ViewHelper(camera, renderer.domElement);
let frameWaiters = [];

// The canvas fills the view by CSS (style.css); its drawing buffer is the view's size times the
// device pixel ratio, set again whenever the view's size or the ratio changes (a window moved to
// another screen, a zoom).
// The camera keeps what it framed when the view's shape changes (a resize, the split view's
// halves): its distance scales with the distance that fits a sphere at the new aspect, so the
// mesh fills the view as much as before, the user's own zoom included.
function resize() {
  const { clientWidth: w, clientHeight: h } = view;
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(w, h, false);
  const aspect = (compareMode() === "split" ? w / 2 : w) / Math.max(h, 1);
  if (w > 0 && h > 0 && aspect !== camera.aspect) {
    const ratio = fitDistance(1, aspect) / fitDistance(1, camera.aspect);
    camera.position.sub(controls.target).multiplyScalar(ratio).add(controls.target);
    camera.near *= ratio;
    camera.far *= ratio;
    camera.aspect = aspect;
    controls.update();
  }
  camera.updateProjectionMatrix();
  drawSpectrum();
  requestRender();
}

// How far the camera stands to see a sphere of ``radius`` whole at ``aspect`` (width over height):
// by the narrower of the two angles of view, so that a tall, narrow view fits the width too.
function fitDistance(radius, aspect) {
  const vertical = THREE.MathUtils.degToRad(camera.fov / 2);
  const half = Math.min(vertical, Math.atan(Math.tan(vertical) * aspect));
  return (radius / Math.sin(half)) * 1.1;
}
new ResizeObserver(resize).observe(view);
window.addEventListener("resize", resize);

const compareMode = () => $("compare").value;

// One frame: the filtered mesh (or the original, or both side by side), then the gizmo.
function render() {
  const { clientWidth: w, clientHeight: h } = view;
  renderer.setScissorTest(false);
  renderer.clear();
  const mode = compareMode();
  const textured = assetCopy !== null && mode !== "heat";
  if (assetCopy) assetCopy.visible = false;
  const showResult = (flag) => {
    if (filteredMesh) filteredMesh.visible = flag && !textured;
    if (assetCopy) assetCopy.visible = flag && textured;
  };
  if (mode === "split" && originalMesh && filteredMesh) {
    renderer.setScissorTest(true);
    for (const [x, showFiltered] of [[0, false], [w / 2, true]]) {
      originalMesh.visible = !showFiltered;
      showResult(showFiltered);
      renderer.setViewport(x, 0, w / 2, h);
      renderer.setScissor(x, 0, w / 2, h);
      renderer.render(scene, camera);
    }
    renderer.setScissorTest(false);
  } else {
    if (originalMesh) originalMesh.visible = mode === "original" || !filteredMesh;
    showResult(mode !== "original");
    renderer.setViewport(0, 0, w, h);
    renderer.render(scene, camera);
  }
  renderer.setViewport(0, 0, w, h);
  if ($("grid").checked) gizmo.render(renderer);
}

// Frames are drawn when something changed (the camera, a mesh, a mode), not continuously: an idle
// page costs nothing, and a large mesh on a slow renderer does not queue frame after frame in
// front of everything else the page has to do.
let needsRender = true;
const requestRender = () => (needsRender = true);
controls.addEventListener("change", requestRender);
function animate() {
  if (gizmo.animating) {
    gizmo.update(1 / 60);
    needsRender = true;
  }
  controls.update(); // damping: "change" events while the camera still glides
  if (needsRender) {
    needsRender = false;
    const started = performance.now();
    render();
    const ms = performance.now() - started;
    window.shapespectra.frameMs = window.shapespectra.frameMs ? 0.8 * window.shapespectra.frameMs + 0.2 * ms : ms;
    const waiters = frameWaiters;
    frameWaiters = [];
    waiters.forEach((resolve) => resolve(performance.now()));
  }
  requestAnimationFrame(animate);
}
requestAnimationFrame(animate);
const nextFrame = () => new Promise((resolve) => {
  frameWaiters.push(resolve);
  requestRender();
});
setInterval(() => {
  const mesh = filteredMesh || originalMesh?.getObjectByProperty("isMesh", true);
  const triangles = mesh ? mesh.geometry.index.count / 3 : 0;
  $("readout").textContent = mesh
    ? `${triangles.toLocaleString()} triangles · ${window.shapespectra.frameMs.toFixed(1)} ms to draw`
    : "";
}, 500);
renderer.domElement.addEventListener("pointerup", (e) => gizmo.handleClick(e) && requestRender());

function frame(object) {
  const sphere = new THREE.Box3().setFromObject(object).getBoundingSphere(new THREE.Sphere());
  const distance = fitDistance(sphere.radius, camera.aspect);
  controls.target.copy(sphere.center);
  gizmo.center.copy(sphere.center);
  camera.up.set(0, 1, 0);
  camera.position.copy(sphere.center).add(new THREE.Vector3(0.35, 0.25, 1).normalize().multiplyScalar(distance));
  camera.near = distance / 100;
  camera.far = distance * 10;
  camera.updateProjectionMatrix();
  controls.update();
  placeGrid(object);
}
$("fit").onclick = () => frame(shapes);

// A ground grid under the mesh, on the plane the up axis stands on.
function placeGrid(object) {
  if (grid) scene.remove(grid);
  const box = new THREE.Box3().setFromObject(object);
  if (box.isEmpty()) return;
  const size = box.getSize(new THREE.Vector3());
  const extent = 1.6 * Math.max(size.x, size.z, 1e-9);
  grid = new THREE.GridHelper(extent, 16, 0x8a94a3, 0xbcc3cc);
  grid.position.set((box.min.x + box.max.x) / 2, box.min.y, (box.min.z + box.max.z) / 2);
  grid.visible = $("grid").checked;
  scene.add(grid);
  requestRender();
}
$("grid").onchange = (e) => {
  if (grid) grid.visible = e.target.checked;
  requestRender();
};

// Shading: smooth or flat normals, a wireframe, or a studio environment light (RoomEnvironment).
function applyShading() {
  const mode = $("shading").value;
  scene.environment = mode === "studio" ? studioLight() : null;
  hemisphere.intensity = mode === "studio" ? 0.3 : 1.2;
  for (const m of [material, originalMaterial, heatMaterial, ...assetMaterials]) {
    m.flatShading = mode === "flat";
    m.wireframe = mode === "wireframe";
    if (assetMaterials.includes(m)) {
      m.needsUpdate = true;
      continue; // an asset's own materials keep their metalness and roughness
    }
    m.metalness = mode === "studio" ? 0.35 : 0.05;
    m.roughness = mode === "studio" ? 0.3 : 0.55;
    m.needsUpdate = true;
  }
  requestRender();
}
$("shading").onchange = applyShading;

function applyCompare() {
  const heat = compareMode() === "heat";
  if (filteredMesh) filteredMesh.material = heat ? heatMaterial : material;
  $("legend").hidden = !heat || !state.allpass;
  if (heat && !state.allpass && filteredMesh) showError("The heat map needs the bands, which this mesh is too large to download.");
  $("split-labels").hidden = compareMode() !== "split";
  resize();
  if (heat) paintHeat();
}
$("compare").onchange = applyCompare;

// The heat map: each vertex coloured by its distance from the original (the all-pass shape,
// which is the input), on a blue-to-yellow scale from 0 to the largest distance.
const HEAT = [[0.05, 0.1, 0.45], [0.1, 0.45, 0.75], [0.2, 0.7, 0.45], [0.95, 0.85, 0.2], [0.85, 0.25, 0.15]];
function heatColour(x) {
  const f = Math.min(Math.max(x, 0), 1) * (HEAT.length - 1);
  const i = Math.min(Math.floor(f), HEAT.length - 2);
  const t = f - i;
  return HEAT[i].map((c, k) => c + t * (HEAT[i + 1][k] - c));
}
function paintHeat() {
  if (!filteredMesh || !state.allpass || compareMode() !== "heat") return;
  const V = filteredMesh.geometry.attributes.position.array;
  const V0 = state.allpass;
  const n = V.length / 3;
  const distance = new Float32Array(n);
  let max = 0;
  for (let i = 0; i < n; i++) {
    const dx = V[3 * i] - V0[3 * i], dy = V[3 * i + 1] - V0[3 * i + 1], dz = V[3 * i + 2] - V0[3 * i + 2];
    distance[i] = Math.hypot(dx, dy, dz);
    if (distance[i] > max) max = distance[i];
  }
  let colours = filteredMesh.geometry.getAttribute("color");
  if (!colours || colours.count !== n) {
    colours = new THREE.BufferAttribute(new Float32Array(3 * n), 3);
    filteredMesh.geometry.setAttribute("color", colours);
  }
  for (let i = 0; i < n; i++) colours.array.set(heatColour(max ? distance[i] / max : 0), 3 * i);
  colours.needsUpdate = true;
  requestRender();
  $("legend-max").textContent = max.toPrecision(3);
  $("legend-note").textContent = `distance from the original, mesh units (${(max / state.meanEdge).toFixed(2)} mean edges at most)`;
  window.shapespectra.heatMax = max;
  const bar = $("legend-bar").getContext("2d");
  for (let x = 0; x < 160; x++) {
    const [r, g, b] = heatColour(x / 159);
    bar.fillStyle = `rgb(${255 * r},${255 * g},${255 * b})`;
    bar.fillRect(x, 0, 1, 10);
  }
}

$("screenshot").onclick = () => {
  render(); // the drawing buffer is kept only until the frame is shown: read it in the same task
  renderer.domElement.toBlob((blob) => {
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = `shapespectra-${(state.mesh?.id || "view").slice(0, 12)}.png`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  }, "image/png");
};

// The meshes sit in one group that turns a Z-up mesh to three.js's Y-up.
const shapes = new THREE.Group();
scene.add(shapes);
function setZUp(flag) {
  $("z-up").checked = flag;
  shapes.rotation.x = flag ? -Math.PI / 2 : 0;
  shapes.updateMatrixWorld(true);
  frame(shapes);
}
$("z-up").onchange = (e) => setZUp(e.target.checked);

function meanEdge(positions, index) {
  let total = 0;
  const step = Math.max(1, Math.floor(index.length / 3 / 20000)) * 3; // a sample of faces is enough
  let count = 0;
  for (let f = 0; f < index.length; f += step) {
    for (let k = 0; k < 3; k++) {
      const a = 3 * index[f + k], b = 3 * index[f + ((k + 1) % 3)];
      total += Math.hypot(positions[a] - positions[b], positions[a + 1] - positions[b + 1], positions[a + 2] - positions[b + 2]);
      count++;
    }
  }
  return count ? total / count : 1;
}

async function loadOriginal(mesh) {
  // a quarter of the bytes for large meshes (quantised positions, which only the view needs)
  const compress = mesh.vertices > LARGE_MESH_VERTICES ? "meshopt" : "none";
  const gltf = await loader().loadAsync(`/v1/meshes/${mesh.id}/file?format=glb&compress=${compress}`);
  if (state.mesh !== mesh) return; // another upload overtook this one
  if (originalMesh) shapes.remove(originalMesh);
  originalMesh = gltf.scene;
  state.gltf = gltf;
  // a kept GLB came back as itself: its own materials (OBJ and PLY assets are shown as geometry)
  state.assetKept = Boolean(mesh.report.asset?.kept) && mesh.report.asset.format === "glb";
  assetMaterials.length = 0;
  originalMesh.traverse((node) => {
    if (!node.isMesh) return;
    if (state.assetKept) assetMaterials.push(node.material);
    else node.material = originalMaterial;
  });
  applyShading();
  shapes.add(originalMesh);
  setZUp(mesh.up_axis === "z");
  requestRender();
}

// ---------------------------------------------------------------- 1. mesh upload ------------

// A new mesh drops everything of the last one: its decomposition, bands, gains, curve, plot,
// sliders and result; replies still on their way for it are ignored (the sequence numbers).
function forgetDecomposition() {
  state.dec = null;
  state.displacements = null;
  state.allpass = null;
  state.remote = false;
  if (assetCopy) shapes.remove(assetCopy);
  assetCopy = null;
  state.gains = [];
  state.undo = [];
  state.redo = [];
  state.solo = null;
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
  $("bands-mode").textContent = "";
  $("compare").value = "filtered";
  applyCompare();
  setMode("sliders");
}

async function upload(file) {
  $("error").hidden = true;
  forgetDecomposition();
  state.mesh = null;
  showParts();
  if (originalMesh) shapes.remove(originalMesh);
  originalMesh = null;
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
    showParts();
    await loadOriginal(mesh);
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
  showParts();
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
    // one row a parameter (name | value); its description on hover and below the form on focus,
    // so that the Decompose button stays in view
    const label = document.createElement("label");
    label.textContent = name;
    label.title = p.description || "";
    input.title = label.title;
    input.id = `param-${name}`;
    label.htmlFor = input.id;
    div.append(label, input);
    const explain = () => ($("param-help").textContent = `${name}: ${p.description || ""}`);
    input.addEventListener("focus", explain);
    div.addEventListener("mouseenter", explain);
    box.append(div);
  }
  $("param-help").textContent = "";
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

// "each mesh on its own": offered for a scene of several meshes and a method that takes it
// (the service's mesh.scene_meshes and methods[...].parts)
function showParts() {
  const spec = state.methods[$("method").value];
  $("parts-row").hidden = !(state.mesh && state.mesh.scene_meshes > 1 && spec && spec.parts.includes("each"));
}

function chosenParts() {
  return !$("parts-row").hidden && $("each-mesh").checked ? "each" : "together";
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
      body: JSON.stringify({ mesh_id: state.mesh.id, method, params: readParams(), parts: chosenParts() }),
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

// The bands' largest size (all float32, which the int16 layout never exceeds), in bytes.
const bandsBytes = (L) => 4 * (3 * L.vertices * (1 + L.bands) + L.bands + 3 * L.faces);

async function loadBands(dec) {
  const L = dec.layout;
  GAIN_MAX = L.gain_range[1];
  state.dec = dec;
  state.gains = new Array(L.bands).fill(1);
  state.untangleSeq++; // an untangling asked for the decomposition before is not shown on this one
  showUntangled(null);
  state.remote = bandsBytes(L) > BANDS_BUDGET_MB * 1e6;
  let filtered;
  if (state.remote) {
    // Too large to recombine here: the service re-filters every change (meshopt GLB).
    filtered = await fetchFiltered(state.gains);
    $("bands-mode").textContent = `The bands would be ${(bandsBytes(L) / 1e6).toFixed(0)} MB, over this page's budget of `
      + `${BANDS_BUDGET_MB} MB: each change is filtered by the service instead (slower; the heat map needs the bands).`;
  } else {
    const buffer = await (await api(`/v1/decompositions/${dec.id}/bands?encoding=int16`)).arrayBuffer();
    const { allpass, displacements, faces } = decodeBands(buffer, L);
    state.allpass = allpass;
    state.recombined = Float32Array.from(allpass);
    state.displacements = displacements;
    state.meanEdge = meanEdge(allpass, faces);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(Float32Array.from(allpass), 3)); // moved in place
    geometry.setIndex(new THREE.BufferAttribute(faces, 1));
    filtered = { geometry, matrix: new THREE.Matrix4() };
    $("bands-mode").textContent = `bands downloaded once (${(buffer.byteLength / 1e6).toFixed(1)} MB): every change is recombined here`;
  }
  if (filteredMesh) shapes.remove(filteredMesh);
  filteredMesh = null;
  showFiltered(filtered);
  shapes.add(filteredMesh);
  if (!state.remote && state.assetKept) await copyAsset(state.mesh);
  if (!state.remote) positionsChanged();
  if (!originalMesh) frame(shapes);
  initCurve();
  buildSliders();
  drawSpectrum();
  $("spectrum-section").hidden = false;
  $("result-section").hidden = false;
  applyCompare();
  updateCurl();
  updateHistoryButtons();
  showTheBands();
  window.shapespectra.ready = true;
}

// The spectrum and the sliders in view above the result (which stays on screen): the panel
// scrolled to its end, where sections 3 and 4 are; again after a window resize that hid the
// sliders behind the result.
function showTheBands() {
  const panel = $("panel");
  panel.scrollTop = panel.scrollHeight;
}
window.addEventListener("resize", () => {
  if ($("result-section").hidden) return;
  const sliders = $("sliders").getBoundingClientRect();
  const result = $("result-section").getBoundingClientRect();
  const visible = Math.min(sliders.bottom, result.top) - Math.max(sliders.top, 0);
  if (visible < Math.min(3 * 26, sliders.height)) showTheBands();
});

// GET .../bands?encoding=int16 (shapespectra/compact.py): all-pass float32, one float32 scale
// per band (0: the band is float32), each band int16 padded to 4 bytes or float32, the faces.
function decodeBands(buffer, L) {
  const size = 3 * L.vertices;
  const allpass = new Float32Array(buffer, 0, size);
  const scales = new Float32Array(buffer, 4 * size, L.bands);
  let offset = 4 * (size + L.bands);
  const displacements = [];
  for (let b = 0; b < L.bands; b++) {
    if (scales[b] > 0) {
      const q = new Int16Array(buffer, offset, size);
      const D = new Float32Array(size);
      for (let i = 0; i < size; i++) D[i] = q[i] * scales[b];
      displacements.push(D);
      offset += 2 * size + ((2 * size) % 4);
    } else {
      displacements.push(new Float32Array(buffer, offset, size));
      offset += 4 * size;
    }
  }
  if (offset + 12 * L.faces !== buffer.byteLength) throw new Error(`bands payload has ${buffer.byteLength} bytes, expected ${offset + 12 * L.faces}`);
  return { allpass, displacements, faces: new Uint32Array(buffer, offset, 3 * L.faces) };
}

// The service's re-filter of `gains` (remote mode and nothing else): the meshopt GLB's mesh, its
// quantised positions and normals as they came (no pass over the vertices here: a 1M-vertex
// mesh must not hold the tab) and the node transform that scales them back. Bare geometry
// (asset=false): one mesh of the whole shape, even for a kept upload of several primitives.
async function fetchFiltered(gains) {
  const response = await api(`/v1/decompositions/${state.dec.id}/filter?compress=meshopt&asset=false`, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: JSON.stringify({ gains: gains.map((g) => Math.round(g * 1000) / 1000), untangle: $("untangle").checked }),
  });
  const [found, left, moved] = (response.headers.get("x-untangled") || "").match(/\d+/g) || [0, 0, 0];
  showUntangled({ faces_found: +found, faces_left: +left, vertices: { length: +moved } });
  const gltf = await loader().parseAsync(await response.arrayBuffer(), "");
  gltf.scene.updateMatrixWorld(true);
  const mesh = gltf.scene.getObjectByProperty("isMesh", true);
  return { geometry: mesh.geometry, matrix: mesh.matrixWorld.clone() };
}

function showFiltered({ geometry, matrix }) {
  if (filteredMesh) {
    filteredMesh.geometry.dispose();
    filteredMesh.geometry = geometry;
  } else {
    filteredMesh = new THREE.Mesh(geometry, material);
  }
  filteredMesh.matrixAutoUpdate = false;
  filteredMesh.matrix.copy(matrix);
  filteredMesh.matrixWorldNeedsUpdate = true;
  window.shapespectra.shown++;
  requestRender();
}

// The filtered vertices in the mesh's units (the tests' and tools' view; dequantised on request).
window.shapespectra.positions = () => {
  if (!filteredMesh) return undefined;
  const position = filteredMesh.geometry.attributes.position;
  if (!state.remote) return position.array;
  const out = new Float32Array(3 * position.count);
  const p = new THREE.Vector3();
  for (let i = 0; i < position.count; i++) p.fromBufferAttribute(position, i).applyMatrix4(filteredMesh.matrix).toArray(out, 3 * i);
  return out;
};

// A textured copy of the uploaded GLB: each of its vertices follows the cleaned vertex the service
// maps it to (GET /v1/meshes/{id}/asset-map), in its node's own space, so UV seams stay closed.
async function copyAsset(mesh) {
  const { primitives } = await (await api(`/v1/meshes/${mesh.id}/asset-map`)).json();
  if (state.mesh !== mesh || !state.gltf) return;
  const copy = state.gltf.scene.clone(true);
  const originals = [];
  state.gltf.scene.traverse((node) => node.isMesh && originals.push(node));
  const copies = [];
  copy.traverse((node) => node.isMesh && copies.push(node));
  copy.updateMatrixWorld(true);
  const rootInverse = copy.matrixWorld.clone().invert();
  assetCopy = copy;
  assetCopy.userData.targets = primitives.flatMap((entry) => {
    const at = originals.findIndex((node) => {
      const link = state.gltf.parser.associations.get(node);
      return link && link.meshes === entry.mesh && link.primitives === entry.primitive;
    });
    if (at < 0) return [];
    const node = copies[at];
    node.geometry = node.geometry.clone();
    floatAttributes(node.geometry, ["position", "normal"]);
    const toLocal = node.matrixWorld.clone().premultiply(rootInverse).invert();
    return [{ node, where: Int32Array.from(entry.vertices), toLocal, normalMatrix: new THREE.Matrix3().setFromMatrix4(toLocal).invert().transpose() }];
  });
  shapes.add(assetCopy);
}

// Quantised attributes (a compressed download: uint16 positions on the node's grid, int8
// normals) as float32 ones of the same values, which moved vertices can be written into.
function floatAttributes(geometry, names) {
  for (const name of names) {
    const a = geometry.getAttribute(name);
    if (!a || a.array instanceof Float32Array) continue;
    const floats = new Float32Array(a.count * a.itemSize);
    for (let i = 0; i < a.count; i++) for (let k = 0; k < a.itemSize; k++) floats[i * a.itemSize + k] = a.getComponent(i, k);
    geometry.setAttribute(name, new THREE.BufferAttribute(floats, a.itemSize));
  }
}

function moveAsset() {
  if (!assetCopy) return;
  const V = filteredMesh.geometry.attributes.position.array;
  const N = filteredMesh.geometry.attributes.normal.array;
  const p = new THREE.Vector3();
  const n = new THREE.Vector3();
  for (const { node, where, toLocal, normalMatrix } of assetCopy.userData.targets) {
    const position = node.geometry.attributes.position;
    const normal = node.geometry.attributes.normal;
    for (let i = 0; i < where.length; i++) {
      const j = 3 * where[i];
      if (j < 0) continue;
      p.set(V[j], V[j + 1], V[j + 2]).applyMatrix4(toLocal);
      position.setXYZ(i, p.x, p.y, p.z);
      if (normal) {
        n.set(N[j], N[j + 1], N[j + 2]).applyMatrix3(normalMatrix).normalize();
        normal.setXYZ(i, n.x, n.y, n.z);
      }
    }
    position.needsUpdate = true;
    if (normal) normal.needsUpdate = true;
    node.geometry.computeBoundingSphere();
  }
}

function positionsChanged() {
  const geometry = filteredMesh.geometry;
  geometry.attributes.position.needsUpdate = true;
  geometry.computeVertexNormals();
  geometry.computeBoundingSphere();
  moveAsset();
  paintHeat();
  requestRender();
}

// Set new gains: the vertices move by (g_new - g_old) D_b for each changed band only (in remote
// mode the service filters them, the newest request winning). `record`: the edit's kind for
// undo (false: not an edit); edits of one kind less than a second apart are one step of undo.
const MERGE_MS = 1000;
let remoteBusy = false;
let remoteNext = null;
async function setGains(gains, source = "program", record = "program") {
  if (!filteredMesh || !state.dec) return;
  gains = gains.map((g) => Math.min(GAIN_MAX, Math.max(0, g)));
  if (gains.every((g, b) => g === state.gains[b])) return;
  const started = performance.now();
  if (record) {
    if (state.solo !== null) endSolo(false);
    const now = performance.now();
    if (!(record === state.lastEdit && now - state.lastEditAt < MERGE_MS)) state.undo.push(state.gains.slice());
    state.lastEdit = record;
    state.lastEditAt = now;
    state.redo = [];
  }
  if (state.remote) {
    state.gains = gains.slice();
    syncSliders();
    drawSpectrum();
    updateCurl();
    updateHistoryButtons();
    remoteNext = gains.slice();
    if (remoteBusy) return;
    remoteBusy = true;
    try {
      while (remoteNext) {
        const asked = remoteNext;
        remoteNext = null;
        const dec = state.dec;
        const filtered = await fetchFiltered(asked);
        if (dec !== state.dec || !filteredMesh) return; // another mesh meanwhile
        showFiltered(filtered);
      }
    } finally {
      remoteBusy = false;
    }
  } else {
    const V = state.recombined;
    gains.forEach((g, b) => {
      const delta = g - state.gains[b];
      if (delta === 0) return;
      const D = state.displacements[b];
      for (let i = 0; i < V.length; i++) V[i] += delta * D[i];
      state.gains[b] = g;
    });
    filteredMesh.geometry.attributes.position.array.set(V);
    positionsChanged();
    scheduleUntangle();
    syncSliders();
    drawSpectrum();
    updateCurl();
    updateHistoryButtons();
  }
  const shown = await nextFrame();
  const latency = shown - started;
  if (source === "slider") {
    window.shapespectra.latencies.push(latency);
    $("latency").textContent = `slider to frame: ${latency.toFixed(1)} ms (${state.dec.layout.vertices.toLocaleString()} vertices${state.remote ? ", filtered by the service" : ""})`;
  }
}

// Untangling (shapespectra/untangle.py, in the service: one rule for the view and the download):
// where the filter turns the surface over, the service fades it out. The page recombines the bands
// itself, then asks POST .../untangle which vertices that moves and shows them where /filter puts
// them; a newer change while it is asked wins.
const UNTANGLE_WAIT_MS = 80;
let untangleTimer = null;
function scheduleUntangle() {
  clearTimeout(untangleTimer);
  const seq = ++state.untangleSeq;
  if (!$("untangle").checked || state.gains.every((g) => g === 1)) {
    showUntangled(null);
    return;
  }
  const dec = state.dec;
  untangleTimer = setTimeout(async () => {
    try {
      const response = await api(`/v1/decompositions/${dec.id}/untangle`, {
        method: "POST",
        headers: { "content-type": "application/json" },
        body: filterBody(),
      });
      const body = await response.json();
      if (seq !== state.untangleSeq || dec !== state.dec || !filteredMesh || state.remote) return;
      const V = filteredMesh.geometry.attributes.position.array;
      body.vertices.forEach((v, k) => V.set(body.positions[k], 3 * v));
      positionsChanged();
      showUntangled(body);
    } catch (err) {
      if (seq === state.untangleSeq) showError(`Untangling failed: ${err.message}`);
    }
  }, UNTANGLE_WAIT_MS);
}

function showUntangled(body) {
  window.shapespectra.untangled = body && { faces_found: body.faces_found, faces_left: body.faces_left, vertices: body.vertices.length };
  $("untangle-status").textContent = !body || !body.faces_found ? ""
    : `untangled ${body.faces_found.toLocaleString()} faces the filter turned over (${body.vertices.length.toLocaleString()} vertices moved`
      + `${body.faces_left ? `, ${body.faces_left.toLocaleString()} left` : ""})`;
  window.shapespectra.untangleShown = state.untangleSeq;
}

$("untangle").onchange = () => {
  updateCurl();
  if (!filteredMesh || !state.dec) return;
  if (state.remote) {
    const dec = state.dec;
    fetchFiltered(state.gains).then((filtered) => dec === state.dec && showFiltered(filtered));
    return;
  }
  filteredMesh.geometry.attributes.position.array.set(state.recombined);
  positionsChanged();
  scheduleUntangle();
};

// Undo and redo of gain edits (sliders, presets, the curve); solo is a view, not an edit.
function updateHistoryButtons() {
  $("undo").disabled = !state.undo.length;
  $("redo").disabled = !state.redo.length;
}
// one step back (from undo to redo) or forward (from redo to undo)
function travel(from, to) {
  if (!from.length) return;
  if (state.solo !== null) endSolo(false);
  to.push(state.gains.slice());
  setGains(from.pop(), "program", false);
  updateHistoryButtons();
}
const undo = () => travel(state.undo, state.redo);
const redo = () => travel(state.redo, state.undo);
$("undo").onclick = undo;
$("redo").onclick = redo;
window.addEventListener("keydown", (e) => {
  if (!(e.ctrlKey || e.metaKey) || e.key.toLowerCase() !== "z" || e.target.matches("input[type=number], input[type=text]")) return;
  e.preventDefault();
  if (e.shiftKey) redo();
  else undo();
});

// Solo: only band b's contribution over the base (every other gain 0, b's as it was, 1 at least).
function solo(b) {
  if (state.solo === b) return endSolo(true);
  if (state.solo === null) state.soloGains = state.gains.slice();
  state.solo = b;
  const gains = state.gains.map(() => 0);
  gains[b] = Math.max(state.soloGains[b], 1);
  setGains(gains, "program", false);
  syncSolo();
}
function endSolo(restore) {
  const gains = state.soloGains;
  state.solo = null;
  state.soloGains = null;
  syncSolo();
  if (restore) setGains(gains, "program", false);
}
function syncSolo() {
  for (const button of $("sliders").querySelectorAll("button")) button.classList.toggle("on", Number(button.dataset.band) === state.solo);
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
      + `<output>1.00</output><button data-band="${b}" title="show band ${b} alone over the base (again: back)">S</button>`;
    row.querySelector("button").onclick = () => solo(b);
    row.querySelector("input").addEventListener("input", (e) => {
      const gains = state.gains.slice();
      gains[b] = Number(e.target.value);
      setMode("sliders");
      setGains(gains, "slider", `slider ${b}`);
    });
    box.append(row);
  });
}

function syncSliders() {
  for (const input of $("sliders").querySelectorAll("input[type=range]")) {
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
    setGains(name === "reset" ? state.gains.map(() => 1) : state.dec.presets[name], "program", `preset ${name}`);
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
  if (state.mode === "curve") return;
  initCurve(state.gains); // the curve starts from the gains as they are: nothing changes by itself
  setMode("curve");
  applyCurve();
};

const logScale = () => state.dec.spectrum.time_axis === "log";
const axis = (t) => (logScale() ? Math.log(t) : t);
const fromAxis = (x) => (logScale() ? Math.exp(x) : x);

// H(t) = 1 (six points to drag), or through ``gains`` (B,): a point at each band's first and
// last step at its gain, so that the mean of H over each band's steps is that band's gain exactly.
function initCurve(gains = null) {
  const t = state.dec.spectrum.t;
  if (gains && gains.some((g) => g !== 1)) {
    const G = plotGeometry();
    state.curve = state.dec.bands.flatMap((_, b) => {
      const [first, last] = G.band(b);
      return (first === last ? [first] : [first, last]).map((k) => ({ x: axis(t[k]), h: gains[b] }));
    });
    return;
  }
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
  if (seq === state.curveSeq && state.mode === "curve") await setGains(gains, source, "curve");
}

// ---------------------------------------------------------------- the spectrum plot ----------

const canvas = $("spectrum");
const ctx = canvas.getContext("2d");
const PAD = { l: 46, r: 36, t: 20, b: 32 };
const PLOT_FONT_PX = 11; // CSS pixels: legible at a device pixel ratio of 1

// Every text of the plot goes through here, its box recorded (window.shapespectra.plotText) so
// that the tests can tell that none overlaps another; ``rotated`` texts read bottom to top.
function plotText(text, x, y, align = "center", rotated = false) {
  const width = ctx.measureText(text).width;
  const start = align === "center" ? -width / 2 : align === "right" ? -width : 0;
  ctx.save();
  ctx.textAlign = align;
  ctx.translate(x, y);
  if (rotated) ctx.rotate(-Math.PI / 2);
  ctx.fillText(text, 0, 0);
  ctx.restore();
  const ascent = PLOT_FONT_PX * 0.8;
  const box = rotated
    ? { text, font: ctx.font, x0: x - ascent, x1: x + 2, y0: y - start - width, y1: y - start }
    : { text, font: ctx.font, x0: x + start, x1: x + start + width, y0: y - ascent, y1: y + 2 };
  window.shapespectra.plotText.push(box);
  return box;
}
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

// x: the time axis (log or linear, the decomposition's); each step k owns the interval between
// the midpoints to its neighbours, so bands tile the axis without gaps whatever the spacing.
function plotGeometry() {
  const t = state.dec.spectrum.t;
  const xs = t.map(axis);
  const K = xs.length;
  const half = K > 1 ? (xs[1] - xs[0]) / 2 : 0.5;
  const last = K > 1 ? (xs[K - 1] - xs[K - 2]) / 2 : 0.5;
  const edges = [xs[0] - half, ...xs.slice(1).map((x, k) => (xs[k] + x) / 2), xs[K - 1] + last];
  const x0 = edges[0];
  const x1 = edges[K];
  const w = PLOT.w - PAD.l - PAD.r;
  const h = PLOT.h - PAD.t - PAD.b;
  const S = state.dec.spectrum.S;
  const logS = $("log-s").checked;
  const positive = S.filter((v) => v > 0);
  const sMax = Math.max(...S) || 1;
  const sMin = positive.length ? Math.max(Math.min(...positive), sMax * 1e-6) : sMax * 1e-6;
  const sFrac = (v) => (logS ? (Math.log10(Math.max(v, sMin)) - Math.log10(sMin)) / (Math.log10(sMax) - Math.log10(sMin) || 1) : v / sMax);
  return {
    xs, edges, w, h, sMax, sMin, logS,
    px: (x) => PAD.l + ((x - x0) / (x1 - x0)) * w,
    fromPx: (p) => x0 + ((p - PAD.l) / w) * (x1 - x0),
    pyS: (v) => PAD.t + h - sFrac(v) * h,
    pyH: (g) => PAD.t + h - (g / GAIN_MAX) * h,
    fromPyH: (p) => Math.min(GAIN_MAX, Math.max(0, ((PAD.t + h - p) / h) * GAIN_MAX)),
    band: (b) => {
      // the step indices of band b: t_start .. t_end among the steps
      const band = state.dec.bands[b];
      const first = t.findIndex((v) => v >= band.t_start * (1 - 1e-12));
      let lastStep = first;
      while (lastStep + 1 < K && t[lastStep + 1] <= band.t_end * (1 + 1e-12)) lastStep++;
      return [first, lastStep];
    },
  };
}

// Ticks: decades on a log axis, 1-2-5 steps on a linear one.
function ticks(lo, hi, log) {
  if (log) {
    const out = [];
    for (let e = Math.ceil(Math.log10(lo) - 1e-9); e <= Math.floor(Math.log10(hi) + 1e-9); e++) out.push(10 ** e);
    return out.length >= 2 ? out : [lo, hi];
  }
  const raw = (hi - lo) / 4;
  const mag = 10 ** Math.floor(Math.log10(raw || 1));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((v) => v >= raw) || mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-12 * step; v += step) out.push(v);
  return out;
}
const short = (v) => (v === 0 ? "0" : Math.abs(Math.log10(Math.abs(v))) >= 3 ? v.toExponential(0) : String(+v.toPrecision(2)));

function drawSpectrum() {
  if (!state.dec) return;
  fitPlotToDevice();
  const { spectrum, bands } = state.dec;
  const G = plotGeometry();
  const S = spectrum.S;
  ctx.clearRect(0, 0, PLOT.w, PLOT.h);
  ctx.font = `${PLOT_FONT_PX}px sans-serif`;
  window.shapespectra.plotLabels = [];
  window.shapespectra.plotText = [];
  window.shapespectra.plotSize = [PLOT.w, PLOT.h];
  let lastLabelEnd = -Infinity;
  bands.forEach((band, b) => {
    const [first, last] = G.band(b);
    const left = G.px(G.edges[first]);
    const right = G.px(G.edges[last + 1]);
    const soloed = state.solo !== null && state.solo !== b;
    ctx.fillStyle = b % 2 ? "rgba(221,132,82,0.18)" : "rgba(76,114,176,0.18)";
    if (soloed) ctx.fillStyle = "rgba(150,150,150,0.08)";
    ctx.fillRect(left, PAD.t, right - left, G.h);
    ctx.strokeStyle = "rgba(43,108,176,0.9)"; // the band's gain as a bar top
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(left + 0.5, G.pyH(state.gains[b]));
    ctx.lineTo(right - 0.5, G.pyH(state.gains[b]));
    ctx.stroke();
    // labels only where they fit after the last one drawn: never overlapping
    const label = String(b);
    const width = ctx.measureText(label).width;
    const centre = (left + right) / 2;
    if (centre - width / 2 > lastLabelEnd + 3) {
      ctx.fillStyle = "#5b6573";
      plotText(label, centre, PAD.t - 5);
      window.shapespectra.plotLabels.push([centre - width / 2, centre + width / 2]);
      lastLabelEnd = centre + width / 2;
    }
  });
  // S(t)
  ctx.strokeStyle = "#222";
  ctx.lineWidth = 1.3;
  ctx.beginPath();
  G.xs.forEach((x, k) => (k ? ctx.lineTo(G.px(x), G.pyS(S[k])) : ctx.moveTo(G.px(x), G.pyS(S[k]))));
  ctx.stroke();
  // axes: t below, S(t) on the left, the gain on the right
  ctx.strokeStyle = "#9aa4b1";
  ctx.lineWidth = 1;
  ctx.strokeRect(PAD.l, PAD.t, G.w, G.h);
  ctx.fillStyle = "#3a4350";
  ctx.textAlign = "center";
  const t = spectrum.t;
  const tLo = fromAxis(G.fromPx(PAD.l));
  const tHi = fromAxis(G.fromPx(PAD.l + G.w));
  for (const v of ticks(Math.max(tLo, 1e-300), tHi, logScale())) {
    const x = G.px(axis(v));
    if (x < PAD.l - 0.5 || x > PAD.l + G.w + 0.5) continue;
    ctx.beginPath();
    ctx.moveTo(x, PAD.t + G.h);
    ctx.lineTo(x, PAD.t + G.h + 3);
    ctx.stroke();
    plotText(short(v), x, PAD.t + G.h + 16);
  }
  plotText(`t (flow time${logScale() ? ", log" : ""})`, PAD.l + G.w / 2, PLOT.h - 3);
  const sTicks = G.logS ? ticks(G.sMin, G.sMax, true) : ticks(0, G.sMax, false);
  for (const v of sTicks.filter((_, i, all) => all.length <= 4 || i % Math.ceil(all.length / 4) === 0)) {
    const y = G.pyS(v);
    if (y < PAD.t - 0.5 || y > PAD.t + G.h + 0.5) continue;
    plotText(v === 0 ? "0" : v.toExponential(0), PAD.l - 4, y + 4, "right");
  }
  plotText("S(t)", 11, PAD.t + G.h / 2, "center", true);
  ctx.fillStyle = "rgba(43,108,176,1)";
  for (const g of [0, 1, 2, 3]) plotText(String(g), PAD.l + G.w + 4, G.pyH(g) + 4, "left");
  plotText("gain", PLOT.w - 4, PAD.t + G.h / 2, "center", true);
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
$("log-s").onchange = drawSpectrum;

const plotPoint = (e) => {
  const r = canvas.getBoundingClientRect();
  return [((e.clientX - r.left) * PLOT.w) / r.width, ((e.clientY - r.top) * PLOT.h) / r.height];
};

// The tooltip: the band under the pointer, its t-range, its share of the energy and its gain.
function showTooltip(e) {
  const G = plotGeometry();
  const [x, y] = plotPoint(e);
  const tip = $("tooltip");
  const b = state.dec.bands.findIndex((_, i) => {
    const [first, last] = G.band(i);
    return x >= G.px(G.edges[first]) && x < G.px(G.edges[last + 1]);
  });
  if (b < 0 || y < PAD.t || y > PAD.t + G.h) {
    tip.hidden = true;
    return;
  }
  const band = state.dec.bands[b];
  const total = state.dec.bands.reduce((sum, other) => sum + Math.abs(other.energy), 0) || 1;
  tip.textContent = `band ${b}: t ${band.t_start.toPrecision(3)} .. ${band.t_end.toPrecision(3)} · `
    + `energy ${(100 * Math.abs(band.energy) / total).toFixed(1)} % · gain ${state.gains[b].toFixed(2)}`;
  tip.hidden = false;
  tip.style.left = `${Math.min(x + 10, PLOT.w - tip.offsetWidth)}px`;
  tip.style.top = `${Math.max(0, y - 28)}px`;
}

let dragging = null;
canvas.addEventListener("pointerdown", (e) => {
  if (state.mode !== "curve") return;
  const G = plotGeometry();
  const [x, y] = plotPoint(e);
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
  if (dragging === null) return showTooltip(e);
  const G = plotGeometry();
  state.curve[dragging].h = G.fromPyH(plotPoint(e)[1]);
  drawSpectrum();
  applyCurve("slider");
});
canvas.addEventListener("pointerup", () => (dragging = null));
canvas.addEventListener("pointerleave", () => ($("tooltip").hidden = true));

// Page coordinates of curve point i (for tests and tools driving the page).
window.shapespectra.curvePoint = (i) => {
  const G = plotGeometry();
  const r = canvas.getBoundingClientRect();
  const p = state.curve[i];
  return [r.left + (G.px(p.x) * r.width) / PLOT.w, r.top + (G.pyH(p.h) * r.height) / PLOT.h];
};

// ---------------------------------------------------------------- 4. download and curl -------

function filterBody() {
  const body = { gains: state.gains.map((g) => Math.round(g * 1000) / 1000) };
  if (!$("untangle").checked) body.untangle = false;
  return JSON.stringify(body);
}

// The answer's format, by the service's rule: the upload's own when it is kept, else GLB.
function answerFormat() {
  const asset = state.mesh?.report?.asset;
  return asset?.kept ? asset.format : "glb";
}

function updateCurl() {
  if (!state.dec) return;
  $("curl").textContent = `curl -X POST ${location.origin}/v1/decompositions/${state.dec.id}/filter `
    + `-H 'content-type: application/json' -d '${filterBody()}' -o filtered.${answerFormat()}`;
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
    // the upload's own format when it is kept (a textured GLB, an OBJ with its materials, a zip)
    a.download = `${(state.mesh?.id || "mesh").slice(0, 12)}-${state.dec.method}.${response.headers.get("x-format") || "glb"}`;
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
  setTimeout(() => ($("copy-curl").textContent = "Copy curl"), 2000);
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
