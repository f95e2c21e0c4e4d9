// What the page says about the AO modes and about the AO on screen (no DOM: unit-tested).
import type { ViewerState } from "./state";
import { seconds } from "./format";

export const METHOD_NAMES: Record<string, string> = { none: "none", auto: "auto", lao: "LAO", dvao: "DVAO", mc: "ground truth" };
/** What each AO mode is, in the panel under the menu; {rays}: the ground truth's. */
export const METHOD_HELP: Record<string, string> = {
  none: "No ambient occlusion: the TF's colours with Phong shading only.",
  auto: "The fastest method that the committed quality benchmark puts at SSIM-2D ≥ 0.95 on this AO grid; the menu names it.",
  lao: "LAO, Local Ambient Occlusion (Hernell et al. 2010): a few short rays per voxel that also spread light. Fast, but only an approximation of the ground truth.",
  dvao: "DVAO, Deep Volumetric AO: a small 3D network that corrects a few-ray Monte Carlo estimate. Fast and close to the ground truth.",
  mc: "Ground truth: Monte Carlo ray marching, {rays} rays per voxel (the paper's definition of AO). Exact, and the slowest.",
};
export const REFINE_HELP = "After auto, LAO or DVAO, the ground truth is computed behind it and replaces it when done " +
  "(the image says which AO it shows). Untick to compare LAO and DVAO.";
export const REFINE_OFF_HELP = "Only with auto, LAO or DVAO: in this mode there is nothing to replace.";

/** The active AO and its age on the image: "AO: LAO · 4 s old", and whether a newer
 * TF edit is still being computed. */
export function aoAgeText(state: Pick<ViewerState, "mode" | "shown" | "info" | "job">, now: number): string {
  if (state.mode === "none" || !state.shown) return state.mode === "none" ? "AO: off" : "AO: none yet (computing…)";
  const sh = state.shown;
  const auto = sh.method === "auto" && state.info?.auto ? ` (${state.info.auto.method})` : "";
  const parts = [`AO: ${METHOD_NAMES[sh.method] ?? sh.method}${auto}`, `${seconds((now - sh.at) / 1000)} old`];
  if (sh.job < state.job) parts.push("for an earlier TF, updating…");
  else if (!sh.final) parts.push("ground truth follows");
  return parts.join(" · ");
}
