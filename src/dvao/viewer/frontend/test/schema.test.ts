import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { test } from "node:test";
import { check, validate } from "../src/schema";

// The same examples are checked by the server's validator (tests/viewer/test_viewer_protocol.py).
const examples = JSON.parse(readFileSync(new URL("../test/protocol_examples.json", import.meta.url), "utf8"));

test("client validator agrees with the shared examples", () => {
  assert.ok(examples.length > 20);
  for (const ex of examples) {
    const err = check(ex.message, { $ref: `#/$defs/${ex.name}` });
    assert.equal(err === null, ex.valid, `${ex.name} ${JSON.stringify(ex.message)}: ${err}`);
  }
});

test("validate throws a message naming the fault", () => {
  assert.throws(() => validate("AORequest", { tf: { opacity: [[0, 2]], color: [] }, method: "lao" }),
    /invalid AORequest: \/tf\/opacity\/0\/1: 2 > 1/);
  assert.throws(() => validate("RandomTFRequest", { seed: 1, extra: true }), /unexpected key extra/);
  assert.deepEqual(validate("RandomTFRequest", { seed: 3 }), { seed: 3 });
});
