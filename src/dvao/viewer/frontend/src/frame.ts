// Frames: one per animation frame at most, their GPU time, and the notes on the image.
import { aoAgeText } from "./aotext";
import { $ } from "./dom";
import { seconds, slowFrameNote } from "./format";
import { saveView } from "./persist";
import type { Viewer } from "./state";

export function requestRender(v: Viewer): void {
  saveView(v); // the camera or the TF may have changed
  if (v.state.renderQueued) return;
  v.state.renderQueued = true;
  requestAnimationFrame(() => {
    v.state.renderQueued = false;
    renderNow(v);
  });
}

export function renderNow(v: Viewer): number {
  v.renderer.render(v.state.camera, v.state.settings);
  v.stats.frames++;
  return v.renderer.lastFrameMs;
}

/** Frame time (from the renderer's fence) and the slow-frame note on the image. */
export function onFrameTime(v: Viewer, ms: number): void {
  v.state.frameMs = ms;
  const now = performance.now();
  const d = v.state.drawing;
  if (d && now - ms >= d.uploadedAt) { // the first frame submitted after the AO's upload is done
    v.state.drawing = null;
    const onScreen = now - d.editAt;
    const last = v.stats.lastAO;
    if (last && last.job === d.job && last.method === d.method) last.onScreenMs = onScreen;
    if (v.state.statusJob === d.job) {
      v.state.statusLines.set(d.method, d.line(onScreen / 1000));
      $("ao-status").textContent = [...v.state.statusLines.values()].join("\n");
    }
  }
  $("frame-time").textContent = `${v.canvas.width}×${v.canvas.height} · ${ms < 1000 ? `${Math.round(ms)} ms` : seconds(ms / 1000)} per frame`;
  const note = slowFrameNote(ms, v.renderer.rendererName);
  $("slow-note").textContent = note;
  $("slow-note").hidden = note === "";
}

/** The AO's name and age on the image. */
export function updateOverlay(v: Viewer): void {
  $("ao-age").textContent = aoAgeText(v.state, performance.now());
}
