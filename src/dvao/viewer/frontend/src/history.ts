// Undo and redo of TF edits: every finished edit (a released drag, a preset, an import, a typed
// value…) is one step; a new volume or window starts a new history.
import type { TFMessage } from "./tfmodel";

export class TFHistory {
  private past: string[] = [];
  private future: string[] = [];
  private current: string | null = null;

  /** Start afresh at `tf` (nothing to undo). */
  reset(tf: TFMessage): void {
    this.past = [];
    this.future = [];
    this.current = JSON.stringify(tf);
  }

  /** A finished edit arrived at `tf`; an unchanged TF is no step. */
  record(tf: TFMessage): void {
    const s = JSON.stringify(tf);
    if (s === this.current) return;
    if (this.current !== null) this.past.push(this.current);
    if (this.past.length > 200) this.past.shift();
    this.current = s;
    this.future = [];
  }

  get canUndo(): boolean {
    return this.past.length > 0;
  }

  get canRedo(): boolean {
    return this.future.length > 0;
  }

  /** The TF before the current one (null: nothing to undo). */
  undo(): TFMessage | null {
    const prev = this.past.pop();
    if (prev === undefined || this.current === null) return null;
    this.future.push(this.current);
    this.current = prev;
    return JSON.parse(prev);
  }

  redo(): TFMessage | null {
    const next = this.future.pop();
    if (next === undefined || this.current === null) return null;
    this.past.push(this.current);
    this.current = next;
    return JSON.parse(next);
  }
}
