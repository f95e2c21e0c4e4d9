// The TF's sources and sinks: colour maps, presets, random TFs, import (a preset list offers its
// presets to pick from; a colour map alone recolours the current opacity), export, undo and redo.
import * as api from "../api";
import { $, showError } from "../dom";
import { download } from "../screenshot";
import type { Viewer } from "../state";
import { onTFChange, redo, setTF, undo } from "../tfedits";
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
  const choiceRow = $("tf-choice-row");
  const choice = $<HTMLSelectElement>("tf-choice");
  let listFile: File | null = null; // the preset list whose presets the menu offers
  const use = (got: api.TFImport, file: File) => {
    if (got.kind === "tf") setTF(v, got.tf);
    else if (got.kind === "colors") {
      v.editor.model.color = got.color.map((p) => [...p] as [number, number, number, number]);
      v.editor.draw();
      onTFChange(v, true);
    } else {
      listFile = file;
      choice.innerHTML = "";
      choice.add(new Option("pick one…", ""));
      for (const c of got.choices) choice.add(new Option(c.colors_only ? `${c.name} (colours only)` : c.name, c.name));
      $("tf-choice-label").textContent = `${got.file} holds ${got.choices.length} presets:`;
      choiceRow.hidden = false;
    }
  };
  tfFile.onchange = async () => {
    const f = tfFile.files?.[0];
    if (!f) return;
    try {
      choiceRow.hidden = true;
      use(await api.importTF(f, f.name), f);
    } catch (e) {
      showError(e);
    }
    tfFile.value = "";
  };
  choice.onchange = async () => {
    if (!listFile || !choice.value) return;
    try {
      use(await api.importTF(listFile, listFile.name, choice.value), listFile);
    } catch (e) {
      showError(e);
    }
  };
  $("tf-export").onclick = async () => {
    try {
      const { name, blob } = await api.exportTF(v.editor.model.toMessage(), $<HTMLSelectElement>("export-format").value);
      download(blob, name);
    } catch (e) {
      showError(e);
    }
  };
  $("undo").onclick = () => undo(v);
  $("redo").onclick = () => redo(v);
}

/** The server's presets and export formats in their menus. */
export function fillTFMenus(info: api.Info): void {
  const preset = $<HTMLSelectElement>("preset");
  for (const name of info.presets ?? []) preset.add(new Option(name, name));
  const fmt = $<HTMLSelectElement>("export-format");
  for (const name of info.export_formats ?? []) fmt.add(new Option(name, name));
}
