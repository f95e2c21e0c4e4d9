import assert from "node:assert/strict";
import { test } from "node:test";
import { round } from "../src/format";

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
