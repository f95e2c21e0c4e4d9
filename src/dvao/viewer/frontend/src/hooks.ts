// Hooks for end-to-end tests and benchmarks, as window.dvao (read-only use by people is harmless).
import type { CameraState } from "./camera";
import { renderNow, requestRender } from "./frame";
import type { RenderSettings } from "./renderer";
import type { Stats, Viewer, ViewerState } from "./state";
import type { TFMessage } from "./tfmodel";
import { setTF } from "./tfedits";

/** Sets window.dvao; `attach` hands it the viewer once made, `ready` is the page's start. */
export function exposeHooks(state: ViewerState, stats: Stats): { attach: (v: Viewer) => void; ready?: Promise<void> } {
  let viewer: Viewer | undefined; // until attached, only state and stats are there
  const v = () => viewer!;
  const hooks = {
    ready: undefined as Promise<void> | undefined, state, stats,
    attach: (page: Viewer) => void (viewer = page),
    get renderer() {
      return viewer?.renderer;
    },
    /** Render one frame and wait for it (a 1-pixel read-back); returns milliseconds. */
    renderNow: () => {
      const t0 = performance.now();
      renderNow(v());
      const gl = v().renderer.gl;
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
      return performance.now() - t0;
    },
    readPixels: () => Array.from(v().renderer.readPixels()),
    setCamera: (c: Partial<CameraState>) => {
      state.camera = { ...state.camera, ...c };
      requestRender(v());
    },
    setSettings: (s: Partial<RenderSettings>) => {
      state.settings = { ...state.settings, ...s };
      requestRender(v());
    },
    setTF: (m: TFMessage) => setTF(v(), m),
    tf: () => v().editor.model.toMessage(),
    editorPixel: (x: number, a: number) => v().editor.toPixel(x, a),
    /** The ticks and titles of the TF editor's axes, as last drawn. */
    editorAxes: () => v().editor.axes,
  };
  (window as any).dvao = hooks;
  return hooks;
}
