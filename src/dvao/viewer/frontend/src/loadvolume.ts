// A volume arrives (at start, opened or uploaded): its textures, histogram, axes, texts and first TF.
import * as api from "./api";
import { labelModes, showModeHelp } from "./controls/aomode";
import { $ } from "./dom";
import { round } from "./format";
import type { Viewer } from "./state";
import { setTF } from "./tfedits";
import { worldBox } from "./volume";

export async function loadVolume(v: Viewer, info: api.Info): Promise<void> {
  const { state, renderer, editor } = v;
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
  $("ao-grid").title = $("ao-grid").textContent ?? "";
  labelModes(info);
  const first = info.first_tf ? `Opened with ${info.first_tf}.` : "";
  $("tf-first").textContent = first;
  $("tf-first").title = first;
  showModeHelp(state);
  setTF(v, await api.initialTF());
}
