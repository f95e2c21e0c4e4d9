// The viewer page: creates the state, the renderer and the TF editor, binds the controls
// (controls/*.ts) and starts the AO updates (aoupdates.ts).
import * as api from "./api";
import { pollAO } from "./aoupdates";
import { bindAOMode, startAO } from "./controls/aomode";
import { bindMouse } from "./controls/mouse";
import { bindPointEditor } from "./controls/point";
import { bindSettings } from "./controls/settings";
import { bindShortcuts } from "./controls/shortcuts";
import { bindTFControls, fillTFMenus } from "./controls/tf";
import { bindViewControls } from "./controls/view";
import { bindVolumeControls } from "./controls/volume";
import { $, showError } from "./dom";
import { onFrameTime, updateOverlay } from "./frame";
import { TFHistory } from "./history";
import { exposeHooks } from "./hooks";
import { loadVolume } from "./loadvolume";
import { Renderer } from "./renderer";
import { initialState, initialStats, type Stats, type Viewer, type ViewerState } from "./state";
import { TFEditor } from "./tfeditor";
import { onTFChange } from "./tfedits";
import { TFModel } from "./tfmodel";

/** Starts the page; `started` hears the viewer as soon as it exists. */
async function start(state: ViewerState, stats: Stats, started: (v: Viewer) => void): Promise<void> {
  const params = new URLSearchParams(location.search);
  const size = Math.max(16, Math.min(2048, Number(params.get("size")) || 512));
  const canvas = $<HTMLCanvasElement>("canvas");
  canvas.width = size;
  canvas.height = size;
  // The renderer is made here, so that a browser without WebGL2 sees the message.
  const renderer = new Renderer(canvas);
  const v = { state, stats, canvas, renderer, history: new TFHistory() } as Viewer; // the editor follows
  renderer.onFrameTime = (ms) => onFrameTime(v, ms);
  const info = await api.getInfo();
  const before = (await api.aoEvents(0, 0)).last; // events up to here are earlier pages'
  v.editor = new TFEditor($<HTMLCanvasElement>("tf-editor"), new TFModel({ opacity: [[0, 0]], color: [] }),
    (final) => onTFChange(v, final));
  started(v);
  bindAOMode(v);
  bindViewControls(v);
  bindTFControls(v);
  bindVolumeControls(v, info);
  bindMouse(v);
  bindPointEditor(v);
  bindSettings(v);
  bindShortcuts(v);
  fillTFMenus(info);
  await loadVolume(v, info);
  startAO(v, info);
  updateOverlay(v);
  setInterval(() => updateOverlay(v), 1000);
  void pollAO(v, before);
}

const state = initialState();
const stats = initialStats();
const hooks = exposeHooks(state, stats); // window.dvao, for tests and the benchmark
hooks.ready = start(state, stats, hooks.attach).catch((e) => {
  showError(e);
  throw e;
});
