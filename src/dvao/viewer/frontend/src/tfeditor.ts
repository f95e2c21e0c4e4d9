// The TF editor: opacity points over the log-scaled histogram, with the colour bar beneath and
// axes: the x axis in the volume's data units (HU for CT), the y axis opacity 0 … 1.
// Left click adds a point (or grabs the nearest), drag moves it, right click or double click deletes.
import { lookupTable, type TFModel } from "./tfmodel";
import { fitTicks, type Tick, unitTitle } from "./ticks";

const LEFT = 34; // the y axis: its title and tick labels
const PAD = 8; // top and right
const GAP = 4; // plot to colour bar
const BAR = 14;
const TICK = 3; // tick marks' length
const LABELS = 12; // the x tick labels' row
const BOTTOM = 2;
const HIT = 8; // pixels
const FONT = "10px sans-serif";
const TEXT = "#9aa0ab";

/** The x axis: the data range that TF x = 0 … 1 stands for, and its unit. */
export interface DataAxis {
  low: number;
  high: number;
  unit: string | null;
}

/** What the last draw put on the axes (read by the end-to-end tests). */
export interface Axes {
  x: Tick[];
  y: Tick[];
  xTitle: string;
  yTitle: string;
}

export class TFEditor {
  private dragging = -1;
  /** The point last clicked or dragged (its values can be typed in), -1 for none. */
  selected = -1;
  /** Hears every change of the selection. */
  onSelect: (i: number) => void = () => {};
  histogram: number[] = [];
  /** The data range and unit of the x axis; without one the axis shows the normalised 0 … 1. */
  dataAxis: DataAxis | null = null;
  axes: Axes = { x: [], y: [], xTitle: "", yTitle: "" };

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

  select(i: number): void {
    this.selected = i;
    this.onSelect(i);
  }

  private get plotH(): number {
    return this.canvas.height - PAD - GAP - BAR - TICK - LABELS - BOTTOM;
  }

  private get plotW(): number {
    return this.canvas.width - LEFT - PAD;
  }

  /** Canvas pixel -> (intensity, opacity). */
  toTF(px: number, py: number): [number, number] {
    return [(px - LEFT) / this.plotW, 1 - (py - PAD) / this.plotH];
  }

  /** (intensity, opacity) -> canvas pixel. */
  toPixel(x: number, a: number): [number, number] {
    return [LEFT + x * this.plotW, PAD + (1 - a) * this.plotH];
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
    this.select(i);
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
      this.select(-1);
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
        c.fillRect(LEFT + i * bw, PAD + this.plotH - h, Math.max(1, bw), h);
      });
    }
    const axes = this.computeAxes(c);
    this.drawGrid(c, axes);
    // Colour bar (TF colour, with opacity as brightness over black).
    const lut = lookupTable(this.model.toMessage(), 256);
    const barY = PAD + this.plotH + GAP;
    for (let i = 0; i < 256; i++) {
      const [r, g, b] = [0, 1, 2].map((k) => Math.round(255 * lut[4 * i + k]));
      c.fillStyle = `rgb(${r},${g},${b})`;
      c.fillRect(LEFT + (i / 256) * this.plotW, barY, this.plotW / 256 + 1, BAR);
    }
    this.drawAxes(c, axes, barY);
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
    pts.forEach(([x, a], i) => {
      const [px, py] = this.toPixel(x, a);
      c.fillStyle = i === this.selected ? "#f0c040" : "#ffffff";
      const r = i === this.selected ? 4 : 3;
      c.fillRect(px - r, py - r, 2 * r, 2 * r);
    });
  }

  /** The ticks of both axes: as many as their labels leave room for. */
  private computeAxes(c: CanvasRenderingContext2D): Axes {
    c.font = FONT;
    const d = this.dataAxis;
    const ok = d !== null && Number.isFinite(d.low) && Number.isFinite(d.high);
    const [low, high] = ok ? [d!.low, d!.high] : [0, 1];
    const x = fitTicks(low, high, this.plotW, (s) => c.measureText(s).width);
    const y = fitTicks(0, 1, this.plotH, () => 10, 8, 24); // labels 10 px high
    this.axes = { x, y, xTitle: ok ? unitTitle(d!.unit) : "x", yTitle: "opacity" };
    return this.axes;
  }

  /** Faint grid lines at the ticks, over the histogram and under the curve. */
  private drawGrid(c: CanvasRenderingContext2D, axes: Axes): void {
    c.strokeStyle = "rgba(255, 255, 255, 0.08)";
    c.lineWidth = 1;
    c.beginPath();
    for (const t of axes.x) {
      const px = Math.round(LEFT + t.at * this.plotW) + 0.5;
      c.moveTo(px, PAD);
      c.lineTo(px, PAD + this.plotH);
    }
    for (const t of axes.y) {
      const py = Math.round(PAD + (1 - t.at) * this.plotH) + 0.5;
      c.moveTo(LEFT, py);
      c.lineTo(LEFT + this.plotW, py);
    }
    c.stroke();
  }

  /** Tick marks, labels and titles: x under the colour bar (its unit left of the bar), y left
   * of the plot (its title turned upright). */
  private drawAxes(c: CanvasRenderingContext2D, axes: Axes, barY: number): void {
    const { width } = this.canvas;
    c.font = FONT;
    c.strokeStyle = TEXT;
    c.fillStyle = TEXT;
    c.lineWidth = 1;
    c.beginPath();
    const markY = barY + BAR;
    for (const t of axes.x) {
      const px = Math.round(LEFT + t.at * this.plotW) + 0.5;
      c.moveTo(px, markY);
      c.lineTo(px, markY + TICK);
    }
    for (const t of axes.y) {
      const py = Math.round(PAD + (1 - t.at) * this.plotH) + 0.5;
      c.moveTo(LEFT - TICK, py);
      c.lineTo(LEFT, py);
    }
    c.stroke();
    c.textBaseline = "top";
    c.textAlign = "left";
    for (const t of axes.x) {
      const w = c.measureText(t.label).width;
      const px = LEFT + t.at * this.plotW - w / 2;
      c.fillText(t.label, Math.min(width - 1 - w, Math.max(1, px)), markY + TICK);
    }
    c.textBaseline = "middle";
    c.textAlign = "right";
    for (const t of axes.y) c.fillText(t.label, LEFT - TICK - 2, PAD + (1 - t.at) * this.plotH);
    c.fillText(axes.xTitle, LEFT - TICK - 2, barY + BAR / 2);
    c.save();
    c.translate(7, PAD + this.plotH / 2);
    c.rotate(-Math.PI / 2);
    c.textAlign = "center";
    c.fillText(axes.yTitle, 0, 0);
    c.restore();
  }
}
