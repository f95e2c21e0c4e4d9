// The page's elements by id, and the error that floats over the image.
export const $ = <T extends HTMLElement = HTMLElement>(id: string) => document.getElementById(id) as T;

/** How long an error stays on the image unless clicked away or replaced by a newer one. */
export const ERROR_MS = 20_000;
let errorTimer: ReturnType<typeof setTimeout> | undefined;

export function showError(e: unknown): void {
  const el = $("error");
  el.textContent = e instanceof Error ? e.message : String(e);
  el.title = "click to dismiss";
  el.hidden = false;
  el.onclick = () => (el.hidden = true);
  clearTimeout(errorTimer); // an older error's timer never hides this one
  errorTimer = setTimeout(() => (el.hidden = true), ERROR_MS);
}
