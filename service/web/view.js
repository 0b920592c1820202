// The 3D view: renderer, camera and controls, shading, the comparisons (split, heat map), the
// original and the filtered mesh (and a kept GLB's textured copy), frames drawn on demand.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { RoomEnvironment } from "three/addons/environments/RoomEnvironment.js";
import { ViewHelper } from "three/addons/helpers/ViewHelper.js";

import { api, loader, showError } from "./api.js";
import { drawSpectrum } from "./plot.js";
import { $, hooks, state } from "./state.js";

// Uploads over this many vertices are shown from a compressed GLB (?large_mesh_vertices= changes it).
const LARGE_MESH_VERTICES = Number(new URLSearchParams(location.search).get("large_mesh_vertices") || 200000);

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
export let originalMesh = null; // the uploaded mesh (a glTF scene)
export let assetCopy = null; // a textured copy of an uploaded GLB that follows the filtered mesh
const assetMaterials = [];
export let filteredMesh = null;
let grid = null;
const gizmo = new ViewHelper(camera, renderer.domElement);
let frameWaiters = [];

// The canvas fills the view by CSS (style.css); its drawing buffer is the view's size times the
// device pixel ratio, set again whenever the view's size or the ratio changes (a window moved to
// another screen, a zoom).
// The camera keeps what it framed when the view's shape changes (a resize, the split view's
// halves): its distance scales with the distance that fits a sphere at the new aspect, so the
// mesh fills the view as much as before, the user's own zoom included.
export function resize() {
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

export const compareMode = () => $("compare").value;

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
export const requestRender = () => (needsRender = true);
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
export const nextFrame = () => new Promise((resolve) => {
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

export function frame(object) {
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
export function applyShading() {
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

export function applyCompare() {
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
export function paintHeat() {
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
export const shapes = new THREE.Group();
scene.add(shapes);
export function setZUp(flag) {
  $("z-up").checked = flag;
  shapes.rotation.x = flag ? -Math.PI / 2 : 0;
  shapes.updateMatrixWorld(true);
  frame(shapes);
}
$("z-up").onchange = (e) => setZUp(e.target.checked);

export function meanEdge(positions, index) {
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

export async function loadOriginal(mesh) {
  // a quarter of the bytes for large meshes (quantised positions, which only the view needs)
  const compress = mesh.vertices > LARGE_MESH_VERTICES ? state.glbCompression : "none";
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

export function showFiltered({ geometry, matrix }) {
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
hooks.positions = () => {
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
export async function copyAsset(mesh) {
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

export function moveAsset() {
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

export function positionsChanged() {
  const geometry = filteredMesh.geometry;
  geometry.attributes.position.needsUpdate = true;
  geometry.computeVertexNormals();
  geometry.computeBoundingSphere();
  moveAsset();
  paintHeat();
  requestRender();
}

// The textured copy's world positions, per primitive (tests).
hooks.assetPositions = () => { // the textured copy's world positions, per primitive (tests)
    if (!assetCopy) return null;
    assetCopy.updateMatrixWorld(true);
    const inverse = assetCopy.matrixWorld.clone().invert();
    return assetCopy.userData.targets.map(({ node }) => {
      const m = node.matrixWorld.clone().premultiply(inverse);
      const a = node.geometry.attributes.position;
      const p = new THREE.Vector3();
      return Array.from({ length: a.count }, (_, i) => p.fromBufferAttribute(a, i).applyMatrix4(m).toArray());
    });
  };

// What the rest of the page changes of the scene: a new filtered mesh in place of the last, the
// result of a decomposition (the filtered mesh and the textured copy) or the original dropped.
export function replaceFiltered(filtered) {
  if (filteredMesh) shapes.remove(filteredMesh);
  filteredMesh = null;
  showFiltered(filtered);
  shapes.add(filteredMesh);
}

export function clearResult() {
  if (assetCopy) shapes.remove(assetCopy);
  assetCopy = null;
  if (filteredMesh) {
    shapes.remove(filteredMesh);
    filteredMesh.geometry.dispose();
    filteredMesh = null;
  }
}

export function clearOriginal() {
  if (originalMesh) shapes.remove(originalMesh);
  originalMesh = null;
}
