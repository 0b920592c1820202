// The forms: the mesh upload (file picker and drop), the method's parameters (from /v1/methods)
// and the decomposition's job, polled until its bands are loaded.
import { api, showError } from "./api.js";
import { $, state } from "./state.js";
import { clearOriginal, loadOriginal } from "./view.js";

// What the page does with a decomposition: app.js says (handleDecompositions), so that the forms
// do not import the app that imports them.
const decompositions = { forget: () => {}, load: async () => {} };

export function handleDecompositions({ forget, load }) {
  Object.assign(decompositions, { forget, load });
}

async function upload(file) {
  $("error").hidden = true;
  decompositions.forget();
  state.mesh = null;
  showParts();
  clearOriginal();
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

export function renderParams() {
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
export function showParts() {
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
    await decompositions.load(body);
  } catch (err) {
    $("job-status").textContent = "";
    showError(`Decomposition failed: ${err.message}`);
  } finally {
    $("decompose").disabled = !state.mesh;
  }
}
$("decompose").onclick = decompose;
