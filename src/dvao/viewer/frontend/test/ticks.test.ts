import assert from "node:assert/strict";
import { test } from "node:test";
import { fitTicks, niceStep, tickLabel, ticks, unitTitle } from "../src/ticks";

const values = (lo: number, hi: number, n: number) => ticks(lo, hi, n).map((t) => t.value);
const labels = (lo: number, hi: number, n: number) => ticks(lo, hi, n).map((t) => t.label);

test("steps are 1, 2 or 5 times a power of ten", () => {
  assert.equal(niceStep(4095, 8), 1000);
  assert.equal(niceStep(4095, 10), 500);
  assert.equal(niceStep(563.2, 7), 100);
  assert.equal(niceStep(1, 6), 0.2);
  assert.equal(niceStep(0.3, 4), 0.1);
  assert.equal(niceStep(255, 8), 50);
  for (const span of [0.0007, 0.013, 1, 7.7, 99, 4095, 65535, 3e7]) {
    for (let n = 2; n <= 12; n++) {
      const s = niceStep(span, n);
      const m = s / 10 ** Math.floor(Math.log10(s) + 1e-9);
      assert.ok([1, 2, 5].some((f) => Math.abs(m - f) < 1e-9), `${span} ${n}: ${s}`);
      assert.ok(Math.floor(span / s + 1e-9) + 1 <= n, `${span} ${n}: ${s} gives too many ticks`);
    }
  }
});

test("a CT range in HU gets ticks at multiples of 500 or 1000", () => {
  assert.deepEqual(values(-1024, 3071, 8), [-1000, 0, 1000, 2000, 3000]);
  assert.deepEqual(values(-1024, 3071, 10), [-1000, -500, 0, 500, 1000, 1500, 2000, 2500, 3000]);
  assert.deepEqual(labels(-1024, 3071, 8), ["-1000", "0", "1000", "2000", "3000"]);
  for (let n = 4; n <= 10; n++) {
    for (const v of values(-1024, 3071, n)) assert.equal(Math.abs(v % 500), 0, `${n}: ${v}`);
  }
  // Places on the normalised axis: the TF's data-space rule x = (v − low) / (high − low).
  const t = ticks(-1024, 3071, 8);
  assert.ok(Math.abs(t[1].at - 1024 / 4095) < 1e-12);
});

test("0 … 563.2 gives 0, 100, … 500", () => {
  assert.deepEqual(values(0, 563.2, 7), [0, 100, 200, 300, 400, 500]);
  assert.deepEqual(labels(0, 563.2, 7), ["0", "100", "200", "300", "400", "500"]);
  assert.deepEqual(ticks(0, 563.2, 7).map((t) => t.at)[0], 0);
});

test("a degenerate range gives one tick", () => {
  assert.deepEqual(ticks(5, 5, 8), [{ value: 5, at: 0, label: "5" }]);
  assert.deepEqual(ticks(0.123456, 0.123456, 8).map((t) => t.label), ["0.123"]);
  assert.equal(ticks(3, 1, 8).length, 1); // reversed
  assert.equal(ticks(0, Number.POSITIVE_INFINITY, 8).length, 1);
  assert.deepEqual(ticks(Number.NaN, 1, 8), []);
});

test("labels have no float noise and never more than 3 decimals", () => {
  assert.deepEqual(labels(0, 1, 6), ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
  assert.deepEqual(labels(-0.3, 0.3, 4), ["-0.2", "0.0", "0.2"]);
  assert.deepEqual(labels(-0.3, 0.3, 7), ["-0.3", "-0.2", "-0.1", "0.0", "0.1", "0.2", "0.3"]);
  assert.equal(tickLabel(-0.0001, 0.1), "0.0"); // never "-0.0"
  assert.equal(tickLabel(0.30000000000000004, 0.1), "0.3");
  assert.equal(tickLabel(0.005, 0.005), "0.005");
  assert.equal(tickLabel(563.2000122070312, 100), "563");
  assert.equal(tickLabel(2e-5, 1e-5), "2e-5");
  assert.equal(tickLabel(3e7, 1e7), "3e7");
  assert.deepEqual(labels(0.1234, 0.1239, 6), ["1.234e-1", "1.235e-1", "1.236e-1", "1.237e-1", "1.238e-1", "1.239e-1"]);
  for (const [lo, hi] of [[0, 1e-4], [0.1234, 0.1239], [-1e-3, 2e-3], [0, 1], [-3.3, 17.7], [12345.678, 12399.1],
    [0.000123456, 0.00987], [-1024, 3071], [0, 65535], [1e-9, 3e-9]]) {
    for (let n = 2; n <= 12; n++) {
      for (const t of ticks(lo, hi, n)) {
        const plain = t.label.split("e")[0];
        const decimals = plain.includes(".") ? plain.split(".")[1].length : 0;
        assert.ok(decimals <= 3, `${lo}…${hi} (${n}): ${t.label}`);
        assert.ok(Math.abs(Number(t.label) - t.value) <= 1e-3 * Math.max(hi - lo, Math.abs(t.value)), `${t.label} vs ${t.value}`);
        assert.ok(t.value >= lo - 1e-9 * (hi - lo) && t.value <= hi + 1e-9 * (hi - lo) && t.at >= 0 && t.at <= 1);
      }
    }
  }
});

test("as many ticks as the labels leave room for", () => {
  const width = (s: string) => 5.5 * s.length; // digits of 10 px sans-serif
  const x = fitTicks(-1024, 3071, 318, width);
  assert.deepEqual(x.map((t) => t.value), [-1000, -500, 0, 500, 1000, 1500, 2000, 2500, 3000]);
  assert.deepEqual(fitTicks(-1024, 3071, 170, width).map((t) => t.value), [-1000, 0, 1000, 2000, 3000]);
  assert.deepEqual(fitTicks(0, 563.2, 318, width).map((t) => t.label), ["0", "100", "200", "300", "400", "500"]);
  for (let i = 1; i < x.length; i++) {
    const gap = (x[i].at - x[i - 1].at) * 318;
    assert.ok(gap >= Math.max(width(x[i].label), width(x[i - 1].label)) + 10, `${gap}`);
  }
  assert.deepEqual(fitTicks(0, 255, 318, width).map((t) => t.value), [0, 50, 100, 150, 200, 250]);
  // The opacity axis (labels 10 px high on a ~140 px axis): 0, 0.2, … 1.
  assert.deepEqual(fitTicks(0, 1, 143, () => 10, 8, 24).map((t) => t.label), ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
  assert.deepEqual(fitTicks(0, 1, 60, () => 10, 8, 24).map((t) => t.label), ["0.0", "0.5", "1.0"]);
  // A very short axis still gets a tick.
  assert.ok(fitTicks(0, 1, 10, width).length >= 1);
});

test("the x axis says HU for CT in Hounsfield units", () => {
  assert.equal(unitTitle("HU"), "HU");
  assert.equal(unitTitle(null), "data");
  assert.equal(unitTitle(undefined), "data");
});
