// Keyboard shortcuts (not while typing in a field): R reset camera, A AO on/off, S screenshot,
// Ctrl+Z undo, Ctrl+Shift+Z or Ctrl+Y redo (also with Cmd on a Mac).
import type { Viewer } from "../state";
import { redo, undo } from "../tfedits";
import { setMode } from "./aomode";
import { resetCamera, saveScreenshot } from "./view";

export function bindShortcuts(v: Viewer): void {
  window.addEventListener("keydown", (e) => {
    const t = e.target as HTMLElement | null;
    if (t && (t.tagName === "INPUT" || t.tagName === "SELECT" || t.tagName === "TEXTAREA")) return;
    const key = e.key.toLowerCase();
    const mod = e.ctrlKey || e.metaKey;
    if (mod && (key === "y" || (key === "z" && e.shiftKey))) redo(v);
    else if (mod && key === "z") undo(v);
    else if (mod || e.altKey) return;
    else if (key === "r") resetCamera(v);
    else if (key === "a") setMode(v, v.state.mode === "none" ? v.state.lastMode : "none");
    else if (key === "s") void saveScreenshot(v);
    else return;
    e.preventDefault();
  });
}
