// A volume arrives (at start, opened, uploaded, or with other settings): its textures, histogram,
// axes, texts, settings, and its TF and camera (those the page saved for it, else its first TF).
import * as api from "./api";
import { labelModes, showModeHelp } from "./controls/aomode";
import { showSettings } from "./controls/settings";
import { $ } from "./dom";
import { round } from "./format";
import type { Viewer } from "./state";
import { savedView } from "./persist";
import { setTF } from "./tfedits";
import { worldBox } from "./volume";

export async function loadVolume(v: Viewer, info: api.Info): Promise<void> {
  const { state, renderer, editor } = v;
  state.viewRestored = false;
  state.info = info;
  state.box = worldBox(info.shape, info.spacing);
  $("volume-name").textContent = info.name;
  const [hist, vol] = await Promise.all([api.getHistogram(), api.getVolume("/api/volume/intensity")]);
  renderer.setIntensity(vol, state.box);
  renderer.setAO(null);
  editor.histogram = hist.counts;
  const norm = info.normalization ?? {};
  // The editor's x axis in data units: TF x = 0 … 1 stands for low … high (HU for CT).
  editor.dataAxis = { low: norm.low as number, high: norm.high as number, unit: info.data_unit ?? null };
  $("volume-info").textContent = `${info.shape.join("×")} voxels (z, y, x), spacing ` +
    `${info.spacing.map((s: number) => s.toPrecision(3)).join(" × ")} mm; TF x=0…1 ↔ data ${round(norm.low)} … ${round(norm.high)}${info.data_unit ? ` ${info.data_unit}` : ""}`;
  $("ao-grid").textContent = (info.ao_reduced
    ? `AO is computed on a reduced ${info.ao_shape.join("×")} grid (same box).`
    : `AO grid ${info.ao_shape.join("×")} (the volume's own).`) +
    (info.preview_shape ? ` Each edit shows a ${info.preview_shape.join("×")} preview first.` : "");
  showSettings(info);
  labelModes(info);
  const first = info.first_tf ? `Opened with ${info.first_tf}.` : "";
  $("tf-first").textContent = first;
  showModeHelp(state);
  const saved = savedView(v);
  let tf = saved?.tf ?? null;
  if (tf) {
    try {
      api.checkTF(tf);
    } catch {
      tf = null; // a saved TF that is no longer valid: the first TF instead
    }
  }
  if (saved && tf) {
    state.camera = saved.camera;
    $("tf-first").textContent = "Showing the TF and camera this browser last had for this volume.";
  }
  state.viewRestored = true;
  setTF(v, tf ?? (await api.initialTF()), true);
}
