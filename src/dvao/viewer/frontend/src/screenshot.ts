// A PNG of the view at a chosen size: the frame is drawn again at that size, read back and
// encoded, then the canvas returns to its own size.
import { renderNow } from "./frame";
import type { Viewer } from "./state";

export const MAX_SHOT = 4096;

/** The view rendered at `size` × `size` pixels, as PNG. */
export async function screenshot(v: Viewer, size: number): Promise<Blob> {
  const n = Math.round(size);
  if (!(n >= 16 && n <= MAX_SHOT)) throw new Error(`a screenshot is 16 … ${MAX_SHOT} pixels wide, not ${size}`);
  const { canvas, renderer } = v;
  const [w, h] = [canvas.width, canvas.height];
  let pixels: Uint8Array;
  try {
    canvas.width = n;
    canvas.height = n;
    renderNow(v);
    pixels = renderer.readPixels();
  } finally {
    canvas.width = w;
    canvas.height = h;
    renderNow(v);
  }
  for (let i = 3; i < pixels.length; i += 4) pixels[i] = 255; // what the page shows, opaque
  const out = document.createElement("canvas");
  out.width = n;
  out.height = n;
  const rgba = new Uint8ClampedArray(n * n * 4);
  rgba.set(pixels);
  out.getContext("2d")!.putImageData(new ImageData(rgba, n, n), 0, 0);
  return new Promise((resolve, reject) => out.toBlob((b) => (b ? resolve(b) : reject(new Error("PNG encoding failed"))), "image/png"));
}

/** Save `blob` as a download called `name`. */
export function download(blob: Blob, name: string): void {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
}
