import assert from "node:assert/strict";
import { test } from "node:test";
import { aoAgeText } from "../src/aotext";

test("the AO on the image: its name, age and whether it is current", () => {
  const base = { mode: "lao", job: 3, info: null };
  assert.equal(aoAgeText({ ...base, mode: "none", shown: null }, 0), "AO: off");
  assert.equal(aoAgeText({ ...base, shown: null }, 0), "AO: none yet (computing…)");
  const shown = { method: "lao", job: 3, at: 1000, seconds: 0.1, final: false };
  assert.match(aoAgeText({ ...base, shown }, 5000), /^AO: LAO · .* old · ground truth follows$/);
  assert.match(aoAgeText({ ...base, job: 4, shown: { ...shown, final: true } }, 5000), /for an earlier TF, updating…$/);
  const info = { auto: { method: "mc-32@1", why: "" } } as any;
  assert.match(aoAgeText({ ...base, info, shown: { ...shown, method: "auto", final: true } }, 5000), /^AO: auto \(mc-32@1\) · [^·]* old$/);
});
