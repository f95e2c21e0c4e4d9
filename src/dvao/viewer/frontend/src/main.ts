// The viewer page: wires the renderer, the TF editor and the AO updates to the server.
import { progressLine, round, seconds, slowFrameNote } from "./format";
import * as api from "./api";
import { type CameraState, defaultCamera, orbit, panBy, type Vec3, zoomBy } from "./camera";
import { defaultSettings, Renderer, type RenderSettings } from "./renderer";
import { TFEditor } from "./tfeditor";
import { COLOR_MAPS, lookupTable, type TFMessage, TFModel } from "./tfmodel";
import { worldBox } from "./volume";

const $ = <T extends HTMLElement = HTMLElement>(id: string) => document.getElementById(id) as T;
const METHOD_NAMES: Record<string, string> = { none: "none", auto: "auto", lao: "LAO", dvao: "DVAO", mc: "ground truth" };
/** What each AO mode is, in the panel under the menu; {rays}: the ground truth's. */
const METHOD_HELP: Record<string, string> = {
  none: "No ambient occlusion: the TF's colours with Phong shading only.",
  auto: "The fastest method that the committed quality benchmark puts at SSIM-2D ≥ 0.90 on this AO grid; the menu names it.",
  lao: "LAO, Local Ambient Occlusion (Hernell et al. 2010): a few short rays per voxel that also spread light. Fast, but only an approximation of the ground truth.",
  dvao: "DVAO, Deep Volumetric AO: a small 3D network that corrects 8-ray Monte Carlo. Fast and close to the ground truth.",
  mc: "Ground truth: Monte Carlo ray marching, {rays} rays per voxel (the paper's definition of AO). Exact, and the slowest.",
};
const REFINE_HELP = "After auto, LAO or DVAO, the ground truth is computed behind it and replaces it when done " +
  "(the image says which AO it shows). Untick to compare LAO and DVAO.";
const REFINE_OFF_HELP = "Only with auto, LAO or DVAO: in this mode there is nothing to replace.";

interface Stats {
  aoUploads: number; // AO textures uploaded since the page opened
  lastAO: null | { seq: number; job: number; method: string; seconds: number; latencyMs: number; uploadMs: number };
  events: api.AOEvent[];
  frames: number;
}

const params = new URLSearchParams(location.search);
const size = Math.max(16, Math.min(2048, Number(params.get("size")) || 512));
const canvas = $<HTMLCanvasElement>("canvas");
canvas.width = size;
canvas.height = size;

const state = {
  camera: defaultCamera() as CameraState,
  settings: defaultSettings() as RenderSettings,
  mode: "none",
  refine: true,
  job: 0,
  editAt: new Map<number, number>(), // job -> time of the edit that started it
  info: null as any,
  box: [1, 1, 1] as Vec3,
  /** The AO on screen: which method, for which job, when it arrived (ms, performance.now()). */
  shown: null as null | { method: string; job: number; at: number; seconds: number; final: boolean },
  frameMs: null as number | null, // the last frame's time until the GPU finished it
};
const stats: Stats = { aoUploads: 0, lastAO: null, events: [], frames: 0 };
let renderer: Renderer; // created in main(), so that a browser without WebGL2 sees the message
let editor: TFEditor;
let dirty = false;

function showError(e: unknown): void {
  const el = $("error");
  el.textContent = e instanceof Error ? e.message : String(e);
  el.hidden = false;
  setTimeout(() => (el.hidden = true), 8000);
}

function requestRender(): void {
  if (dirty) return;
  dirty = true;
  requestAnimationFrame(() => {
    dirty = false;
    renderNow();
  });
}

function renderNow(): number {
  renderer.render(state.camera, state.settings);
  stats.frames++;
  return renderer.lastFrameMs;
}

/** Frame time (from the renderer's fence) and the slow-frame note on the image. */
function onFrameTime(ms: number): void {
  state.frameMs = ms;
  $("frame-time").textContent = `${canvas.width}×${canvas.height} · ${ms < 1000 ? `${Math.round(ms)} ms` : seconds(ms / 1000)} per frame`;
  const note = slowFrameNote(ms, renderer.rendererName);
  $("slow-note").textContent = note;
  $("slow-note").hidden = note === "";
}

/** The active AO and its age on the image: "AO: LAO · 4 s old", and whether a newer
 * TF edit is still being computed. */
function aoAgeText(now: number): string {
  if (state.mode === "none" || !state.shown) return state.mode === "none" ? "AO: off" : "AO: none yet (computing…)";
  const sh = state.shown;
  const auto = sh.method === "auto" && state.info?.auto ? ` (${state.info.auto.method})` : "";
  const parts = [`AO: ${METHOD_NAMES[sh.method] ?? sh.method}${auto}`, `${seconds((now - sh.at) / 1000)} old`];
  if (sh.job < state.job) parts.push("for an earlier TF, updating…");
  else if (!sh.final) parts.push("ground truth follows");
  return parts.join(" · ");
}

function updateOverlay(): void {
  $("ao-age").textContent = aoAgeText(performance.now());
}

// ------------------------------------------------------------------------------------- AO
let submitTimer: number | undefined;
let lastSubmit = 0;

function scheduleAO(final: boolean): void {
  const wait = final ? 0 : Math.max(0, 150 - (performance.now() - lastSubmit));
  clearTimeout(submitTimer);
  submitTimer = window.setTimeout(() => void submitAO(), wait);
}

async function submitAO(): Promise<void> {
  lastSubmit = performance.now();
  const editAt = performance.now();
  try {
    const job = await api.submitAO(editor.model.toMessage(), state.mode, state.refine);
    state.job = Math.max(state.job, job);
    state.editAt.set(job, editAt);
    if (state.mode === "none") {
      renderer.setAO(null);
      state.shown = null;
      $("ao-status").textContent = "AO off";
      updateOverlay();
      requestRender();
    }
  } catch (e) {
    showError(e);
  }
}

const lines = new Map<string, string>(); // status line per method of the newest job
let linesJob = 0;

async function handleEvent(e: api.AOEvent): Promise<void> {
  stats.events.push(e);
  if (stats.events.length > 200) stats.events.shift();
  if (e.job < state.job || e.method === "none") return;
  const name = METHOD_NAMES[e.method] ?? e.method;
  if (e.job > linesJob) {
    lines.clear();
    linesJob = e.job;
  }
  const show = (text: string) => {
    lines.set(e.method, text);
    $("ao-status").textContent = [...lines.values()].join("\n");
  };
  if (e.state === "running") show(progressLine(name, null, null, e.estimate));
  else if (e.state === "progress") show(progressLine(name, e.seconds, e.fraction, e.estimate));
  else if (e.state === "unavailable") show(`${name}: ${e.message}`);
  else if (e.state === "error") show(`${name} failed: ${e.message}`);
  else if (e.state === "done") {
    const t0 = performance.now();
    const vol = await api.getVolume(`/api/ao/volume/${e.seq}`);
    if (e.job < state.job) return; // a newer edit came while downloading
    renderer.setAO(vol);
    renderer.gl.finish();
    const now = performance.now();
    const latencyMs = now - (state.editAt.get(e.job) ?? now);
    stats.aoUploads++;
    stats.lastAO = { seq: e.seq, job: e.job, method: e.method, seconds: e.seconds ?? 0, latencyMs,
      uploadMs: now - t0 };
    show(`${name} AO: ${(e.seconds ?? 0).toFixed(2)} s to compute, on screen ` +
      `${(latencyMs / 1000).toFixed(2)} s after the edit` + (e.final ? "" : " (ground truth follows)"));
    state.shown = { method: e.method, job: e.job, at: now, seconds: e.seconds ?? 0, final: e.final };
    updateOverlay();
    requestRender();
  }
}

async function pollAO(): Promise<void> {
  let after = 0;
  for (;;) {
    try {
      const { events, last } = await api.aoEvents(after, 25);
      after = last;
      for (const e of events) await handleEvent(e);
    } catch (e) {
      showError(e);
      await new Promise((r) => setTimeout(r, 1000));
    }
  }
}

// ------------------------------------------------------------------------------------- TF
function onTFChange(final: boolean): void {
  renderer.setLUT(lookupTable(editor.model.toMessage()));
  requestRender();
  if (state.mode !== "none") scheduleAO(final);
  updateOverlay();
}

/** The mode's explanation, and the refine box only where it means something. */
function showModeHelp(): void {
  const rays = String(state.info?.gt_rays ?? 512);
  let help = (METHOD_HELP[state.mode] ?? "").replace("{rays}", rays);
  if (state.mode === "dvao" && state.info && state.info.methods.dvao !== "ok") help = `DVAO: ${state.info.methods.dvao}`;
  $("ao-mode-help").textContent = help;
  for (const o of Array.from($<HTMLSelectElement>("ao-mode").options)) o.title = (METHOD_HELP[o.value] ?? "").replace("{rays}", rays);
  const applies = ["auto", "lao", "dvao"].includes(state.mode);
  const refine = $<HTMLInputElement>("ao-refine");
  refine.disabled = !applies;
  $("ao-refine-label").classList.toggle("disabled", !applies);
  $("ao-refine-help").textContent = applies ? REFINE_HELP : REFINE_OFF_HELP;
}

function setTF(message: TFMessage): void {
  editor.model = new TFModel(api.checkTF(message));
  editor.draw();
  onTFChange(true);
}

// --------------------------------------------------------------------------------- volume
async function loadVolume(info: any): Promise<void> {
  state.info = info;
  state.box = worldBox(info.shape, info.spacing);
  $("volume-name").textContent = info.name;
  const [hist, vol] = await Promise.all([api.getJSON("/api/histogram"), api.getVolume("/api/volume/intensity")]);
  renderer.setIntensity(vol, state.box);
  renderer.setAO(null);
  editor.histogram = hist.counts;
  const norm = info.normalization ?? {};
  // The editor's x axis in data units: TF x = 0 … 1 stands for low … high (HU for CT).
  editor.dataAxis = { low: norm.low, high: norm.high, unit: info.data_unit ?? null };
  $("volume-info").textContent = `${info.shape.join("×")} voxels (z, y, x), spacing ` +
    `${info.spacing.map((s: number) => s.toPrecision(3)).join(" × ")} mm; TF x=0…1 ↔ data ${round(norm.low)} … ${round(norm.high)}${info.data_unit ? ` ${info.data_unit}` : ""}`;
  $("ao-grid").textContent = info.ao_reduced
    ? `AO is computed on a reduced ${info.ao_shape.join("×")} grid for speed (same box).`
    : `AO grid ${info.ao_shape.join("×")} (the volume's own).`;
  $("ao-grid").title = $("ao-grid").textContent ?? "";
  const dvao = $<HTMLSelectElement>("ao-mode").querySelector<HTMLOptionElement>('option[value="dvao"]')!;
  dvao.textContent = info.methods.dvao === "ok" ? "DVAO" : `DVAO (${info.methods.dvao})`;
  // auto: the quality benchmark's pick for this grid (the fastest method at SSIM-2D ≥ 0.90).
  const auto = $<HTMLSelectElement>("ao-mode").querySelector<HTMLOptionElement>('option[value="auto"]')!;
  auto.textContent = info.auto ? `auto: ${info.auto.method}` : "auto";
  auto.title = info.auto?.why ?? "";
  const first = info.first_tf ? `Opened with ${info.first_tf}.` : "";
  $("tf-first").textContent = first;
  $("tf-first").title = first;
  showModeHelp();
  setTF(await api.getJSON("/api/tf/initial"));
}

async function afterOpen(r: Response | any): Promise<void> {
  // Job ids keep increasing across volumes (server-wide), so older jobs' events stay ignored.
  await loadVolume(r instanceof Response ? await r.json() : r);
}

// ------------------------------------------------------------------------------- controls
function bindControls(): void {
  const mode = $<HTMLSelectElement>("ao-mode");
  mode.onchange = () => {
    state.mode = mode.value;
    showModeHelp();
    updateOverlay();
    void submitAO();
  };
  const refine = $<HTMLInputElement>("ao-refine");
  refine.onchange = () => (state.refine = refine.checked);
  const bindRange = (id: string, set: (v: number) => void) => {
    const el = $<HTMLInputElement>(id);
    el.oninput = () => {
      set(Number(el.value));
      requestRender();
    };
  };
  const bindCheck = (id: string, set: (v: boolean) => void) => {
    const el = $<HTMLInputElement>(id);
    el.onchange = () => {
      set(el.checked);
      requestRender();
    };
  };
  bindRange("ao-strength", (v) => (state.settings.aoStrength = v));
  bindCheck("ao-only", (v) => (state.settings.aoOnly = v));
  bindCheck("jitter", (v) => (state.settings.jitter = v));
  bindCheck("shading", (v) => (state.settings.shading = v));
  bindCheck("clip", (v) => (state.settings.clip.enabled = v));
  const axis = $<HTMLSelectElement>("clip-axis");
  const offset = $<HTMLInputElement>("clip-offset");
  const updateClip = () => {
    const i = "xyz".indexOf(axis.value);
    state.settings.clip.normal = [0, 1, 2].map((k) => (k === i ? 1 : 0)) as Vec3;
    state.settings.clip.offset = Number(offset.value) * 0.5 * state.box[i];
    requestRender();
  };
  axis.onchange = updateClip;
  offset.oninput = updateClip;
  const step = $<HTMLSelectElement>("step");
  step.onchange = () => {
    state.settings.step = Number(step.value);
    requestRender();
  };
  $("reset-camera").onclick = () => {
    state.camera = defaultCamera();
    requestRender();
  };

  const cmap = $<HTMLSelectElement>("colormap");
  cmap.innerHTML = `<option value="">–</option>` + Object.keys(COLOR_MAPS).map((n) => `<option>${n}</option>`).join("");
  cmap.onchange = () => {
    if (!cmap.value) return;
    editor.model.color = COLOR_MAPS[cmap.value].map((p) => [...p] as [number, number, number, number]);
    editor.draw();
    onTFChange(true);
  };
  const preset = $<HTMLSelectElement>("preset");
  preset.onchange = async () => {
    if (!preset.value) return;
    try {
      setTF(await api.getJSON(`/api/presets/${encodeURIComponent(preset.value)}`));
    } catch (e) {
      showError(e);
    }
  };
  const seed = $<HTMLInputElement>("seed");
  $("random-tf").onclick = async () => {
    try {
      setTF(await api.postJSON("/api/tf/random", { seed: Number(seed.value) }));
      seed.value = String(Number(seed.value) + 1);
    } catch (e) {
      showError(e);
    }
  };
  const tfFile = $<HTMLInputElement>("tf-import");
  tfFile.onchange = async () => {
    const f = tfFile.files?.[0];
    if (!f) return;
    try {
      setTF(await (await api.postFile("/api/tf/import", f, f.name)).json());
    } catch (e) {
      showError(e);
    }
    tfFile.value = "";
  };
  $("tf-export").onclick = async () => {
    try {
      const format = $<HTMLSelectElement>("export-format").value;
      const r = await fetch("/api/tf/export", {
        method: "POST",
        headers: { "X-Dvao-Client": "1", "Content-Type": "application/json" },
        body: JSON.stringify({ tf: editor.model.toMessage(), format }),
      });
      if (!r.ok) throw new Error((await r.json()).error);
      const name = /filename="([^"]+)"/.exec(r.headers.get("Content-Disposition") ?? "")?.[1] ?? "tf.json";
      const a = document.createElement("a");
      a.href = URL.createObjectURL(await r.blob());
      a.download = name;
      a.click();
    } catch (e) {
      showError(e);
    }
  };
  const vfile = $<HTMLInputElement>("volume-upload");
  vfile.onchange = async () => {
    const f = vfile.files?.[0];
    if (!f) return;
    try {
      $("volume-info").textContent = `uploading ${f.name}…`;
      await afterOpen(await api.postFile("/api/volume/upload", f, f.name));
    } catch (e) {
      showError(e);
    }
    vfile.value = "";
  };
  $("open-path-button").onclick = async () => {
    try {
      await afterOpen(await api.postJSON("/api/volume/open", { path: $<HTMLInputElement>("open-path").value }));
    } catch (e) {
      showError(e);
    }
  };

  // Camera: drag orbits, shift/right-drag pans, wheel zooms.
  let last: [number, number] | null = null;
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
    requestRender();
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    state.camera = zoomBy(state.camera, e.deltaY);
    requestRender();
  }, { passive: false });
}

async function main(): Promise<void> {
  renderer = new Renderer(canvas);
  renderer.onFrameTime = onFrameTime;
  const info = await api.getJSON("/api/info");
  editor = new TFEditor($<HTMLCanvasElement>("tf-editor"), new TFModel({ opacity: [[0, 0]], color: [] }), onTFChange);
  bindControls();
  const preset = $<HTMLSelectElement>("preset");
  for (const name of info.presets ?? []) preset.add(new Option(name, name));
  const fmt = $<HTMLSelectElement>("export-format");
  for (const name of info.export_formats ?? []) fmt.add(new Option(name, name));
  $("open-path-row").hidden = !info.open_path;
  await loadVolume(info);
  updateOverlay();
  setInterval(updateOverlay, 1000);
  void pollAO();
}

// Hooks for end-to-end tests and benchmarks (read-only use by people is harmless).
const ready = main().catch((e) => {
  showError(e);
  throw e;
});
(window as any).dvao = {
  ready, state, stats,
  get renderer() {
    return renderer;
  },
  /** Render one frame and wait for it (a 1-pixel read-back); returns milliseconds. */
  renderNow: () => {
    const t0 = performance.now();
    renderNow();
    const gl = renderer.gl;
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
    return performance.now() - t0;
  },
  readPixels: () => Array.from(renderer.readPixels()),
  setCamera: (c: Partial<CameraState>) => {
    state.camera = { ...state.camera, ...c };
    requestRender();
  },
  setSettings: (s: Partial<RenderSettings>) => {
    state.settings = { ...state.settings, ...s };
    requestRender();
  },
  setTF: (m: TFMessage) => setTF(m),
  tf: () => editor.model.toMessage(),
  editorPixel: (x: number, a: number) => editor.toPixel(x, a),
  /** The ticks and titles of the TF editor's axes, as last drawn. */
  editorAxes: () => editor.axes,
};
