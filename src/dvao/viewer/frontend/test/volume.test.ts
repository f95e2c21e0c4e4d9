import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { test } from "node:test";
import { decodeHalf, gradient, halfToFloat, worldBox } from "../src/volume";

// The same cases are checked against dvao.volume.world (tests/volume/test_world_box.py).
const boxCases = JSON.parse(readFileSync(new URL("../test/world_box_cases.json", import.meta.url), "utf8")).cases;

test("world box agrees with the shared cases", () => {
  assert.ok(boxCases.length >= 5);
  for (const c of boxCases) {
    const box = worldBox(c.shape, c.spacing);
    for (let i = 0; i < 3; i++) {
      assert.ok(Math.abs(box[i] - c.box[i]) <= 1e-12 * Math.abs(c.box[i]),
        `${JSON.stringify(c)}: got ${JSON.stringify(box)}`);
    }
  }
});

test("float16 decoding", () => {
  assert.equal(halfToFloat(0x3c00), 1);
  assert.equal(halfToFloat(0x3800), 0.5);
  assert.equal(halfToFloat(0xc000), -2);
  assert.equal(halfToFloat(0x0001), 2 ** -24);
  assert.equal(halfToFloat(0x7c00), Infinity);
  assert.deepEqual(Array.from(decodeHalf(new Uint16Array([0, 0x3555]))), [0, Math.fround(0.333251953125)]);
});

test("gradient: central inside, one-sided at faces, per world unit (torch.gradient edge_order=1)", () => {
  // f = 2x + 3y^2 + z on a 3x4x5 grid (Z, Y, X) with world spacing (sx, sy, sz) = (1, 2, 0.5).
  const [Z, Y, X] = [3, 4, 5];
  const [sx, sy, sz] = [1, 2, 0.5];
  const f = new Float32Array(Z * Y * X);
  const val = (x: number, y: number, z: number) => 2 * x * sx + 3 * (y * sy) ** 2 + z * sz;
  for (let z = 0; z < Z; z++) for (let y = 0; y < Y; y++) for (let x = 0; x < X; x++) f[(z * Y + y) * X + x] = val(x, y, z);
  const g = gradient(f, [Z, Y, X], [sx, sy, sz]);
  const at = (x: number, y: number, z: number) => Array.from(g.subarray(4 * ((z * Y + y) * X + x), 4 * ((z * Y + y) * X + x) + 3));
  assert.deepEqual(at(2, 1, 1), [2, 6 * 1 * sy, 1]); // central: exact for quadratics
  assert.deepEqual(at(0, 0, 0), [2, (val(0, 1, 0) - val(0, 0, 0)) / sy, 1]); // one-sided
  assert.deepEqual(at(4, 3, 2), [2, (val(4, 3, 2) - val(4, 2, 2)) / sy, 1]);
});
