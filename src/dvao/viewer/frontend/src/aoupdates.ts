// AO updates: requests after TF edits (at most every 150 ms while dragging), and the server's
// events, long-polled, into the status lines and the AO texture.
import * as api from "./api";
import { METHOD_NAMES } from "./aotext";
import { $, showError } from "./dom";
import { progressLine } from "./format";
import { requestRender, updateOverlay } from "./frame";
import type { Viewer } from "./state";

export function scheduleAO(v: Viewer, final: boolean): void {
  const s = v.state;
  const wait = final ? 0 : Math.max(0, 150 - (performance.now() - s.lastSubmit));
  clearTimeout(s.submitTimer);
  s.submitTimer = window.setTimeout(() => void submitAO(v), wait);
}

export async function submitAO(v: Viewer): Promise<void> {
  const s = v.state;
  s.lastSubmit = performance.now();
  const editAt = performance.now();
  s.submitting++;
  try {
    const job = await api.submitAO(v.editor.model.toMessage(), s.mode, s.refine);
    s.job = Math.max(s.job, job);
    s.editAt.set(job, editAt);
    if (s.mode === "none") {
      v.renderer.setAO(null);
      s.shown = null;
      $("ao-status").textContent = "AO off";
      updateOverlay(v);
      requestRender(v);
    }
  } catch (e) {
    showError(e);
  } finally {
    s.submitting--;
  }
}

async function handleEvent(v: Viewer, e: api.AOEvent): Promise<void> {
  const { state, stats } = v;
  stats.events.push(e);
  if (stats.events.length > 200) stats.events.shift();
  if (e.job < state.job || e.method === "none") return;
  // Jobs of an earlier page (before a reload) or of another tab are not this page's: its TF and
  // mode may differ. Before this page has a job number, only a request in flight can be its own.
  if (state.job === 0 && state.submitting === 0) return;
  const name = METHOD_NAMES[e.method] ?? e.method;
  if (e.job > state.statusJob) {
    state.statusLines.clear();
    state.statusJob = e.job;
  }
  const show = (text: string) => {
    state.statusLines.set(e.method, text);
    $("ao-status").textContent = [...state.statusLines.values()].join("\n");
  };
  if (e.state === "running") show(progressLine(name, null, null, e.estimate));
  else if (e.state === "progress") show(progressLine(name, e.seconds, e.fraction, e.estimate));
  else if (e.state === "unavailable") show(`${name}: ${e.message}`);
  else if (e.state === "error") show(`${name} failed: ${e.message}`);
  else if (e.state === "done") {
    const t0 = performance.now();
    const vol = await api.getVolume(`/api/ao/volume/${e.seq}`);
    if (e.job < state.job) return; // a newer edit came while downloading
    v.renderer.setAO(vol);
    v.renderer.gl.finish();
    const now = performance.now();
    const latencyMs = now - (state.editAt.get(e.job) ?? now);
    stats.aoUploads++;
    stats.lastAO = { seq: e.seq, job: e.job, method: e.method, seconds: e.seconds ?? 0, latencyMs,
      uploadMs: now - t0, onScreenMs: null };
    const grid = e.grid ? ` on ${e.grid.join("×")}` : "";
    const next = e.final ? "" : e.preview ? " (preview grid; the AO grid's follows)" : " (ground truth follows)";
    const c = e.confidence;
    const doubt = c && !c.trusted
      ? ` — the learned AO is not trusted here (disagreement ${c.disagreement.toFixed(3)} > ${c.threshold})`
        + (c.fallback ? `: ${c.fallback} shown` : "") : "";
    const computed = `${name} AO: ${(e.seconds ?? 0).toFixed(2)} s to compute${grid}${doubt}`;
    show(`${computed}, drawing…${next}`);
    state.drawing = { job: e.job, method: e.method, editAt: state.editAt.get(e.job) ?? now, uploadedAt: now,
      line: (s) => `${computed}, on screen ${s.toFixed(2)} s after the edit${next}` };
    state.shown = { method: e.method, job: e.job, at: now, seconds: e.seconds ?? 0, final: e.final };
    updateOverlay(v);
    requestRender(v);
  }
}

/** Long-polls the AO events after event ``after`` (the last one before this page started: older
 * events, and the AO volumes they name, belong to earlier pages) for as long as the page is open. */
export async function pollAO(v: Viewer, after: number): Promise<void> {
  for (;;) {
    try {
      const { events, last } = await api.aoEvents(after, 25);
      after = last;
      for (const e of events) await handleEvent(v, e);
    } catch (e) {
      showError(e);
      await new Promise((r) => setTimeout(r, 1000));
    }
  }
}
