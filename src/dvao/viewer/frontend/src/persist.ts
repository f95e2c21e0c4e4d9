// The page's view of each volume (TF and camera) kept in the browser's localStorage, so that a
// reload shows what was there. The key names the volume and its intensity window: a TF is a
// function of the normalised intensity, which another window changes.
import type { CameraState } from "./camera";
import type { Viewer } from "./state";
import type { TFMessage } from "./tfmodel";

const PREFIX = "dvao-view:";
let timer: ReturnType<typeof setTimeout> | undefined;

export function viewKey(v: Viewer): string | null {
  const info = v.state.info;
  if (!info) return null;
  const n = info.normalization;
  return `${PREFIX}${info.name}|${info.shape.join("x")}|${n.low}|${n.high}`;
}

/** Save the TF and camera soon (at most every 300 ms). */
export function saveView(v: Viewer): void {
  clearTimeout(timer);
  timer = setTimeout(() => saveViewNow(v), 300);
}

export function saveViewNow(v: Viewer): void {
  const key = viewKey(v);
  if (!key || !v.state.viewRestored) return; // nothing saved before this volume's view is set
  try {
    localStorage.setItem(key, JSON.stringify({ tf: v.editor.model.toMessage(), camera: v.state.camera }));
  } catch {
    /* storage full or off: the view is just not kept */
  }
}

/** The saved TF and camera of this volume, or null. */
export function savedView(v: Viewer): { tf: TFMessage; camera: CameraState } | null {
  const key = viewKey(v);
  if (!key) return null;
  try {
    const saved = JSON.parse(localStorage.getItem(key) ?? "null");
    const c = saved?.camera;
    const fine = c && ["azimuth", "elevation", "zoom", "fov"].every((k) => Number.isFinite(c[k])) &&
      Array.isArray(c.pan) && c.pan.length === 2 && c.pan.every(Number.isFinite) &&
      (c.projection === "perspective" || c.projection === "orthographic");
    return fine && saved.tf ? saved : null;
  } catch {
    return null;
  }
}
