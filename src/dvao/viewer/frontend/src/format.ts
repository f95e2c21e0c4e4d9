/** A data value for people: at most 4 significant digits and no float noise ("563.2", not
 * "563.2000122070312"); a missing or non-finite value is "?". */
export function round(v: number | null | undefined): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return "?";
  return Number(v.toPrecision(4)).toString();
}

/** A duration for people: "0.35 s", "4.2 s", "12 s", "3 min". */
export function seconds(s: number): string {
  if (!Number.isFinite(s) || s < 0) return "?";
  if (s < 1) return `${s.toFixed(2)} s`;
  if (s < 10) return `${s.toFixed(1)} s`;
  if (s < 120) return `${Math.round(s)} s`;
  return `${Math.round(s / 60)} min`;
}

/** The status line of an AO stage at work: what it is, how far, how long so far and last time. */
export function progressLine(name: string, elapsed: number | null, fraction: number | null | undefined,
  estimate: number | null | undefined): string {
  const parts = [`computing ${name} AO…`];
  if (fraction !== null && fraction !== undefined) parts.push(`${Math.round(100 * fraction)} %`);
  if (elapsed !== null) parts.push(seconds(elapsed));
  if (estimate !== null && estimate !== undefined) parts.push(`(last run ${seconds(estimate)})`);
  return parts.join(" ");
}

/** Frames slower than this (ms) get a note that says why and what helps. */
export const SLOW_FRAME_MS = 1000;

/** The note for a slow frame, or "" when frames are fast enough. */
export function slowFrameNote(ms: number, renderer: string): string {
  if (!(ms >= SLOW_FRAME_MS)) return "";
  const software = /swiftshader|llvmpipe|softpipe|software|microsoft basic render/i.exec(renderer);
  return `A frame takes ${seconds(ms / 1000)}` +
    (software ? `: this browser renders WebGL in software (${software[0]}). ` +
      "Turn on hardware acceleration in the browser's settings, or " : ". ") +
    (software ? "choose" : "Choose") + " a faster Quality (step) or a smaller window (?size=256).";
}
