// Render settings: AO strength, AO only, jitter, shading, clipping plane, step, camera reset,
// screenshots; and the panel's tabs.
import { defaultCamera, type Vec3 } from "../camera";
import { $, showError } from "../dom";
import { requestRender } from "../frame";
import { download, screenshot } from "../screenshot";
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
  const strength = $<HTMLInputElement>("ao-strength");
  const strengthValue = $<HTMLInputElement>("ao-strength-value");
  bindRange("ao-strength", (x) => {
    s.settings.aoStrength = x;
    strengthValue.value = String(x);
  });
  strengthValue.onchange = () => {
    const x = Math.min(1, Math.max(0, Number(strengthValue.value) || 0));
    s.settings.aoStrength = x;
    strength.value = strengthValue.value = String(x);
    requestRender(v);
  };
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
  $("reset-camera").onclick = () => resetCamera(v);
  $("screenshot").onclick = () => void saveScreenshot(v);
  bindTabs();
}

export function resetCamera(v: Viewer): void {
  v.state.camera = defaultCamera();
  requestRender(v);
}

/** Save the view as NAME-SIZE.png at the size in the screenshot field. */
export async function saveScreenshot(v: Viewer): Promise<void> {
  try {
    const size = Number($<HTMLInputElement>("shot-size").value);
    const stem = (v.state.info?.name ?? "view").replace(/\.[^.]*$/, "").replace(/[^A-Za-z0-9_-]/g, "_").slice(0, 60);
    download(await screenshot(v, size), `${stem || "view"}-${Math.round(size)}.png`);
  } catch (e) {
    showError(e);
  }
}

/** The panel's tabs: one shown at a time below the AO section. */
function bindTabs(): void {
  const tabs = Array.from(document.querySelectorAll<HTMLButtonElement>("#tabs [role=tab]"));
  for (const tab of tabs) {
    tab.onclick = () => {
      for (const t of tabs) {
        const on = t === tab;
        t.setAttribute("aria-selected", String(on));
        $(t.getAttribute("aria-controls")!).hidden = !on;
      }
    };
  }
}
