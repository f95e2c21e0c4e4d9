// A TF edit (editor, colour map, preset, import…): new lookup table, a frame, and new AO.
import * as api from "./api";
import { scheduleAO } from "./aoupdates";
import { requestRender, updateOverlay } from "./frame";
import type { Viewer } from "./state";
import { lookupTable, type TFMessage, TFModel } from "./tfmodel";

export function onTFChange(v: Viewer, final: boolean): void {
  v.renderer.setLUT(lookupTable(v.editor.model.toMessage()));
  requestRender(v);
  if (v.state.mode !== "none") scheduleAO(v, final);
  updateOverlay(v);
}

export function setTF(v: Viewer, message: TFMessage): void {
  v.editor.model = new TFModel(api.checkTF(message));
  v.editor.draw();
  onTFChange(v, true);
}
