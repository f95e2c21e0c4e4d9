// The camera by mouse: drag orbits, shift/right-drag pans, wheel zooms.
import { orbit, panBy, zoomBy } from "../camera";
import { requestRender } from "../frame";
import type { Viewer } from "../state";

export function bindMouse(v: Viewer): void {
  const { canvas, state } = v;
  let last: [number, number] | null = null; // the pointer during a drag
  let panning = false;
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("mousedown", (e) => {
    last = [e.clientX, e.clientY];
    panning = e.shiftKey || e.button === 2;
  });
  window.addEventListener("mouseup", () => (last = null));
  window.addEventListener("mousemove", (e) => {
    if (!last) return;
    const dx = e.clientX - last[0];
    const dy = e.clientY - last[1];
    last = [e.clientX, e.clientY];
    const scale = canvas.height / canvas.getBoundingClientRect().height;
    state.camera = panning
      ? panBy(state.camera, state.box, dx * scale, dy * scale, canvas.height)
      : orbit(state.camera, dx, dy);
    requestRender(v);
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    state.camera = zoomBy(state.camera, e.deltaY);
    requestRender(v);
  }, { passive: false });
}
