"""A page on another local origin (another port of 127.0.0.1) attacks the viewer from headless
Chromium: no-cors POSTs whose bodies are complete second requests (an AO job, an upload that would
replace the volume), and a CORS upload that needs a preflight. The viewer's state must not change.
The viewer's own page, opened in the same browser, still works (its POSTs are same-origin).

Needs only ``/usr/bin/chromium`` (``DVAO_CHROMIUM``); skipped without it.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import tempfile
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from dvao.viewer import server, session
from dvao.volume.volume import Volume, normalize

CHROMIUM = os.environ.get("DVAO_CHROMIUM", "/usr/bin/chromium")
TF = {"opacity": [[0.0, 0.0], [0.4, 0.0], [0.6, 0.8], [1.0, 0.8]], "color": []}

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is missing")

ATTACK_PAGE = """<!doctype html><html><head><title>attack</title></head><body><script>
const V = %(viewer)s;
const attempt = async (path, init) => {
  try { const r = await fetch(V + path, init); return r.type + " " + r.status; }
  catch (e) { return "error " + e.message; }
};
(async () => {
  const bin = async (name) => (await fetch("/" + name)).arrayBuffer();
  const [ao, upload, npy] = [await bin("ao.bin"), await bin("upload.bin"), await bin("v.npy")];
  const out = [];
  out.push(await attempt("/api/ao", {method: "POST", mode: "no-cors", body: ao}));
  out.push(await attempt("/api/ao", {method: "POST", mode: "no-cors", body: new Blob([ao]),
    headers: {"Content-Type": "text/plain"}}));
  out.push(await attempt("/api/volume/upload", {method: "POST", mode: "no-cors", body: upload}));
  out.push(await attempt("/api/nothing", {method: "POST", mode: "no-cors", body: upload}));
  out.push(await attempt("/api/ao", {method: "POST", mode: "no-cors",
    body: JSON.stringify({tf: %(tf)s, method: "lao"})}));
  out.push(await attempt("/api/volume/upload", {method: "POST", mode: "cors", body: npy,
    headers: {"X-Dvao-Client": "1", "X-Dvao-Filename": "attacker.npy"}}));
  const form = new FormData();
  form.append("f", new Blob([upload]), "x.npy");
  out.push(await attempt("/api/volume/upload", {method: "POST", mode: "no-cors", body: form}));
  document.body.dataset.results = JSON.stringify(out);
  document.title = "done";
})();
</script></body></html>
"""


def smuggled(host: str, path: str, body: bytes, headers: dict[str, str]) -> bytes:
    lines = [f"POST {path} HTTP/1.1", f"Host: {host}", f"Content-Length: {len(body)}"]
    lines += [f"{k}: {v}" for k, v in headers.items()]
    return ("\r\n".join(lines) + "\r\n\r\n").encode() + body


def attacker_server(files: dict[str, bytes]) -> ThreadingHTTPServer:
    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):
            body = files.get(self.path.lstrip("/"))
            if body is None:
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html" if self.path == "/" else "text/plain")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return httpd


CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-networking",
]


def dump_dom(url: str, budget_ms: int = 20000) -> str:
    with tempfile.TemporaryDirectory(prefix="dvao-chromium-") as profile:
        run = subprocess.run(
            [
                CHROMIUM,
                *CHROMIUM_ARGS,
                f"--user-data-dir={profile}",
                f"--virtual-time-budget={budget_ms}",
                "--dump-dom",
                url,
            ],
            capture_output=True,
            text=True,
            timeout=180,
        )
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stdout


def test_a_page_on_another_local_origin_cannot_change_the_viewer():
    sess = session.Session(normalize(Volume(np.ones((8, 8, 8), np.float32))), "mine")
    srv, _ = server.serve_in_thread(sess)
    host = f"127.0.0.1:{srv.server_address[1]}"
    buf = io.BytesIO()
    np.save(buf, np.arange(3 * 4 * 5, dtype=np.float32).reshape(3, 4, 5))
    npy = buf.getvalue()
    ao = json.dumps({"tf": TF, "method": "lao"}).encode()
    client = {"X-Dvao-Client": "1"}
    files = {
        "ao.bin": smuggled(host, "/api/ao", ao, {**client, "Content-Type": "application/json"}),
        "upload.bin": smuggled(
            host, "/api/volume/upload", npy, {**client, "X-Dvao-Filename": "attacker.npy"}
        ),
        "v.npy": npy,
    }
    evil = attacker_server(files)
    files[""] = (
        ATTACK_PAGE % {"viewer": json.dumps(f"http://{host}"), "tf": json.dumps(TF)}
    ).encode()
    try:
        dom = dump_dom(f"http://127.0.0.1:{evil.server_address[1]}/")
        found = re.search(r'data-results="([^"]*)"', dom)
        assert found, dom[-2000:]
        results = json.loads(found.group(1).replace("&quot;", '"'))
        assert len(results) == 7, results  # every attempt ran (no-cors ones resolve opaque)
        assert results[-2].startswith("error"), results  # the preflight is never granted
        events, last = srv.session.jobs.events(0, 0)  # event numbers are global
        events += srv.session.jobs.events(last, 1.5)[0]
        assert events == [], f"a cross-origin request started AO: {events}"
        info = srv.session.info()
        assert info["name"] == "mine" and info["shape"] == [8, 8, 8], info
    finally:
        evil.shutdown()
        evil.server_close()
        srv.shutdown()
        srv.server_close()


class Browser:
    """Headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
    JSON messages ending in NUL, commands on the browser's fd 3, replies on its fd 4)."""

    def __init__(self, profile: str) -> None:
        to_browser, self._to = os.pipe()
        self._from, from_browser = os.pipe()
        args = [*CHROMIUM_ARGS, f"--user-data-dir={profile}", "--remote-debugging-pipe"]
        self.proc = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{to_browser} 4>&{from_browser}', CHROMIUM, *args],
            pass_fds=(to_browser, from_browser),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_browser)
        os.close(from_browser)
        self._buf = b""
        self._id = 0
        self.session = None

    def call(self, method: str, **params):
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if self.session and not method.startswith(("Target.", "Browser.")):
            message["sessionId"] = self.session
        os.write(self._to, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                chunk = os.read(self._from, 1 << 16)
                assert chunk, "chromium went away"
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(reply["error"].get("message", reply))
                return reply["result"]

    def open(self, url: str) -> None:
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
            "sessionId"
        ]
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str):
        for attempt in range(50):  # the first tries may still meet about:blank, then unload it
            try:
                result = self.call(
                    "Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True
                )
                break
            except RuntimeError as exc:
                if "context" not in str(exc) or attempt == 49:
                    raise
                time.sleep(0.1)
        assert "exceptionDetails" not in result, result
        return result["result"].get("value")

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (AssertionError, OSError, RuntimeError):
            pass
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        os.close(self._to)
        os.close(self._from)


def test_the_viewers_own_page_still_talks_to_it():
    """Same origin: the page loads, and its POSTs (Chromium sends Origin) pass the Origin check."""
    sess = session.Session(normalize(Volume(np.ones((8, 8, 8), np.float32))), "mine")
    srv, _ = server.serve_in_thread(sess)
    with tempfile.TemporaryDirectory(prefix="dvao-chromium-") as profile:
        browser = Browser(profile)
        try:
            browser.open(srv.url + "?size=64")
            ready = """new Promise((ok, fail) => { const t0 = Date.now(); const wait = () =>
                window.dvao ? window.dvao.ready.then(() => ok(true), fail)
                : Date.now() - t0 > 60000 ? fail(new Error("no window.dvao"))
                : setTimeout(wait, 100); wait(); })"""
            assert browser.evaluate(ready) is True
            status = browser.evaluate(
                """fetch("/api/ao", {method: "POST", body: JSON.stringify({tf: TF, method: "none"}),
                headers: {"X-Dvao-Client": "1", "Content-Type": "application/json"}})
                .then(async (r) => r.status + " " + await r.text())""".replace("TF", json.dumps(TF))
            )
            assert status.startswith("200"), status
            assert browser.evaluate("document.getElementById('error').hidden") is True
        finally:
            browser.close()
            srv.shutdown()
            srv.server_close()
