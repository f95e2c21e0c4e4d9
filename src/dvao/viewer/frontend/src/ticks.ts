// Axis ticks for the TF editor: "nice" values (1, 2 or 5 times a power of ten) over a data range,
// their places on the normalised axis and labels for people. Pure functions (no DOM), so that
// they are unit-tested in node.

/** One tick: its data value, its place on the normalised axis (0 … 1) and its label. */
export interface Tick {
  value: number;
  at: number;
  label: string;
}

/** The smallest step of the form {1, 2, 5} × 10^k that is at least `span / (maxTicks − 1)`, so
 * that a range of `span` gets at most `maxTicks` ticks. */
export function niceStep(span: number, maxTicks: number): number {
  const raw = span / Math.max(1, maxTicks - 1);
  if (!(raw > 0) || !Number.isFinite(raw)) return NaN;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const f = raw / mag;
  // A small tolerance: 0.3 / 3 is 0.09999… in floating point and should give 0.1, not 0.2.
  const nice = f <= 1 + 1e-9 ? 1 : f <= 2 + 1e-9 ? 2 : f <= 5 + 1e-9 ? 5 : 10;
  return nice * mag;
}

/** A number without float noise, at most 3 significant digits after the point: plain for
 * magnitudes from 0.001 to below 1e6 ("0.125", "563"), else exponential ("1.2e-5"). */
function compact(v: number): string {
  const r = Number(v.toPrecision(3));
  if (r === 0) return "0";
  const a = Math.abs(r);
  if (a >= 1e-3 && a < 1e6) return Number(r.toFixed(3)).toString();
  return r.toExponential().replace("e+", "e");
}

/** The label of tick value `v` on an axis with tick spacing `step`: as many decimals as the step
 * needs, at most 3 ("0.2", "-1000", "0.005"), the same for every tick of the axis; steps below
 * 0.001 or of 1e6 and above use the exponential form ("2e-5", "1.235e-1", at most 3 decimals
 * in the mantissa). Never "-0". */
export function tickLabel(v: number, step: number): string {
  if (!Number.isFinite(v)) return "?";
  if (!(step >= 1e-3) || step >= 1e6) {
    // Exponential, with the mantissa digits the step needs (at most 3 decimals): "1.235e-1".
    if (v === 0) return "0";
    const digits = Math.floor(Math.log10(Math.abs(v)) + 1e-9) - Math.floor(Math.log10(step) + 1e-9);
    return v.toExponential(Math.min(3, Math.max(0, digits))).replace("e+", "e");
  }
  const decimals = Math.min(3, Math.max(0, -Math.floor(Math.log10(step) + 1e-9)));
  const s = v.toFixed(decimals);
  return /^-0(\.0*)?$/.test(s) ? s.slice(1) : s;
}

/** Ticks over the data range `lo … hi`: the multiples of the nice step inside it (at most
 * `maxTicks`), each with its place `at` on the normalised axis (`lo` → 0, `hi` → 1). A degenerate
 * range (`hi <= lo`, or not finite) gives one tick at `lo`, placed at 0; none if `lo` is not a
 * number. */
export function ticks(lo: number, hi: number, maxTicks: number): Tick[] {
  if (!Number.isFinite(lo)) return [];
  const span = hi - lo;
  const step = niceStep(span, maxTicks);
  if (!(span > 0) || !Number.isFinite(span) || !Number.isFinite(step)) {
    return [{ value: lo, at: 0, label: compact(lo) }];
  }
  const eps = 1e-9 * span;
  const first = Math.ceil((lo - eps) / step);
  const last = Math.floor((hi + eps) / step);
  const out: Tick[] = [];
  for (let k = first; k <= last; k++) {
    const value = Number((k * step).toPrecision(12)) + 0; // no float noise, no -0
    out.push({ value, at: Math.min(1, Math.max(0, (value - lo) / span)), label: tickLabel(value, step) });
  }
  return out;
}

/** The most ticks over `lo … hi` whose labels fit an axis of `length` pixels: neighbours at
 * least `minSpacing` pixels apart, and at least the larger label's `size` (its width on a
 * horizontal axis, its height on a vertical one) plus `gap`. */
export function fitTicks(lo: number, hi: number, length: number, size: (label: string) => number,
  gap = 10, minSpacing = 32): Tick[] {
  for (let n = Math.min(100, Math.max(2, Math.floor(length / 8) + 1)); n > 2; n--) {
    const t = ticks(lo, hi, n);
    if (t.length < 2) return t;
    const spacing = (t[1].at - t[0].at) * length;
    const widest = Math.max(...t.map((x) => size(x.label)));
    if (spacing >= Math.max(minSpacing, widest + gap)) return t;
  }
  return ticks(lo, hi, 2);
}

/** The x axis title: the data unit ("HU" for CT in Hounsfield units), else "data" (the values
 * are the volume's own, in a unit the file does not say). */
export function unitTitle(unit: string | null | undefined): string {
  return unit ? unit : "data";
}
