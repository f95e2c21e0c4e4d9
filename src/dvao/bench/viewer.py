"""Benchmark: from a TF edit to the new AO on screen in ``dvao view``, and the viewer's frame time.

Method. The built-in 128³ micro-CT sample (or ``--volume``; min–max normalised) is served by a
real viewer server on 127.0.0.1 with its AO grid at each ``--grids`` size (longest axis; the
volume resized, trilinear, same box, never finer than the volume). Where that grid is finer than
the session's 64-voxel preview grid, each edit's AO comes first on the preview grid and is then
replaced by the AO grid's, as in ``dvao view``: *preview* is the time from the edit to the
preview's AO bytes, the totals run to the final AO's. For each grid and each AO method that is
installed (LAO-32, the 512-ray ground truth, DVAO), one warm-up edit and then ``repeats`` timed
edits; each edit is a different TF (the base TF's opacities scaled by 0.90, 0.92, …) so that
nothing can be cached. One edit is:

* *server*: ``POST /api/ao`` → long-poll ``/api/ao/events`` until the job's ``done`` event →
  ``GET /api/ao/volume/<seq>`` (float16 bytes); we record the compute time the server measured
  (the AO function alone), and the total from sending the edit to having the AO bytes; the
  difference is request handling, polling and transfer;
* *browser* (``--browser``, needs Chromium and playwright-core): the same edits made in the page
  (``window.dvao.setTF``) in headless Chromium with software WebGL2 (SwiftShader), timed from the
  edit until the AO texture is uploaded (``gl.finish`` after ``texImage3D``).

Frame time: median of 7 frames (after one warm-up) at 512 × 512, default camera and TF, each
frame waited for by a one-pixel read-back, software WebGL2. Medians, minimum and maximum of the
repeats are reported; the machine (CPU model, cores, torch and numba versions) is recorded.
Timings are wall clock on a shared two-core machine: compare them as ratios within one run.

    flock /tmp/dvao-heavy.lock python -m dvao.bench.viewer --json OUT.json [--repeats 3] [--browser]
"""

from __future__ import annotations

import argparse
import http.client
import json
import shutil
import statistics
import subprocess
import time
from pathlib import Path

from dvao.bench._method import machine_info
from dvao.nn.precision import DEFAULT_PRECISION, PRECISION_HELP, PRECISIONS, resolve_precision

FRONTEND = Path(__file__).resolve().parents[1] / "viewer" / "frontend"


def summary(values: list[float]) -> dict:
    return {
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
        "n": len(values),
    }


class _Client:
    def __init__(self, srv):
        self.host, self.port = srv.server_address[:2]

    def call(self, verb: str, path: str, body: bytes | None = None) -> tuple[int, bytes]:
        conn = http.client.HTTPConnection(self.host, self.port, timeout=600)
        headers = {"X-Dvao-Client": "bench", "Content-Type": "application/json"} if body else {}
        conn.request(verb, path, body=body, headers=headers)
        r = conn.getresponse()
        data = r.read()
        conn.close()
        return r.status, data


def server_edit(client: _Client, tf: dict, method: str, after: int) -> tuple[dict, int]:
    """One edit: (timings, last event seq). Where the AO grid is finer than the preview grid,
    ``preview_s`` is the time from the edit to the preview's AO bytes."""
    t0 = time.perf_counter()
    _, body = client.call(
        "POST", "/api/ao", json.dumps({"tf": tf, "method": method, "refine": False}).encode()
    )
    job = json.loads(body)["job"]
    preview_s = None
    while True:
        _, body = client.call("GET", f"/api/ao/events?after={after}&timeout=30")
        reply = json.loads(body)
        after = reply["last"]
        mine = [e for e in reply["events"] if e["job"] == job]
        for e in mine:
            if e.get("preview") and e["state"] == "done" and preview_s is None:
                client.call("GET", f"/api/ao/volume/{e['seq']}")
                preview_s = time.perf_counter() - t0
        final = [e for e in mine if e["final"]]
        if final:
            break
    event = final[0]
    if event["state"] != "done":
        raise RuntimeError(f"{method}: {event['state']}: {event['message']}")
    status, data = client.call("GET", f"/api/ao/volume/{event['seq']}")
    total = time.perf_counter() - t0
    timing = {"compute_s": event["seconds"], "total_s": total, "bytes": len(data)}
    if preview_s is not None:
        timing["preview_s"] = preview_s
    return timing, after


def scaled_tf(base: dict, k: int) -> dict:
    return {**base, "opacity": [[x, min(1.0, a * (0.9 + 0.02 * k))] for x, a in base["opacity"]]}


def untrained_model(folder: Path, size: int = 128, seed: int = 0) -> str:
    """A DVAO network with seeded random weights (default architecture): for timing only."""
    import torch

    from dvao.models.folder import save_model_dir
    from dvao.nn.config import ModelConfig
    from dvao.nn.unet import build_model

    torch.manual_seed(seed)
    config = ModelConfig(size=size)
    save_model_dir(
        folder,
        build_model(config),
        config,
        meta={"note": "untrained, random weights for timing", "seed": seed},
    )
    return str(folder)


def run(
    repeats: int,
    browser: bool,
    grids: list[int],
    model: str = "default",
    precision: str = DEFAULT_PRECISION,
    only: list[str] | None = None,
    volume: str | None = None,
) -> dict:
    from dvao.viewer import server, session
    from dvao.viewer.protocol import tf_to_message

    base = tf_to_message(session.default_tf())
    results: dict = {
        "machine": machine_info(),
        "repeats": repeats,
        "model": model,
        "dvao_precision": precision,
        "dvao_precision_resolved": resolve_precision(precision, "cpu"),
        "volume": volume or "built-in sample",
        "grids": {},
    }
    for grid in grids:
        config = session.SessionConfig(max_ao=grid, model=model, precision=precision)
        sess = session.Session.open(volume, config)
        info = sess.info()
        methods = [
            m
            for m in ("lao", "dvao", "mc")
            if info["methods"][m] == "ok" and (not only or m in only)
        ]
        srv, _ = server.serve_in_thread(sess, server.ServerConfig(session=config))
        client = _Client(srv)
        entry: dict = {
            "ao_shape": info["ao_shape"],
            "preview_shape": info["preview_shape"],
            "methods": {},
        }
        try:
            after = 0
            for method in methods:
                runs = []
                for k in range(repeats + 1):  # k = 0: warm-up (numba compile, model load)
                    timing, after = server_edit(client, scaled_tf(base, k), method, after)
                    if k:
                        runs.append(timing)
                entry["methods"][method] = {
                    "server_compute_s": summary([r["compute_s"] for r in runs]),
                    "server_total_s": summary([r["total_s"] for r in runs]),
                    "bytes": runs[0]["bytes"],
                }
                if all("preview_s" in r for r in runs):
                    entry["methods"][method]["server_preview_s"] = summary(
                        [r["preview_s"] for r in runs]
                    )
                print(f"{grid}³ {method}: {entry['methods'][method]['server_total_s']}", flush=True)
            if browser:
                entry["browser"] = browser_run(srv.url, methods, repeats)
                for method, runs in entry["browser"]["ao"].items():
                    entry["methods"][method]["browser_edit_to_texture_s"] = summary(
                        [r["latencyMs"] / 1000 for r in runs]
                    )
                entry["frame_ms_512"] = summary(entry["browser"]["frame_ms"])
                entry["webgl_renderer"] = entry["browser"].get("renderer")
                del entry["browser"]
        finally:
            srv.shutdown()
            srv.server_close()
        results["grids"][str(grid)] = entry
    return results


def browser_run(url: str, methods: list[str], repeats: int) -> dict:
    if shutil.which("node") is None or not (FRONTEND / "node_modules" / "playwright-core").is_dir():
        raise SystemExit(
            "--browser needs node and playwright-core (npm ci in the front-end folder)"
        )
    out = subprocess.run(
        ["node", "bench.mjs", url, "512", ",".join(methods), str(repeats)],
        cwd=FRONTEND,
        capture_output=True,
        text=True,
        timeout=3600,
    )
    if out.returncode:
        raise SystemExit(f"browser benchmark failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", metavar="OUT", help="write the results here")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--browser", action="store_true", help="also time the browser (Chromium)")
    p.add_argument("--grids", type=int, nargs="+", default=[64, 128])
    p.add_argument("--volume", help="a volume file to serve (default: the built-in sample)")
    p.add_argument("--model", default="default", help="DVAO model (default: the installed one)")
    p.add_argument(
        "--precision", default=DEFAULT_PRECISION, choices=PRECISIONS, help=PRECISION_HELP
    )
    p.add_argument(
        "--methods",
        nargs="+",
        choices=("lao", "dvao", "mc"),
        help="only these AO methods (default: every installed one)",
    )
    p.add_argument(
        "--untrained-dvao",
        type=int,
        metavar="N",
        help="time DVAO with a seeded, untrained N³ network (speed does not depend on "
        "the weights) when no model is installed",
    )
    args = p.parse_args(argv)
    model = args.model
    if args.untrained_dvao:
        import tempfile

        model = untrained_model(
            Path(tempfile.mkdtemp(prefix="dvao-bench-model-")), args.untrained_dvao
        )
    results = run(
        args.repeats, args.browser, args.grids, model, args.precision, args.methods, args.volume
    )
    if args.untrained_dvao:
        results["model"] = f"untrained {args.untrained_dvao}³ network, seed 0 (timing only)"
    text = json.dumps(results, indent=2)
    if args.json:
        from dvao.atomic import atomic_write_text

        atomic_write_text(args.json, text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
