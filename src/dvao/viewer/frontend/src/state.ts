// The viewer's one mutable state, and the context that every part of the page is handed.
import type { AOEvent, Info } from "./api";
import { type CameraState, defaultCamera, type Vec3 } from "./camera";
import { defaultSettings, type Renderer, type RenderSettings } from "./renderer";
import type { TFHistory } from "./history";
import type { TFEditor } from "./tfeditor";

export interface ViewerState {
  camera: CameraState;
  settings: RenderSettings;
  mode: string; // the AO mode of the menu
  refine: boolean; // replace by ground truth
  job: number; // the newest AO job this page submitted (0: none yet)
  submitting: number; // AO requests of this page still waiting for their job number
  editAt: Map<number, number>; // job -> time of the edit that started it
  info: Info | null;
  box: Vec3;
  /** The AO on screen: which method, for which job, when it arrived (ms, performance.now()). */
  shown: null | { method: string; job: number; at: number; seconds: number; final: boolean };
  frameMs: number | null; // the last frame's time until the GPU finished it
  renderQueued: boolean; // a frame is requested for the next animation frame
  submitTimer: number | undefined; // the pending AO request while a point is dragged
  lastSubmit: number; // when the last AO request was sent (ms)
  statusLines: Map<string, string>; // the status line of each method of the newest job
  statusJob: number; // the job those lines are of
  /** An AO uploaded but not yet in a finished frame: its status line is completed, with the time
   * from the edit until that frame finished, by the first frame submitted after the upload. */
  drawing: null | { job: number; method: string; editAt: number; uploadedAt: number; line: (onScreenS: number) => string };
  /** The last AO mode other than none (the A key turns AO back on in it). */
  lastMode: string;
  /** This volume's view (saved TF and camera, or its first TF) is set: from now on it is saved. */
  viewRestored: boolean;
}

export interface Stats {
  aoUploads: number; // AO textures uploaded since the page opened
  /** ``latencyMs``: edit → AO texture uploaded; ``onScreenMs``: edit → the first frame with it
   * finished on the GPU (null until then). */
  lastAO: null | { seq: number; job: number; method: string; seconds: number; latencyMs: number; uploadMs: number;
    onScreenMs: number | null };
  events: AOEvent[];
  frames: number;
}

/** What the modules share: the state, the counters for tests, and the page's long-lived parts. */
export interface Viewer {
  state: ViewerState;
  stats: Stats;
  canvas: HTMLCanvasElement;
  renderer: Renderer;
  editor: TFEditor;
  history: TFHistory;
  /** Hears every TF change (the point editor's fields follow it). */
  onPointChange?: () => void;
}

export function initialState(): ViewerState {
  return {
    camera: defaultCamera(),
    settings: defaultSettings(),
    mode: "none",
    refine: true,
    job: 0,
    submitting: 0,
    editAt: new Map(),
    info: null,
    box: [1, 1, 1],
    shown: null,
    frameMs: null,
    renderQueued: false,
    submitTimer: undefined,
    lastSubmit: 0,
    statusLines: new Map(),
    statusJob: 0,
    drawing: null,
    lastMode: "auto",
    viewRestored: false,
  };
}

export function initialStats(): Stats {
  return { aoUploads: 0, lastAO: null, events: [], frames: 0 };
}
