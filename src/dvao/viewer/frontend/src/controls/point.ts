// The selected TF point by value: its position in data units (HU for CT), its opacity, and the
// TF colour there (a colour point is set at its position).
import { $ } from "../dom";
import type { Viewer } from "../state";
import { onTFChange } from "../tfedits";
import { type ColorPoint, interp } from "../tfmodel";

export function bindPointEditor(v: Viewer): void {
  const x = $<HTMLInputElement>("point-x");
  const a = $<HTMLInputElement>("point-a");
  const color = $<HTMLInputElement>("point-color");
  const show = () => showPoint(v);
  v.editor.onSelect = show;
  v.onPointChange = show;
  const edit = () => {
    const i = v.editor.selected;
    if (i < 0) return;
    const [low, high] = dataRange(v);
    const pos = (Number(x.value) - low) / (high - low);
    if (!Number.isFinite(pos) || !Number.isFinite(Number(a.value))) return show();
    v.editor.model.move(i, pos, Number(a.value));
    v.editor.draw();
    onTFChange(v, true);
  };
  x.onchange = edit;
  a.onchange = edit;
  color.oninput = () => {
    const i = v.editor.selected;
    if (i < 0) return;
    setColorAt(v, v.editor.model.opacity[i][0], hexToRGB(color.value));
    v.editor.draw();
    onTFChange(v, true);
  };
  show();
}

function dataRange(v: Viewer): [number, number] {
  const d = v.editor.dataAxis;
  return d && Number.isFinite(d.low) && Number.isFinite(d.high) && d.high > d.low ? [d.low, d.high] : [0, 1];
}

export function showPoint(v: Viewer): void {
  const i = v.editor.selected;
  const pts = v.editor.model.opacity;
  const on = i >= 0 && i < pts.length;
  for (const id of ["point-x", "point-a", "point-color"]) $<HTMLInputElement>(id).disabled = !on;
  const unit = v.editor.dataAxis?.unit ?? "";
  $("point-unit").textContent = unit;
  $("point-label").textContent = on ? `Point ${i + 1} of ${pts.length}` : "Point (click one)";
  if (!on) {
    for (const id of ["point-x", "point-a"]) $<HTMLInputElement>(id).value = "";
    return;
  }
  const [low, high] = dataRange(v);
  const [px, pa] = pts[i];
  if (document.activeElement !== $("point-x")) $<HTMLInputElement>("point-x").value = String(+(low + px * (high - low)).toPrecision(6));
  if (document.activeElement !== $("point-a")) $<HTMLInputElement>("point-a").value = String(+pa.toFixed(4));
  $<HTMLInputElement>("point-color").value = rgbToHex(colorAt(v.editor.model.color, px));
}

function colorAt(color: ColorPoint[], x: number): [number, number, number] {
  if (!color.length) return [1, 1, 1];
  const xs = color.map((p) => p[0]);
  return [1, 2, 3].map((c) => interp(x, xs, color.map((p) => p[c]))) as [number, number, number];
}

/** A colour point at `x` (replacing one there); a TF without colours (white) gets white ends
 * first, so that the colour holds only near its point. */
export function setColorAt(v: Viewer, x: number, rgb: [number, number, number]): void {
  const m = v.editor.model;
  if (!m.color.length) m.color = [[0, 1, 1, 1], [1, 1, 1, 1]];
  const j = m.color.findIndex((p) => Math.abs(p[0] - x) < 1e-9);
  if (j >= 0) m.color[j] = [m.color[j][0], ...rgb];
  else {
    m.color.push([x, ...rgb]);
    m.color.sort((p, q) => p[0] - q[0]);
  }
}

export function hexToRGB(hex: string): [number, number, number] {
  const n = parseInt(hex.slice(1), 16);
  return [(n >> 16) & 255, (n >> 8) & 255, n & 255].map((c) => c / 255) as [number, number, number];
}

export function rgbToHex(rgb: [number, number, number]): string {
  return "#" + rgb.map((c) => Math.round(Math.min(1, Math.max(0, c)) * 255).toString(16).padStart(2, "0")).join("");
}
