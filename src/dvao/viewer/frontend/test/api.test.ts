import assert from "node:assert/strict";
import { test } from "node:test";
import protocolSchema from "../../protocol.schema.json";
import { INFO_KEYS } from "../src/api";
import { check } from "../src/schema";

const INFO = (protocolSchema as any).$defs.Info;

test("the Info type has the schema's keys, all required", () => {
  // INFO_KEYS has exactly the keys of the TypeScript interface Info (checked by tsc).
  assert.deepEqual(Object.keys(INFO_KEYS).sort(), Object.keys(INFO.properties).sort());
  assert.deepEqual([...INFO.required].sort(), Object.keys(INFO.properties).sort());
});

test("an /api/info answer passes the client's check; a missing or extra key does not", () => {
  // The server's answer for a 20³ sphere (tests/viewer/test_viewer_server.py validates the real one).
  const info = {
    name: "sphere", shape: [20, 20, 20], spacing: [1, 1, 1], display_shape: [20, 20, 20], ao_shape: [20, 20, 20],
    ao_reduced: false, preview_shape: null, normalization: { rule: "minmax", low: 0, high: 0.9 }, data_unit: null,
    methods: { none: "ok", auto: "ok", lao: "ok", mc: "ok", dvao: "no model installed: none" },
    auto: { method: "mc-32@1", why: "auto: mc-32@1 (…)" }, gt_rays: 512, lao: "lao-32", lao_presets: ["lao-16", "lao-32"], ao_grid: 256,
    window: null, value_range: [0, 255], can_window: true, start_mode: "auto",
    presets: ["ct-bone"], export_formats: ["itf", "json", "paraview"], open_path: false, max_upload: 536870912,
    first_tf: "a ramp",
  };
  const ref = { $ref: "#/$defs/Info" };
  assert.equal(check(info, ref), null);
  assert.equal(check({ ...info, data_unit: "HU" }, ref), null);
  assert.match(String(check({ ...info, data_unit: "K" }, ref)), /data_unit/);
  const { first_tf: _, ...missing } = info;
  assert.match(String(check(missing, ref)), /missing first_tf/);
  assert.match(String(check({ ...info, extra: 1 }, ref)), /unexpected key extra/);
  assert.match(String(check({ ...info, shape: [20, 20] }, ref)), /shape/);
});
