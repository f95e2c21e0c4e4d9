// Validation against the one protocol schema (../../protocol.schema.json), shared with the server.
// Supports the subset of JSON Schema 2020-12 that the schema uses: $ref to #/$defs, type (also a
// list), enum, properties, required, additionalProperties: false, items, prefixItems, minItems,
// maxItems, minimum, maximum, minLength, maxLength.
import protocolSchema from "../../protocol.schema.json";

type Schema = Record<string, any>;
const ROOT = protocolSchema as Schema;

function typeOf(v: unknown): string {
  if (v === null) return "null";
  if (Array.isArray(v)) return "array";
  if (typeof v === "number") return Number.isInteger(v) ? "integer" : "number";
  return typeof v;
}

function typeMatches(actual: string, wanted: string): boolean {
  return actual === wanted || (wanted === "number" && actual === "integer");
}

/** The first violation of `schema` by `value`, as "path: problem", or null when it is valid. */
export function check(value: unknown, schema: Schema, path = ""): string | null {
  if (schema.$ref) {
    const name = String(schema.$ref).replace("#/$defs/", "");
    const target = ROOT.$defs[name];
    if (!target) return `${path || "/"}: unknown schema ${schema.$ref}`;
    return check(value, target, path);
  }
  const where = path || "/";
  const t = typeOf(value);
  if (schema.type !== undefined) {
    const types: string[] = Array.isArray(schema.type) ? schema.type : [schema.type];
    if (!types.some((w) => typeMatches(t, w))) return `${where}: expected ${types.join(" or ")}, got ${t}`;
  }
  if (schema.enum && !schema.enum.includes(value)) return `${where}: must be one of ${schema.enum.join(", ")}`;
  if (t === "number" || t === "integer") {
    const n = value as number;
    if (!Number.isFinite(n)) return `${where}: not a finite number`;
    if (schema.minimum !== undefined && n < schema.minimum) return `${where}: ${n} < ${schema.minimum}`;
    if (schema.maximum !== undefined && n > schema.maximum) return `${where}: ${n} > ${schema.maximum}`;
  }
  if (t === "string") {
    const s = value as string;
    if (schema.minLength !== undefined && s.length < schema.minLength) return `${where}: too short`;
    if (schema.maxLength !== undefined && s.length > schema.maxLength) return `${where}: too long`;
  }
  if (t === "array") {
    const a = value as unknown[];
    if (schema.minItems !== undefined && a.length < schema.minItems) return `${where}: fewer than ${schema.minItems} items`;
    if (schema.maxItems !== undefined && a.length > schema.maxItems) return `${where}: more than ${schema.maxItems} items`;
    const prefix: Schema[] = schema.prefixItems ?? [];
    for (let i = 0; i < a.length; i++) {
      const sub = i < prefix.length ? prefix[i] : schema.items;
      if (sub) {
        const err = check(a[i], sub, `${path}/${i}`);
        if (err) return err;
      }
    }
  }
  if (t === "object") {
    const o = value as Record<string, unknown>;
    for (const key of schema.required ?? []) {
      if (!(key in o)) return `${where}: missing ${key}`;
    }
    const props: Record<string, Schema> = schema.properties ?? {};
    for (const [key, v] of Object.entries(o)) {
      if (props[key]) {
        const err = check(v, props[key], `${path}/${key}`);
        if (err) return err;
      } else if (schema.additionalProperties === false) {
        return `${where}: unexpected key ${key}`;
      }
    }
  }
  return null;
}

/** Check a message against $defs/name; throws an Error naming the first fault. */
export function validate<T>(name: string, value: unknown): T {
  const err = check(value, { $ref: `#/$defs/${name}` });
  if (err) throw new Error(`invalid ${name}: ${err}`);
  return value as T;
}
