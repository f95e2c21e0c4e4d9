// The AO mode menu and the replace-by-ground-truth box, with their explanations.
import type { Info } from "../api";
import { METHOD_HELP, REFINE_HELP, REFINE_OFF_HELP } from "../aotext";
import { submitAO } from "../aoupdates";
import { $ } from "../dom";
import { updateOverlay } from "../frame";
import type { Viewer, ViewerState } from "../state";

export function bindAOMode(v: Viewer): void {
  const mode = $<HTMLSelectElement>("ao-mode");
  mode.onchange = () => setMode(v, mode.value);
  const refine = $<HTMLInputElement>("ao-refine");
  refine.onchange = () => (v.state.refine = refine.checked);
}

/** Switch the AO mode (the menu, the A key): new AO, or none. */
export function setMode(v: Viewer, mode: string): void {
  $<HTMLSelectElement>("ao-mode").value = mode;
  v.state.mode = mode;
  if (mode !== "none") v.state.lastMode = mode;
  showModeHelp(v.state);
  updateOverlay(v);
  void submitAO(v);
}

/** The mode's explanation, and the refine box only where it means something. */
export function showModeHelp(state: ViewerState): void {
  const rays = String(state.info?.gt_rays ?? 512);
  let help = (METHOD_HELP[state.mode] ?? "").replace("{rays}", rays);
  if (state.mode === "dvao" && state.info && state.info.methods.dvao !== "ok") help = `DVAO: ${state.info.methods.dvao}`;
  $("ao-mode-help").textContent = help;
  for (const o of Array.from($<HTMLSelectElement>("ao-mode").options)) o.title = (METHOD_HELP[o.value] ?? "").replace("{rays}", rays);
  const applies = ["auto", "lao", "dvao"].includes(state.mode);
  const refine = $<HTMLInputElement>("ao-refine");
  refine.disabled = !applies;
  $("ao-refine-label").classList.toggle("disabled", !applies);
  $("ao-refine-help").textContent = applies ? REFINE_HELP : REFINE_OFF_HELP;
}

/** The menu's names for this volume: DVAO with why it cannot run, auto with its pick. */
export function labelModes(info: Info): void {
  const dvao = $<HTMLSelectElement>("ao-mode").querySelector<HTMLOptionElement>('option[value="dvao"]')!;
  dvao.textContent = info.methods.dvao === "ok" ? "DVAO" : `DVAO (${info.methods.dvao})`;
  // auto: the quality benchmark's pick for this grid (the fastest method at SSIM-2D ≥ 0.95).
  const auto = $<HTMLSelectElement>("ao-mode").querySelector<HTMLOptionElement>('option[value="auto"]')!;
  auto.textContent = info.auto ? `auto: ${info.auto.method}` : "auto";
  auto.title = info.auto?.why ?? "";
}

/** The mode the server says a page starts in (auto: AO for the first TF without a click). */
export function startAO(v: Viewer, info: Info): void {
  if (info.start_mode === "none") return;
  v.state.mode = info.start_mode;
  v.state.lastMode = info.start_mode;
  $<HTMLSelectElement>("ao-mode").value = info.start_mode;
  showModeHelp(v.state);
  void submitAO(v);
}
