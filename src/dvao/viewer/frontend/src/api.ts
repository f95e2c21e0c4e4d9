// HTTP client of the dvao view server (routes in server.py, messages in protocol.schema.json).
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
  state: "running" | "progress" | "done" | "cancelled" | "unavailable" | "error";
  seconds: number | null;
  grid: number[] | null;
  reduced: boolean;
  message: string;
  final: boolean;
  fraction?: number | null; // progress: the part of the stage done (null while unknown)
  estimate?: number | null; // running, progress: seconds the last finished run took
}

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

export async function postFile(path: string, file: Blob, filename: string): Promise<Response> {
  const r = await send(path, {
    method: "POST",
    headers: { ...HEADERS, "Content-Type": "application/octet-stream", "X-Dvao-Filename": filename },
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
