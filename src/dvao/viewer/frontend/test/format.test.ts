import assert from "node:assert/strict";
import { test } from "node:test";
import { progressLine, round, seconds, SLOW_FRAME_MS, slowFrameNote } from "../src/format";

test("data values are shown rounded to 4 significant digits, without float noise", () => {
  assert.equal(round(563.2000122070312), "563.2");
  assert.equal(round(-1207), "-1207");
  assert.equal(round(3382), "3382");
  assert.equal(round(0.000123456), "0.0001235");
  assert.equal(round(12345.6), "12350");
  assert.equal(round(0), "0");
  assert.equal(round(undefined), "?");
  assert.equal(round(Number.NaN), "?");
});

test("durations and AO progress lines read as people write them", () => {
  assert.equal(seconds(0.3456), "0.35 s");
  assert.equal(seconds(4.21), "4.2 s");
  assert.equal(seconds(42.4), "42 s");
  assert.equal(seconds(600), "10 min");
  assert.equal(progressLine("ground truth", 1.2, 0.5, 2.4), "computing ground truth AO… 50 % 1.2 s (last run 2.4 s)");
  assert.equal(progressLine("LAO", 0.3, null, null), "computing LAO AO… 0.30 s");
  assert.equal(progressLine("DVAO", null, undefined, undefined), "computing DVAO AO…");
});

test("a slow frame says so, and names software WebGL when that is the cause", () => {
  assert.equal(slowFrameNote(SLOW_FRAME_MS - 1, "ANGLE (SwiftShader Device)"), "");
  const soft = slowFrameNote(2400, "ANGLE (Google, Vulkan 1.3.0 (SwiftShader Device (Subzero)))");
  assert.match(soft, /^A frame takes 2\.4 s: this browser renders WebGL in software \(SwiftShader\)\. /);
  assert.match(soft, /hardware acceleration/);
  const hard = slowFrameNote(1500, "ANGLE (NVIDIA GeForce)");
  assert.match(hard, /^A frame takes 1\.5 s\. Choose a faster Quality/);
  assert.doesNotMatch(hard, /software/);
});
