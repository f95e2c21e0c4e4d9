// The TF's sources and sinks: colour maps, presets, random TFs, import and export.
import * as api from "../api";
import { $, showError } from "../dom";
import type { Viewer } from "../state";
import { onTFChange, setTF } from "../tfedits";
import { COLOR_MAPS } from "../tfmodel";

export function bindTFControls(v: Viewer): void {
  const cmap = $<HTMLSelectElement>("colormap");
  cmap.innerHTML = `<option value="">–</option>` + Object.keys(COLOR_MAPS).map((n) => `<option>${n}</option>`).join("");
  cmap.onchange = () => {
    if (!cmap.value) return;
    v.editor.model.color = COLOR_MAPS[cmap.value].map((p) => [...p] as [number, number, number, number]);
    v.editor.draw();
    onTFChange(v, true);
  };
  const preset = $<HTMLSelectElement>("preset");
  preset.onchange = async () => {
    if (!preset.value) return;
    try {
      setTF(v, await api.presetTF(preset.value));
    } catch (e) {
      showError(e);
    }
  };
  const seed = $<HTMLInputElement>("seed");
  $("random-tf").onclick = async () => {
    try {
      setTF(v, await api.randomTF(Number(seed.value)));
      seed.value = String(Number(seed.value) + 1);
    } catch (e) {
      showError(e);
    }
  };
  const tfFile = $<HTMLInputElement>("tf-import");
  tfFile.onchange = async () => {
    const f = tfFile.files?.[0];
    if (!f) return;
    try {
      setTF(v, await api.importTF(f, f.name));
    } catch (e) {
      showError(e);
    }
    tfFile.value = "";
  };
  $("tf-export").onclick = async () => {
    try {
      const { name, blob } = await api.exportTF(v.editor.model.toMessage(), $<HTMLSelectElement>("export-format").value);
      const a = document.createElement("a");
      a.href = URL.createObjectURL(blob);
      a.download = name;
      a.click();
    } catch (e) {
      showError(e);
    }
  };
}

/** The server's presets and export formats in their menus. */
export function fillTFMenus(info: api.Info): void {
  const preset = $<HTMLSelectElement>("preset");
  for (const name of info.presets ?? []) preset.add(new Option(name, name));
  const fmt = $<HTMLSelectElement>("export-format");
  for (const name of info.export_formats ?? []) fmt.add(new Option(name, name));
}
