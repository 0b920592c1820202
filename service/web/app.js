// ShapeSpectra web front end: upload, decompose on the service's workers, shape the spectrum,
// see the result live. Every rule comes from the service: the methods and their forms
// (/v1/methods), the presets and the time axis (the decomposition), the gains a transfer curve
// implies (POST .../gains), the up axis (the upload's guess). Slider moves recombine the bands
// here, in the browser, from one download of GET .../bands?encoding=int16: V = allpass +
// sum_b (g_b - 1) D_b, the same for every method (shapespectra/bands.py; the int16 layout is
// shapespectra/compact.py's, exact to 1e-3 of an edge for every gain the sliders offer). Bands
// that would exceed BANDS_BUDGET_MB are not downloaded: the service re-filters every change
// instead. The server's re-filter is used for downloads.
// The page is a module per concern: state.js (the state and the test hooks), api.js (the
// service's API), view.js (the 3D view), bands.js (the bands and their recombination), plot.js
// (the spectrum plot and the transfer curve), forms.js (upload, parameters, the job); this one
// loads a decomposition and wires the gains, their history and the result to the others.
import * as THREE from "three";

import { api, loader, showError } from "./api.js";
import { bandsBytes, decodeBands, moveBy } from "./bands.js";
import { curveTransfer, drawSpectrum, initCurve, onCurveDragged } from "./plot.js";
import { handleDecompositions, renderParams } from "./forms.js";
import { $, hooks, state } from "./state.js";
import {
  applyCompare, clearResult, copyAsset, filteredMesh, frame, meanEdge,
  nextFrame, originalMesh, positionsChanged, replaceFiltered, shapes, showFiltered,
} from "./view.js";

const BANDS_BUDGET_MB = Number(new URLSearchParams(location.search).get("bands_budget_mb") || 64);

// ---------------------------------------------------------------- 1. mesh upload ------------

// A new mesh drops everything of the last one: its decomposition, bands, gains, curve, plot,
// sliders and result; replies still on their way for it are ignored (the sequence numbers).
function forgetDecomposition() {
  state.dec = null;
  state.displacements = null;
  state.allpass = null;
  state.remote = false;
  state.gains = [];
  state.undo = [];
  state.redo = [];
  state.solo = null;
  state.curve = null;
  state.serverSeq++;
  state.curveSeq++;
  window.shapespectra.ready = false;
  clearResult();
  $("sliders").innerHTML = "";
  $("solo-status").hidden = true;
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

// ---------------------------------------------------------------- bands and recombination ----

// Each decomposition has its own gains and history: while the next one loads, state.dec is null,
// so a slider, preset, solo or undo of the one before changes nothing; its replies are dropped.
async function loadBands(dec) {
  const L = dec.layout;
  state.dec = null;
  window.shapespectra.ready = false;
  state.gainMax = L.gain_range[1];
  state.gains = new Array(L.bands).fill(1);
  state.undo = [];
  state.redo = [];
  state.solo = null;
  state.soloGains = null;
  state.lastEdit = null;
  remoteNext = null;
  clearTimeout(untangleTimer);
  state.untangleSeq++; // an untangling asked for the decomposition before is not shown on this one
  showUntangled(null);
  // a method whose synthesis is its own (not affine in the gains: ntv) has no bands to recombine here
  const ownSynthesis = L.recombine === "service";
  state.remote = ownSynthesis || bandsBytes(L) > BANDS_BUDGET_MB * 1e6;
  let filtered;
  if (state.remote) {
    // Too large to recombine here, or not recombinable: the service re-filters every change (meshopt GLB).
    filtered = await fetchFiltered(state.gains, dec);
    $("bands-mode").textContent = ownSynthesis
      ? `${dec.method}'s synthesis is its own (a reconstruction, not a sum of bands): each change is filtered by the service.`
      : `The bands would be ${(bandsBytes(L) / 1e6).toFixed(0)} MB, over this page's budget of `
        + `${BANDS_BUDGET_MB} MB: each change is filtered by the service instead (slower; the heat map needs the bands).`;
  } else {
    const buffer = await (await api(`/v1/decompositions/${dec.id}/bands?encoding=int16`)).arrayBuffer();
    const { allpass, displacements, faces } = decodeBands(buffer, L);
    state.allpass = allpass;
    state.recombined = Float64Array.from(allpass); // summed in float64: no drift however many moves
    state.displacements = displacements;
    state.meanEdge = meanEdge(allpass, faces);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(Float32Array.from(allpass), 3)); // moved in place
    geometry.setIndex(new THREE.BufferAttribute(faces, 1));
    filtered = { geometry, matrix: new THREE.Matrix4() };
    $("bands-mode").textContent = `bands downloaded once (${(buffer.byteLength / 1e6).toFixed(1)} MB): every change is recombined here`;
  }
  state.dec = dec;
  replaceFiltered(filtered);
  if (!state.remote && state.assetKept) await copyAsset(state.mesh);
  if (!state.remote) positionsChanged();
  if (!originalMesh) frame(shapes);
  initCurve();
  buildSliders();
  syncSolo();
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

// The service's re-filter of `gains` (remote mode and nothing else): the compressed GLB's mesh, its
// quantised positions and normals as they came (no pass over the vertices here: a 1M-vertex
// mesh must not hold the tab) and the node transform that scales them back. Bare geometry
// (asset=false): one mesh of the whole shape, even for a kept upload of several primitives.
async function fetchFiltered(gains, dec = state.dec) {
  const response = await api(`/v1/decompositions/${dec.id}/filter?compress=${state.glbCompression}&asset=false`, {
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


// Set new gains: the vertices move by (g_new - g_old) D_b for each changed band only (in remote
// mode the service filters them, the newest request winning). `record`: the edit's kind for
// undo (false: not an edit); edits of one kind less than a second apart are one step of undo.
const MERGE_MS = 1000;
let remoteBusy = false;
let remoteNext = null;
async function setGains(gains, source = "program", record = "program") {
  // (a change made for another decomposition, or while the next one loads, is dropped)
  if (!filteredMesh || !state.dec || gains.length !== state.gains.length) return;
  gains = gains.map((g) => Math.min(state.gainMax, Math.max(0, g)));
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
    moveBy(state.recombined, state.displacements, state.gains, gains);
    state.gains = gains.slice();
    filteredMesh.geometry.attributes.position.array.set(state.recombined);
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
// where the filter turns faces over, the service mends them. The page recombines the bands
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
  const request = filterBody(); // this decomposition's gains, as they are now
  untangleTimer = setTimeout(async () => {
    try {
      const response = await api(`/v1/decompositions/${dec.id}/untangle`, {
        method: "POST",
        headers: { "content-type": "application/json" },
        body: request,
      });
      const body = await response.json();
      if (seq !== state.untangleSeq || dec !== state.dec || !filteredMesh || state.remote) return;
      const V = filteredMesh.geometry.attributes.position.array;
      body.vertices.forEach((v, k) => V.set(body.positions[k], 3 * v));
      positionsChanged();
      showUntangled(body);
    } catch (err) {
      if (seq === state.untangleSeq && dec === state.dec) showError(`Untangling failed: ${err.message}`);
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
  if (!from.length || !state.dec) return;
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

// Solo: the input with band b alone boosted (every other gain 1, b's doubled at least), a shape a
// person can read; band b's contribution alone over the base is not one (a shattered bust).
const SOLO_GAIN = 2;
function solo(b) {
  if (!state.dec) return;
  if (state.solo === b) return endSolo(true);
  if (state.solo === null) state.soloGains = state.gains.slice();
  state.solo = b;
  const gains = state.gains.map(() => 1);
  gains[b] = Math.min(state.gainMax, Math.max(state.soloGains[b], SOLO_GAIN));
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
  const status = $("solo-status");
  status.hidden = state.solo === null;
  if (state.solo !== null) {
    status.textContent = `solo: the input with band ${state.solo} alone boosted to `
      + `${state.gains[state.solo].toFixed(2)} (every other band at 1); S again to go back`;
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
      + `<input type="range" min="0" max="${state.gainMax}" step="0.05" value="1" data-band="${b}" aria-label="gain of band ${b}">`
      + `<output>1.00</output><button data-band="${b}" title="solo: the input with band ${b} alone boosted (again: back)">S</button>`;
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
    if (!state.dec) return;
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

async function applyCurve(source = "program") {
  if (!state.dec) return;
  const seq = ++state.curveSeq;
  const dec = state.dec;
  const response = await api(`/v1/decompositions/${dec.id}/gains`, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: JSON.stringify({ transfer: curveTransfer() }),
  });
  const { gains } = await response.json();
  if (seq === state.curveSeq && state.mode === "curve" && dec === state.dec) await setGains(gains, source, "curve");
}

// ---------------------------------------------------------------- 4. download and curl -------

function filterBody() {
  const body = { gains: state.gains.map((g) => Math.round(g * 1000) / 1000) };
  if (!$("untangle").checked) body.untangle = false;
  return JSON.stringify(body);
}

function updateCurl() {
  if (!state.dec) return;
  $("curl").textContent = `curl -X POST ${location.origin}/v1/decompositions/${state.dec.id}/filter `
    + `-H 'content-type: application/json' -d '${filterBody()}' -o filtered.${state.mesh?.answer_format || "glb"}`;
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

hooks.setGains = (gains) => setGains(gains);
onCurveDragged(applyCurve);
handleDecompositions({ forget: forgetDecomposition, load: loadBands });

async function start() {
  try {
    const [methods, formats] = await Promise.all([api("/v1/methods"), api("/v1/formats")]);
    state.methods = await methods.json();
    const { read, write } = await formats.json();
    // the smallest GLB this service writes (meshopt needs its optional meshoptimizer)
    state.glbCompression = write.glb.compress.includes("meshopt") ? "meshopt" : "quantize";
    $("file").accept = Object.keys(read).map((fmt) => `.${fmt}`).join(",");
  } catch (err) {
    showError(`The service does not answer: ${err.message}`);
    return;
  }
  for (const [name, spec] of Object.entries(state.methods)) {
    $("method").append(new Option(`${name}: ${spec.description.split(":")[0]}`, name));
  }
  $("method").onchange = renderParams;
  renderParams();
  window.shapespectra.startedMs = performance.now(); // from navigation: the form takes an upload now
}
start();
