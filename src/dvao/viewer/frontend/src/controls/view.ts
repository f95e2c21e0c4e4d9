// Render settings: AO strength, AO only, jitter, shading, clipping plane, step, camera reset.
import { defaultCamera, type Vec3 } from "../camera";
import { $ } from "../dom";
import { requestRender } from "../frame";
import type { Viewer } from "../state";

export function bindViewControls(v: Viewer): void {
  const s = v.state;
  const bindRange = (id: string, set: (x: number) => void) => {
    const el = $<HTMLInputElement>(id);
    el.oninput = () => {
      set(Number(el.value));
      requestRender(v);
    };
  };
  const bindCheck = (id: string, set: (x: boolean) => void) => {
    const el = $<HTMLInputElement>(id);
    el.onchange = () => {
      set(el.checked);
      requestRender(v);
    };
  };
  bindRange("ao-strength", (x) => (s.settings.aoStrength = x));
  bindCheck("ao-only", (x) => (s.settings.aoOnly = x));
  bindCheck("jitter", (x) => (s.settings.jitter = x));
  bindCheck("shading", (x) => (s.settings.shading = x));
  bindCheck("clip", (x) => (s.settings.clip.enabled = x));
  const axis = $<HTMLSelectElement>("clip-axis");
  const offset = $<HTMLInputElement>("clip-offset");
  const updateClip = () => {
    const i = "xyz".indexOf(axis.value);
    s.settings.clip.normal = [0, 1, 2].map((k) => (k === i ? 1 : 0)) as Vec3;
    s.settings.clip.offset = Number(offset.value) * 0.5 * s.box[i];
    requestRender(v);
  };
  axis.onchange = updateClip;
  offset.oninput = updateClip;
  const step = $<HTMLSelectElement>("step");
  step.onchange = () => {
    s.settings.step = Number(step.value);
    requestRender(v);
  };
  $("reset-camera").onclick = () => {
    s.camera = defaultCamera();
    requestRender(v);
  };
}
