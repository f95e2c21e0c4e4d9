// The TF editor: opacity points over the log-scaled histogram, with the colour bar beneath.
// Left click adds a point (or grabs the nearest), drag moves it, right click or double click deletes.
import { lookupTable, type TFModel } from "./tfmodel";

const PAD = 8;
const BAR = 14;
const HIT = 8; // pixels

export class TFEditor {
  private dragging = -1;
  histogram: number[] = [];

  constructor(
    readonly canvas: HTMLCanvasElement,
    public model: TFModel,
    private onChange: (final: boolean) => void,
  ) {
    canvas.addEventListener("mousedown", (e) => this.down(e));
    window.addEventListener("mousemove", (e) => this.drag(e));
    window.addEventListener("mouseup", () => this.up());
    canvas.addEventListener("contextmenu", (e) => {
      e.preventDefault();
      this.removeAt(e);
    });
    canvas.addEventListener("dblclick", (e) => this.removeAt(e));
  }

  private get plotH(): number {
    return this.canvas.height - 2 * PAD - BAR - 4;
  }

  private get plotW(): number {
    return this.canvas.width - 2 * PAD;
  }

  /** Canvas pixel -> (intensity, opacity). */
  toTF(px: number, py: number): [number, number] {
    return [(px - PAD) / this.plotW, 1 - (py - PAD) / this.plotH];
  }

  /** (intensity, opacity) -> canvas pixel. */
  toPixel(x: number, a: number): [number, number] {
    return [PAD + x * this.plotW, PAD + (1 - a) * this.plotH];
  }

  private dragRect: DOMRect | null = null; // the editor's place when the drag began

  private event(e: MouseEvent): [number, number] {
    // During a drag the pointer is read against where the editor was when it began: a point
    // follows the mouse even if something moved the page meanwhile.
    const r = this.dragRect ?? this.canvas.getBoundingClientRect();
    const sx = this.canvas.width / r.width;
    const sy = this.canvas.height / r.height;
    return this.toTF((e.clientX - r.left) * sx, (e.clientY - r.top) * sy);
  }

  private hit(x: number, a: number): number {
    return this.model.nearest(x, a, HIT / this.plotW, HIT / this.plotH);
  }

  private down(e: MouseEvent): void {
    if (e.button !== 0) return;
    const [x, a] = this.event(e);
    let i = this.hit(x, a);
    if (i < 0) i = this.model.add(x, a);
    this.dragging = i;
    this.dragRect = this.canvas.getBoundingClientRect();
    this.draw();
    this.onChange(false);
  }

  private drag(e: MouseEvent): void {
    if (this.dragging < 0) return;
    const [x, a] = this.event(e);
    this.model.move(this.dragging, x, a);
    this.draw();
    this.onChange(false);
  }

  private up(): void {
    if (this.dragging < 0) return;
    this.dragging = -1;
    this.dragRect = null;
    this.onChange(true);
  }

  private removeAt(e: MouseEvent): void {
    const [x, a] = this.event(e);
    const i = this.hit(x, a);
    if (i >= 0 && this.model.remove(i)) {
      this.draw();
      this.onChange(true);
    }
  }

  draw(): void {
    const c = this.canvas.getContext("2d")!;
    const { width, height } = this.canvas;
    c.fillStyle = "#1b1d22";
    c.fillRect(0, 0, width, height);
    // Log-scaled histogram.
    if (this.histogram.length) {
      const logs = this.histogram.map((n) => Math.log1p(n));
      const top = Math.max(...logs) || 1;
      const bw = this.plotW / logs.length;
      c.fillStyle = "#4a505c";
      logs.forEach((l, i) => {
        const h = (l / top) * this.plotH;
        c.fillRect(PAD + i * bw, PAD + this.plotH - h, Math.max(1, bw), h);
      });
    }
    // Colour bar (TF colour, with opacity as brightness over black).
    const lut = lookupTable(this.model.toMessage(), 256);
    const barY = PAD + this.plotH + 4;
    for (let i = 0; i < 256; i++) {
      const [r, g, b] = [0, 1, 2].map((k) => Math.round(255 * lut[4 * i + k]));
      c.fillStyle = `rgb(${r},${g},${b})`;
      c.fillRect(PAD + (i / 256) * this.plotW, barY, this.plotW / 256 + 1, BAR);
    }
    // Opacity curve and points.
    c.strokeStyle = "#f0c040";
    c.lineWidth = 1.5;
    c.beginPath();
    const pts = this.model.opacity;
    const first = this.toPixel(0, pts[0][1]);
    c.moveTo(first[0], first[1]);
    for (const [x, a] of pts) c.lineTo(...this.toPixel(x, a));
    c.lineTo(...this.toPixel(1, pts[pts.length - 1][1]));
    c.stroke();
    c.fillStyle = "#ffffff";
    for (const [x, a] of pts) {
      const [px, py] = this.toPixel(x, a);
      c.fillRect(px - 3, py - 3, 6, 6);
    }
  }
}
