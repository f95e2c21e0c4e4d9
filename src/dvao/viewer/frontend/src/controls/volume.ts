// Opening another volume: upload a file, or a server-side path (only with --open-root).
import * as api from "../api";
import { $, showError } from "../dom";
import { loadVolume } from "../loadvolume";
import type { Viewer } from "../state";

// Job ids keep increasing across volumes (server-wide), so older jobs' events stay ignored.
export function bindVolumeControls(v: Viewer, info: api.Info): void {
  const vfile = $<HTMLInputElement>("volume-upload");
  vfile.onchange = async () => {
    const f = vfile.files?.[0];
    if (!f) return;
    const note = $("volume-info").textContent; // the open volume's, put back if the upload fails
    try {
      $("volume-info").textContent = `uploading ${f.name}…`;
      await loadVolume(v, await api.uploadVolume(f, f.name));
    } catch (e) {
      $("volume-info").textContent = note;
      showError(e);
    }
    vfile.value = "";
  };
  $("open-path-button").onclick = async () => {
    try {
      await loadVolume(v, await api.openPath($<HTMLInputElement>("open-path").value));
    } catch (e) {
      showError(e);
    }
  };
  $("open-path-row").hidden = !info.open_path;
}
