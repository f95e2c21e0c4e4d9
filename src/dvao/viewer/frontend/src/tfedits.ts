// A TF edit (editor, colour map, preset, import, undo…): new lookup table, a frame (which saves
// the page's view, frame.ts), new AO, and for a finished edit a step of the undo history.
import * as api from "./api";
import { scheduleAO } from "./aoupdates";
import { $ } from "./dom";
import { requestRender, updateOverlay } from "./frame";
import type { Viewer } from "./state";
import { lookupTable, type TFMessage, TFModel } from "./tfmodel";

export function onTFChange(v: Viewer, final: boolean, record = true): void {
  v.renderer.setLUT(lookupTable(v.editor.model.toMessage()));
  requestRender(v);
  if (v.state.mode !== "none") scheduleAO(v, final);
  updateOverlay(v);
  if (final) {
    if (record) v.history.record(v.editor.model.toMessage());
    showHistory(v);
  }
  v.onPointChange?.();
}

/** Replace the TF; `fresh` starts a new undo history (a new volume or window). */
export function setTF(v: Viewer, message: TFMessage, fresh = false): void {
  v.editor.model = new TFModel(api.checkTF(message));
  v.editor.select(-1);
  v.editor.draw();
  if (fresh) v.history.reset(v.editor.model.toMessage());
  onTFChange(v, true);
}

export function undo(v: Viewer): void {
  const tf = v.history.undo();
  if (tf) applyStep(v, tf);
}

export function redo(v: Viewer): void {
  const tf = v.history.redo();
  if (tf) applyStep(v, tf);
}

function applyStep(v: Viewer, tf: TFMessage): void {
  v.editor.model = new TFModel(tf);
  v.editor.select(-1);
  v.editor.draw();
  onTFChange(v, true, false);
}

function showHistory(v: Viewer): void {
  $<HTMLButtonElement>("undo").disabled = !v.history.canUndo;
  $<HTMLButtonElement>("redo").disabled = !v.history.canRedo;
}
