// The TF editor's model: opacity and colour points over normalised intensity, and the 4096-texel
// RGBA lookup table with the rasterisation rule of dvao.tf (texel t at intensity t / (R - 1)).
export type OpacityPoint = [number, number];
export type ColorPoint = [number, number, number, number];

export interface TFMessage {
  name?: string;
  opacity: OpacityPoint[];
  color: ColorPoint[];
}

export const TEXELS = 4096;
/** Smallest gap kept between neighbouring opacity points, so positions stay strictly increasing. */
export const MIN_GAP = 1e-4;

const clamp01 = (v: number) => Math.min(1, Math.max(0, Number.isFinite(v) ? v : 0));

export class TFModel {
  opacity: OpacityPoint[];
  color: ColorPoint[];
  name: string;

  constructor(message: TFMessage) {
    this.name = message.name ?? "";
    this.color = message.color.map((p) => [...p] as ColorPoint);
    this.opacity = [];
    const sorted = [...message.opacity].sort((a, b) => a[0] - b[0]);
    for (const [x, a] of sorted) this.add(x, a);
    if (this.opacity.length === 0) this.opacity.push([0, 0]);
  }

  toMessage(): TFMessage {
    return {
      name: this.name,
      opacity: this.opacity.map((p) => [p[0], p[1]] as OpacityPoint),
      color: this.color.map((p) => [...p] as ColorPoint),
    };
  }

  /** Insert a point (clamped to [0, 1]^2, nudged off its neighbours); returns its index. */
  add(x: number, a: number): number {
    x = clamp01(x);
    a = clamp01(a);
    let i = this.opacity.findIndex((p) => p[0] > x);
    if (i < 0) i = this.opacity.length;
    const lo = i > 0 ? this.opacity[i - 1][0] + MIN_GAP : 0;
    const hi = i < this.opacity.length ? this.opacity[i][0] - MIN_GAP : 1;
    if (lo > hi) return -1; // no room between the neighbours
    this.opacity.splice(i, 0, [Math.min(hi, Math.max(lo, x)), a]);
    return i;
  }

  /** Drag point i to (x, a): x stays between its neighbours, both stay in [0, 1]. Returns i. */
  move(i: number, x: number, a: number): number {
    if (i < 0 || i >= this.opacity.length) return -1;
    const lo = i > 0 ? this.opacity[i - 1][0] + MIN_GAP : 0;
    const hi = i < this.opacity.length - 1 ? this.opacity[i + 1][0] - MIN_GAP : 1;
    this.opacity[i] = [Math.min(hi, Math.max(lo, clamp01(x))), clamp01(a)];
    return i;
  }

  /** Delete point i; the last remaining point stays. */
  remove(i: number): boolean {
    if (this.opacity.length <= 1 || i < 0 || i >= this.opacity.length) return false;
    this.opacity.splice(i, 1);
    return true;
  }

  /** Index of the point nearest to (x, a) within (rx, ra) (an ellipse), or -1. */
  nearest(x: number, a: number, rx: number, ra: number): number {
    let best = -1;
    let bestD = 1;
    this.opacity.forEach(([px, pa], i) => {
      const d = ((px - x) / rx) ** 2 + ((pa - a) / ra) ** 2;
      if (d <= bestD) {
        bestD = d;
        best = i;
      }
    });
    return best;
  }
}

/** Piecewise-linear interpolation at v of sorted (x, y) pairs, clamped at both ends. */
export function interp(v: number, xs: number[], ys: number[]): number {
  const n = xs.length;
  if (n === 1 || v <= xs[0]) return ys[0];
  if (v >= xs[n - 1]) return ys[n - 1];
  let i = 1;
  while (xs[i] < v) i++;
  const x0 = xs[i - 1];
  const x1 = xs[i];
  if (x1 <= x0) return ys[i];
  return ys[i - 1] + ((v - x0) / (x1 - x0)) * (ys[i] - ys[i - 1]);
}

/** The RGBA lookup table: TEXELS x 4 floats, texel t at intensity t / (TEXELS - 1); no colour = white. */
export function lookupTable(tf: TFMessage, texels = TEXELS): Float32Array {
  const out = new Float32Array(texels * 4);
  const ox = tf.opacity.map((p) => p[0]);
  const oa = tf.opacity.map((p) => p[1]);
  const cx = tf.color.map((p) => p[0]);
  const channels = [1, 2, 3].map((c) => tf.color.map((p) => p[c]));
  for (let t = 0; t < texels; t++) {
    const v = t / (texels - 1);
    for (let c = 0; c < 3; c++) out[4 * t + c] = tf.color.length ? interp(v, cx, channels[c]) : 1;
    out[4 * t + 3] = interp(v, ox, oa);
  }
  return out;
}

/** Named colour maps (x, r, g, b) for the editor's colour-map menu. */
export const COLOR_MAPS: Record<string, ColorPoint[]> = {
  grey: [[0, 0, 0, 0], [1, 1, 1, 1]],
  bone: [[0, 0, 0, 0], [0.375, 0.32, 0.32, 0.45], [0.75, 0.65, 0.78, 0.78], [1, 1, 1, 1]],
  warm: [[0, 0.6, 0.25, 0.15], [0.5, 0.95, 0.75, 0.55], [1, 1, 0.97, 0.9]],
  hot: [[0, 0.04, 0, 0], [0.375, 1, 0, 0], [0.75, 1, 1, 0], [1, 1, 1, 1]],
  viridis: [[0, 0.267, 0.005, 0.329], [0.25, 0.229, 0.322, 0.546], [0.5, 0.128, 0.567, 0.551],
    [0.75, 0.369, 0.789, 0.383], [1, 0.993, 0.906, 0.144]],
  white: [],
};
