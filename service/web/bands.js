// The bands as the page holds them: decoded from GET .../bands?encoding=int16, and recombined,
// V = allpass + sum_b (g_b - 1) D_b, by moving V by (g_new - g_old) D_b for each changed band.

// The bands' largest size (all float32, which the int16 layout never exceeds), in bytes.
export const bandsBytes = (L) => 4 * (3 * L.vertices * (1 + L.bands) + L.bands + 3 * L.faces);

// GET .../bands?encoding=int16 (shapespectra/compact.py): all-pass float32, one float32 scale
// per band (0: the band is float32), each band int16 padded to 4 bytes or float32, the faces.
export function decodeBands(buffer, L) {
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

// V (3n,) moved from gains ``from`` to ``to`` (B,): by (to_b - from_b) D_b for each band that
// changed; float64 V sums without drift however many moves.
export function moveBy(V, displacements, from, to) {
  to.forEach((g, b) => {
    const delta = g - from[b];
    if (delta === 0) return;
    const D = displacements[b];
    for (let i = 0; i < V.length; i++) V[i] += delta * D[i];
  });
}
