// HTTP client of the dvao view server (routes in server.py, messages in protocol.schema.json):
// every request of the page goes through here. Requests are checked by the server (the client
// checks TFs and AO requests first); answers named in the schema are checked on arrival.
import { validate } from "./schema";
import type { TFMessage } from "./tfmodel";

export interface VolumeData {
  shape: [number, number, number]; // [Z, Y, X]
  data: Uint16Array; // float16 bits, x fastest
}

export interface AOEvent {
  seq: number;
  job: number;
  method: string;
  preview: boolean; // the stage ran on the coarse preview grid; the AO grid's answer follows
  state: "running" | "progress" | "done" | "cancelled" | "unavailable" | "error";
  seconds: number | null;
  grid: number[] | null;
  reduced: boolean;
  message: string;
  final: boolean;
  fraction?: number | null; // progress: the part of the stage done (null while unknown)
  estimate?: number | null; // running, progress: seconds the last finished run took
  // done, with dvao view --confidence: how far to trust a learned AO (its message says it too)
  confidence?: { disagreement: number; threshold: number; trusted: boolean; seconds: number;
    fallback: string | null };
}

/** GET /api/info (also the answer to opening or uploading a volume): $defs/Info of the schema,
 * checked on arrival; INFO_KEYS below and test/api.test.ts keep the two in step. */
export interface Info {
  name: string;
  shape: [number, number, number]; // [Z, Y, X]
  spacing: [number, number, number];
  display_shape: [number, number, number];
  ao_shape: [number, number, number];
  ao_reduced: boolean;
  preview_shape: [number, number, number] | null; // first AO of each edit, when the AO grid is larger
  normalization: { rule: string | null; low: number | null; high: number | null };
  data_unit: "HU" | null;
  methods: { none: string; auto: string; lao: string; mc: string; dvao: string }; // "ok" or why not
  auto: { method: string; why: string };
  gt_rays: number;
  lao: string;
  lao_presets: string[];
  ao_grid: number; // the AO grid's longest axis asked for (never finer than the scan)
  window: [number, number] | null; // the intensity window in data values; null: min-max
  value_range: [number, number]; // the data's own min and max
  can_window: boolean;
  start_mode: "none" | "auto" | "lao" | "dvao" | "mc"; // the AO mode the page starts in
  presets: string[];
  export_formats: string[];
  open_path: boolean;
  max_upload: number;
  first_tf: string;
}

/** Every key of Info (the compiler refuses a missing or extra one); the unit test compares them
 * with the schema's. */
export const INFO_KEYS = {
  name: true, shape: true, spacing: true, display_shape: true, ao_shape: true, ao_reduced: true,
  preview_shape: true, normalization: true, data_unit: true, methods: true, auto: true, gt_rays: true, lao: true,
  lao_presets: true, ao_grid: true, window: true, value_range: true, can_window: true, start_mode: true, presets: true, export_formats: true, open_path: true, max_upload: true, first_tf: true,
} satisfies Record<keyof Info, true>;

const HEADERS = { "X-Dvao-Client": "1" };

/** What the page says when the server does not answer at all (the browser's "Failed to fetch"). */
export const SERVER_GONE =
  "The dvao server has stopped or cannot be reached: start `dvao view` again and reload this page.";

async function send(path: string, init?: RequestInit): Promise<Response> {
  try {
    return await fetch(path, init);
  } catch (e) {
    if (e instanceof TypeError) throw new Error(SERVER_GONE); // a network error, not an HTTP one
    throw e;
  }
}

async function check(r: Response): Promise<Response> {
  if (!r.ok) {
    let message = `${r.status} ${r.statusText}`;
    try {
      message = (await r.json()).error ?? message;
    } catch {
      /* not JSON */
    }
    throw new Error(message);
  }
  return r;
}

export async function getJSON<T = any>(path: string): Promise<T> {
  return (await check(await send(path))).json();
}

export async function postJSON<T = any>(path: string, body: unknown): Promise<T> {
  const r = await send(path, {
    method: "POST",
    headers: { ...HEADERS, "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  return (await check(r)).json();
}

export async function postFile(path: string, file: Blob, filename: string, extra: Record<string, string> = {}): Promise<Response> {
  const r = await send(path, {
    method: "POST",
    headers: { ...HEADERS, "Content-Type": "application/octet-stream", "X-Dvao-Filename": filename, ...extra },
    body: file,
  });
  return check(r);
}

export async function getVolume(path: string): Promise<VolumeData> {
  const r = await check(await send(path));
  const shape = (r.headers.get("X-Dvao-Shape") ?? "").split(",").map(Number);
  if (shape.length !== 3 || shape.some((n) => !(n >= 1)) || r.headers.get("X-Dvao-Dtype") !== "float16") {
    throw new Error(`bad volume headers from ${path}`);
  }
  const data = new Uint16Array(await r.arrayBuffer());
  if (data.length !== shape[0] * shape[1] * shape[2]) throw new Error(`volume ${path} has the wrong size`);
  return { shape: shape as [number, number, number], data };
}

export function checkTF(tf: TFMessage): TFMessage {
  return validate<TFMessage>("TransferFunction", tf);
}

export async function submitAO(tf: TFMessage, method: string, refine: boolean): Promise<number> {
  const request = validate("AORequest", { tf: checkTF(tf), method, refine });
  return (await postJSON<{ job: number }>("/api/ao", request)).job;
}

export async function aoEvents(after: number, timeout: number): Promise<{ events: AOEvent[]; last: number }> {
  const m = await getJSON(`/api/ao/events?after=${after}&timeout=${timeout}`);
  return validate("AOEvents", m);
}

export async function getInfo(): Promise<Info> {
  return validate<Info>("Info", await getJSON("/api/info"));
}

/** Open a volume below the server's --open-root; answers its Info. */
export async function openPath(path: string): Promise<Info> {
  return validate<Info>("Info", await postJSON("/api/volume/open", { path }));
}

/** Upload a volume file; answers its Info. */
export async function uploadVolume(file: Blob, filename: string): Promise<Info> {
  return validate<Info>("Info", await (await postFile("/api/volume/upload", file, filename)).json());
}

export async function getHistogram(): Promise<{ bins: number; counts: number[] }> {
  return getJSON("/api/histogram");
}

export async function initialTF(): Promise<TFMessage> {
  return getJSON("/api/tf/initial");
}

export async function presetTF(name: string): Promise<TFMessage> {
  return getJSON(`/api/presets/${encodeURIComponent(name)}`);
}

export async function randomTF(seed: number): Promise<TFMessage> {
  return postJSON("/api/tf/random", { seed });
}

/** What importing a TF file gives: a TF; the presets of a list to pick one from (``preset`` then
 * names it); or the colours of a colour map alone, for the page's opacity. */
export type TFImport =
  | { kind: "tf"; tf: TFMessage }
  | { kind: "choices"; file: string; choices: { name: string; colors_only: boolean }[] }
  | { kind: "colors"; name: string; color: TFMessage["color"] };

export async function importTF(file: Blob, filename: string, preset?: string): Promise<TFImport> {
  const extra: Record<string, string> = preset !== undefined ? { "X-Dvao-Preset": preset } : {};
  const m = await (await postFile("/api/tf/import", file, filename, extra)).json();
  if ("choices" in m) return { kind: "choices", ...validate<{ file: string; choices: { name: string; colors_only: boolean }[] }>("TFChoices", m) };
  if ("colors_only" in m) return { kind: "colors", ...validate<{ name: string; color: TFMessage["color"] }>("ColorMapMessage", m) };
  return { kind: "tf", tf: checkTF(m) };
}

/** POST /api/settings: the open volume with another window or AO settings; answers its Info. */
export interface SettingsRequest {
  window?: [number, number] | null;
  ao_grid?: number;
  gt_rays?: number;
  lao?: string;
  tf?: TFMessage;
}

export async function applySettings(request: SettingsRequest): Promise<Info> {
  return validate<Info>("Info", await postJSON("/api/settings", validate("SettingsRequest", request)));
}

/** POST /api/tf/export: the TF written by the server in `format`, with the file name it gives. */
export async function exportTF(tf: TFMessage, format: string): Promise<{ name: string; blob: Blob }> {
  const r = await check(await send("/api/tf/export", {
    method: "POST",
    headers: { ...HEADERS, "Content-Type": "application/json" },
    body: JSON.stringify({ tf, format }),
  }));
  const name = /filename="([^"]+)"/.exec(r.headers.get("Content-Disposition") ?? "")?.[1] ?? "tf.json";
  return { name, blob: await r.blob() };
}
