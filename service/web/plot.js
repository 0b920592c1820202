// The spectrum plot: S(t) with the bands, their gains, the transfer curve H(t) and its control
// points (dragged with the pointer), the tooltip; drawn at the device's pixels.
import { $, hooks, state } from "./state.js";

export const logScale = () => state.dec.spectrum.time_axis === "log";
export const axis = (t) => (logScale() ? Math.log(t) : t);
export const fromAxis = (x) => (logScale() ? Math.exp(x) : x);

// H(t) = 1 (six points to drag), or through ``gains`` (B,): a point at each band's first and
// last step at its gain, so that the mean of H over each band's steps is that band's gain exactly.
export function initCurve(gains = null) {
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
export function curveTransfer() {
  const points = state.curve.map((p) => [fromAxis(p.x), Math.round(p.h * 1000) / 1000]);
  return { kind: "piecewise", points, log_t: logScale() };
}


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
export function plotGeometry() {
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
    pyH: (g) => PAD.t + h - (g / state.gainMax) * h,
    fromPyH: (p) => Math.min(state.gainMax, Math.max(0, ((PAD.t + h - p) / h) * state.gainMax)),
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

export function drawSpectrum() {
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
  if (!state.dec) return; // (the next decomposition loading)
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
let curveDragged = () => {};
// ``fn(source)``: called as a control point of the curve is dragged (app.js asks for its gains).
export function onCurveDragged(fn) {
  curveDragged = fn;
}
canvas.addEventListener("pointerdown", (e) => {
  if (state.mode !== "curve" || !state.dec) return;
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
  if (dragging === null || !state.dec) return showTooltip(e);
  const G = plotGeometry();
  state.curve[dragging].h = G.fromPyH(plotPoint(e)[1]);
  drawSpectrum();
  curveDragged("slider");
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

hooks.curveTransfer = curveTransfer;
