// The page's one state (what is loaded, the gains, the history, the curve) and its hooks for
// tests and tools (window.shapespectra); every other module reads and writes these.

export const $ = (id) => document.getElementById(id);

export const state = {
  // the largest gain the sliders offer: the service's (layout.gain_range, shapespectra.compact's
  // GAIN_RANGE), over which its int16 bands keep their error bound; set from each decomposition
  gainMax: 3,
  glbCompression: "meshopt", // the smallest GLB encoding the service writes (GET /v1/formats)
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
  recombined: null, // allpass + sum (g_b - 1) D_b here, Float64Array (shown as float32); what is shown is this untangled
  untangleSeq: 0,
  meanEdge: 0, // the input's mean edge length (the heat legend's unit)
  lastEdit: null, // the control the last gain edit came from, and when (edits in a row merge in the history)
  lastEditAt: 0,
  gltf: null, // the upload as three.js loaded it (view.js), for a kept asset's textured copy
  assetKept: false, // the service keeps the upload as a GLB: the filtered mesh is shown textured
};
// Exposed for tests and for measuring: the filtered mesh and the slider-to-frame latencies.
window.shapespectra = {
  heatMax: 0,
  shown: 0, // filtered meshes received from the service (remote mode)
  state,
  latencies: [],
  ready: false,
  untangled: null, // the last untangling shown: {faces_found, faces_left, vertices} (what /filter does)
  // set by their modules: setGains (app.js), curveTransfer and curvePoint (plot.js),
  // positions and assetPositions (view.js)
  plotLabels: [], // the band labels drawn on the plot, [x0, x1] in CSS px
  plotText: [], // every text of the plot: {text, x0, x1, y0, y1} in CSS px
  frameMs: 0,
  untangleShown: null, // the untangling request whose answer is shown (state.untangleSeq then)
  startedMs: null, // when the form took uploads, from navigation
};

export const hooks = window.shapespectra;
