// The page's elements by id, and the error that floats over the image.
export const $ = <T extends HTMLElement = HTMLElement>(id: string) => document.getElementById(id) as T;

export function showError(e: unknown): void {
  const el = $("error");
  el.textContent = e instanceof Error ? e.message : String(e);
  el.hidden = false;
  setTimeout(() => (el.hidden = true), 8000);
}
