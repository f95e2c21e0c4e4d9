import assert from "node:assert/strict";
import { test } from "node:test";
import { interp, lookupTable, MIN_GAP, TEXELS, TFModel } from "../src/tfmodel";

function sortedAndInRange(m: TFModel): void {
  for (let i = 0; i < m.opacity.length; i++) {
    const [x, a] = m.opacity[i];
    assert.ok(x >= 0 && x <= 1 && a >= 0 && a <= 1, `point ${i} out of range: ${x}, ${a}`);
    if (i > 0) assert.ok(x > m.opacity[i - 1][0], `point ${i} not after its neighbour`);
  }
}

test("add inserts in order and clamps into [0, 1]", () => {
  const m = new TFModel({ opacity: [[0, 0], [1, 1]], color: [] });
  assert.equal(m.add(0.5, 0.3), 1);
  assert.equal(m.add(-3, 7), 1); // clamped to (0, 1), then nudged just after the point at x = 0
  assert.deepEqual(m.opacity[1], [MIN_GAP, 1]);
  sortedAndInRange(m);
  assert.equal(m.add(0.25, 0.5), 2);
  assert.deepEqual(m.opacity.map((p) => p[0]).slice(2, 4), [0.25, 0.5]);
});

test("a point added on top of another is nudged to keep positions strictly increasing", () => {
  const m = new TFModel({ opacity: [[0.2, 0], [0.6, 1]], color: [] });
  m.add(0.6, 0.5);
  sortedAndInRange(m);
  assert.equal(m.opacity.length, 3);
  assert.ok(Math.abs(m.opacity[2][0] - (0.6 + MIN_GAP)) < 1e-12);
});

test("drag keeps a point between its neighbours and inside the unit square", () => {
  const m = new TFModel({ opacity: [[0.1, 0], [0.4, 0.5], [0.8, 1]], color: [] });
  m.move(1, 0.95, 1.7);
  assert.ok(Math.abs(m.opacity[1][0] - (0.8 - MIN_GAP)) < 1e-12);
  assert.equal(m.opacity[1][1], 1);
  m.move(1, -1, -1);
  assert.ok(Math.abs(m.opacity[1][0] - (0.1 + MIN_GAP)) < 1e-12);
  assert.equal(m.opacity[1][1], 0);
  m.move(0, -5, 0.5);
  assert.deepEqual(m.opacity[0], [0, 0.5]);
  sortedAndInRange(m);
});

test("random edits always leave a valid, sorted TF", () => {
  let seed = 12345;
  const rand = () => ((seed = (seed * 1103515245 + 12345) % 2147483648) / 2147483648);
  const m = new TFModel({ opacity: [[0, 0]], color: [] });
  for (let k = 0; k < 2000; k++) {
    const r = rand();
    if (r < 0.4) m.add(rand() * 1.4 - 0.2, rand() * 1.4 - 0.2);
    else if (r < 0.8) m.move(Math.floor(rand() * m.opacity.length), rand() * 1.4 - 0.2, rand() * 1.4 - 0.2);
    else m.remove(Math.floor(rand() * m.opacity.length));
    sortedAndInRange(m);
    assert.ok(m.opacity.length >= 1);
  }
});

test("delete keeps the last point", () => {
  const m = new TFModel({ opacity: [[0.3, 0.3], [0.6, 0.6]], color: [] });
  assert.equal(m.remove(0), true);
  assert.equal(m.remove(0), false);
  assert.deepEqual(m.opacity, [[0.6, 0.6]]);
  assert.equal(m.remove(5), false);
});

test("nearest finds a point within the radius only", () => {
  const m = new TFModel({ opacity: [[0.2, 0.2], [0.5, 0.9]], color: [] });
  assert.equal(m.nearest(0.51, 0.88, 0.02, 0.05), 1);
  assert.equal(m.nearest(0.35, 0.5, 0.02, 0.05), -1);
});

test("lookup table follows dvao.tf: texel t at t/(R-1), linear, clamped, white without colours", () => {
  const tf = { opacity: [[0.25, 0], [0.75, 1]] as [number, number][], color: [] };
  const lut = lookupTable(tf);
  assert.equal(lut.length, TEXELS * 4);
  const at = (t: number) => lut[4 * t + 3];
  assert.equal(at(0), 0);
  assert.equal(at(TEXELS - 1), 1);
  const t = 2048; // intensity 2048/4095
  assert.ok(Math.abs(at(t) - Math.fround((2048 / 4095 - 0.25) / 0.5)) < 1e-7);
  assert.equal(lut[0], 1);
  assert.equal(lut[4 * 100 + 2], 1);
});

test("colour channels interpolate between colour points", () => {
  const lut = lookupTable({ opacity: [[0, 1]], color: [[0, 0, 0, 0], [1, 1, 0.5, 0.25]] }, 5);
  assert.deepEqual(Array.from(lut.subarray(8, 12)), [0.5, 0.25, 0.125, 1]);
  assert.equal(interp(2, [0, 1], [3, 4]), 4);
  assert.equal(interp(-1, [0, 1], [3, 4]), 3);
});
