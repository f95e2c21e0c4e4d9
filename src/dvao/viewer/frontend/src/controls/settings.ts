// The volume's settings from the page: the intensity window (level and width in data units, with
// the usual CT presets) and the AO settings (AO grid, ground-truth rays, LAO preset). Each change
// reopens the volume on the server with the new settings (POST /api/settings); a new window
// carries the TF over at its data values.
import * as api from "../api";
import { $, showError } from "../dom";
import { loadVolume } from "../loadvolume";
import type { Viewer } from "../state";

/** CT windows (width, level) in HU: the presets of 3D Slicer's Volumes module. */
export const CT_WINDOWS: Record<string, [number, number]> = {
  "CT bone": [1000, 400],
  "CT air": [1000, -426],
  "CT abdomen": [350, 40],
  "CT brain": [100, 50],
  "CT lung": [1400, -500],
};
const FULL = "full range (min–max)";
const AO_GRIDS = [32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024];
const GT_RAYS = [64, 128, 256, 512, 1024, 2048];

export function bindSettings(v: Viewer): void {
  const preset = $<HTMLSelectElement>("window-preset");
  preset.onchange = () => {
    if (preset.value === FULL) void apply(v, { window: null, tf: v.editor.model.toMessage() });
    else if (CT_WINDOWS[preset.value]) {
      const [w, l] = CT_WINDOWS[preset.value];
      void applyWindow(v, l, w);
    }
  };
  $("window-apply").onclick = () => {
    void applyWindow(v, Number($<HTMLInputElement>("window-level").value), Number($<HTMLInputElement>("window-width").value));
  };
  $("settings-apply").onclick = () => {
    void apply(v, {
      ao_grid: Number($<HTMLSelectElement>("set-ao-grid").value),
      gt_rays: Number($<HTMLSelectElement>("set-gt-rays").value),
      lao: $<HTMLSelectElement>("set-lao").value,
    });
  };
}

async function applyWindow(v: Viewer, level: number, width: number): Promise<void> {
  if (!(Number.isFinite(level) && Number.isFinite(width) && width > 0)) {
    showError(new Error("the window needs a level and a width > 0"));
    return;
  }
  await apply(v, { window: [level - width / 2, level + width / 2], tf: v.editor.model.toMessage() });
}

async function apply(v: Viewer, request: api.SettingsRequest): Promise<void> {
  try {
    await loadVolume(v, await api.applySettings(request));
  } catch (e) {
    showError(e);
    if (v.state.info) showSettings(v.state.info); // the fields show what is in force
  }
}

/** The settings in force, in their fields. */
export function showSettings(info: api.Info): void {
  const norm = info.normalization;
  const low = norm.low ?? info.value_range[0];
  const high = norm.high ?? info.value_range[1];
  $<HTMLInputElement>("window-level").value = String(+((low + high) / 2).toPrecision(6));
  $<HTMLInputElement>("window-width").value = String(+(high - low).toPrecision(6));
  const preset = $<HTMLSelectElement>("window-preset");
  const names = [FULL, ...(info.data_unit === "HU" ? Object.keys(CT_WINDOWS) : [])];
  preset.innerHTML = "";
  preset.add(new Option("–", ""));
  for (const n of names) preset.add(new Option(n, n));
  const match = info.window === null ? FULL : Object.keys(CT_WINDOWS).find((n) => {
    const [w, l] = CT_WINDOWS[n];
    return Math.abs(l - w / 2 - low) < 1e-6 && Math.abs(l + w / 2 - high) < 1e-6;
  });
  preset.value = match && names.includes(match) ? match : "";
  for (const id of ["window-preset", "window-level", "window-width", "window-apply"]) {
    $<HTMLInputElement>(id).disabled = !info.can_window;
  }
  fill("set-ao-grid", [...new Set([...AO_GRIDS.filter((n) => n <= Math.max(...info.shape)), info.ao_grid])].sort((a, b) => a - b), info.ao_grid);
  fill("set-gt-rays", [...new Set([...GT_RAYS, info.gt_rays])].sort((a, b) => a - b), info.gt_rays);
  fill("set-lao", info.lao_presets, info.lao);
}

function fill(id: string, values: (number | string)[], current: number | string): void {
  const el = $<HTMLSelectElement>(id);
  el.innerHTML = "";
  for (const x of values) el.add(new Option(String(x), String(x)));
  el.value = String(current);
}
