// Volume helpers: the world box, float16 decoding and the central-difference gradient of dvao.render.

/**
 * World box (Bx, By, Bz) of a [Z, Y, X] grid with spacing (dz, dy, dx) in mm, in world units of the
 * smallest spacing (dvao.volume.world; the cases in test/world_box_cases.json are shared with it).
 */
export function worldBox(shape: number[], spacing: number[]): [number, number, number] {
  const m = Math.min(...spacing);
  return [shape[2] * spacing[2] / m, shape[1] * spacing[1] / m, shape[0] * spacing[0] / m];
}
/** IEEE half-precision bits -> number. */
export function halfToFloat(h: number): number {
  const s = h & 0x8000 ? -1 : 1;
  const e = (h >> 10) & 0x1f;
  const f = h & 0x3ff;
  if (e === 0) return s * f * 2 ** -24;
  if (e === 31) return f ? NaN : s * Infinity;
  return s * (1 + f / 1024) * 2 ** (e - 15);
}

export function decodeHalf(bits: Uint16Array): Float32Array {
  const table = new Float32Array(65536);
  for (let i = 0; i < 65536; i++) table[i] = halfToFloat(i);
  const out = new Float32Array(bits.length);
  for (let i = 0; i < bits.length; i++) out[i] = table[bits[i]];
  return out;
}

/**
 * Gradient (d/dx, d/dy, d/dz) per world unit of a [Z, Y, X] array with world spacing (sx, sy, sz):
 * central differences inside, one-sided at the faces (torch.gradient with edge_order=1).
 * Returns RGBA-interleaved floats (A = 0) for an RGBA16F texture.
 */
export function gradient(data: Float32Array, shape: [number, number, number],
  spacing: [number, number, number]): Float32Array {
  const [Z, Y, X] = shape;
  const [sx, sy, sz] = spacing;
  const out = new Float32Array(Z * Y * X * 4);
  const diff = (i: number, n: number, stride: number, s: number, idx: number) => {
    if (n < 2) return 0;
    if (i === 0) return (data[idx + stride] - data[idx]) / s;
    if (i === n - 1) return (data[idx] - data[idx - stride]) / s;
    return (data[idx + stride] - data[idx - stride]) / (2 * s);
  };
  for (let z = 0; z < Z; z++) {
    for (let y = 0; y < Y; y++) {
      for (let x = 0; x < X; x++) {
        const idx = (z * Y + y) * X + x;
        out[4 * idx] = diff(x, X, 1, sx, idx);
        out[4 * idx + 1] = diff(y, Y, X, sy, idx);
        out[4 * idx + 2] = diff(z, Z, X * Y, sz, idx);
      }
    }
  }
  return out;
}
