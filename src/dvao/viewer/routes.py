"""The viewer's routes: the ASGI application (:class:`App`: checks, routing with Starlette's
router, bodies, errors) and the handlers (:class:`Handler`), run on Starlette's thread pool because
the session and the AO jobs are synchronous."""

from __future__ import annotations

import json
import mimetypes
import re
import time
import traceback
from pathlib import Path
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Match, Route

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction
from dvao.viewer import protocol, session
from dvao.viewer.protocol import ProtocolError
from dvao.viewer.security import COMMON_HEADERS, clean_message
from dvao.viewer.transport import DRAIN_LIMIT, Body, Disconnected

STATIC = Path(__file__).with_name("static")
MAX_JSON = 1 << 20
"""Largest JSON request body (1 MiB)."""
LONG_POLL_MAX = 30.0
_STATIC_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class App:
    """The ASGI application: checks, routing, bodies, errors."""

    def __init__(self, server: Any) -> None:  # a dvao.viewer.server.ViewerServer
        self.server = server

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return
        body = Body(scope, receive, self.server.config.idle_timeout)
        request = Request(scope)
        refused = False
        try:
            try:
                if body.ambiguous:
                    raise ProtocolError(
                        400, "a request may not carry both Content-Length and Transfer-Encoding"
                    )
                self.server.guard.check(request)
            except ProtocolError:
                refused = True
                raise
            response = await self.route(request, body)
        except ProtocolError as exc:
            response = error_reply(exc.status, exc.message, request)
        except DvaoError as exc:
            response = error_reply(400, str(exc), request)
        except Disconnected:
            return
        except Exception as exc:
            traceback.print_exc()
            response = error_reply(500, f"internal error {type(exc).__name__}: {exc}", request)
        if refused or not body.done:
            # The body was not read to its end (refused, or the route takes none): close the
            # connection, so that no byte of it is ever taken for a request. Read small ones away
            # first, so that the client sees the reply and not a reset.
            try:
                small = body.length is not None and body.length <= DRAIN_LIMIT
                if not body.timed_out and not body.ambiguous and small:
                    await body.drain()
            except (ProtocolError, Disconnected):
                pass
            response.headers["Connection"] = "close"
        await response(scope, receive, send)

    async def route(self, request: Request, body: Body) -> Response:
        verb, path = request.method, request.url.path
        scope = dict(request.scope, method="GET" if verb == "OPTIONS" else verb)
        found, params, allowed = match(scope)
        if verb == "OPTIONS":
            if not allowed:
                raise ProtocolError(404, "not found")
            return Response(status_code=204, headers={**COMMON_HEADERS, "Allow": allowed})
        if found is None:
            if allowed:
                response = error_reply(405, f"{verb[:20]} is not allowed on {path[:100]}", request)
                response.headers["Allow"] = allowed
                return response
            if path.startswith("/api/"):
                raise ProtocolError(404, f"no API route {verb[:20]} {path[:100]}")
            raise ProtocolError(404, "not found")
        data = None
        if found.body_limit is not None:
            limit = found.body_limit
            data = await body.read(self.server.config.max_upload if limit == UPLOAD else limit)
        arg = next(iter(params.values()), None)
        return await run_in_threadpool(found.endpoint, Handler(self.server, request, data), arg)


def error_reply(status: int, message: str, request: Request | None = None) -> Response:
    filename = request.headers.get("x-dvao-filename", "")[:100] if request is not None else ""
    body = json.dumps({"error": clean_message(message, filename)}).encode("utf-8")
    return Response(body, status, headers=COMMON_HEADERS, media_type="application/json")


class Handler:
    """One request's view of the server for the route functions (run on a worker thread)."""

    def __init__(self, server: Any, request: Request, body: bytes | None) -> None:
        self.server = server
        self.request = request
        self.headers = request.headers
        self.query = request.query_params
        self.body = body

    # --------------------------------------------------------------- replies
    def send_bytes(
        self,
        body: bytes,
        content_type: str,
        status: int = 200,
        headers: dict[str, str] | None = None,
    ) -> Response:
        return Response(
            body, status, headers={**COMMON_HEADERS, **(headers or {})}, media_type=content_type
        )

    def send_json(self, obj: Any, status: int = 200) -> Response:
        return self.send_bytes(json.dumps(obj).encode("utf-8"), "application/json", status)

    def read_json(self, name: str) -> Any:
        return protocol.parse_json(self.body or b"", name)

    # ----------------------------------------------------------------- routes
    def static(self, name: str | None) -> Response:
        path = self.request.url.path
        name = "index.html" if name is None else name
        file = self.server.static_files.get(name) if _STATIC_NAME.match(name) else None
        if file is None:
            raise ProtocolError(404, "not found")
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        if kind.startswith("text/") or kind.endswith("javascript"):
            kind += "; charset=utf-8"
        response = self.send_bytes(file.read_bytes(), kind)
        guard = self.server.guard
        if path == "/" and guard.token and guard.token_ok(self.request):
            # Opened with ?token=…: the page's own API calls then carry it as a cookie, which
            # no other site's requests carry (SameSite=Strict) and no script can read (HttpOnly).
            response.set_cookie(
                guard.cookie, guard.token, httponly=True, samesite="strict", path="/"
            )
        return response

    def health(self, _=None) -> Response:
        return self.send_json({"status": "ok"})

    def info(self, _=None) -> Response:
        info = self.server.session.info()
        info["presets"] = session.preset_names()
        info["export_formats"] = sorted(session.EXPORT_FORMATS)
        info["open_path"] = self.server.config.open_root is not None
        info["max_upload"] = self.server.config.max_upload
        first = self.server.initial_tf
        info["first_tf"] = (
            f"the TF given with --tf ({first.name})"
            if first is not None
            else self.server.session.first_tf().meta.get("why", "")
        )
        return self.send_json(info)

    def histogram(self, _=None) -> Response:
        return self.send_json(self.server.session.histogram)

    def intensity(self, _=None) -> Response:
        body, headers = protocol.volume_payload(self.server.session.display)
        return self.send_bytes(body, "application/octet-stream", headers=headers)

    def initial_tf(self, _=None) -> Response:
        tf = self.server.session.page_tf(self.server.initial_tf)
        return self.send_json(protocol.tf_to_message(tf))

    def preset(self, name: str) -> Response:
        if name not in session.preset_names():
            raise ProtocolError(404, f"no preset {name[:100]!r}")
        current = self.server.session
        return self.send_json(
            protocol.tf_to_message(current.normalized_tf(session.preset_tf(name)))
        )

    def ao_submit(self, _=None) -> Response:
        request = self.read_json("AORequest")
        tf = protocol.tf_from_message(request["tf"])
        refine = request.get("refine", request["method"] in protocol.REFINED_BY_DEFAULT)
        job = self.server.session.jobs.submit(tf, request["method"], refine)
        return self.send_json({"job": job})

    def ao_events(self, _=None) -> Response:
        try:
            after = int(self.query.get("after", "0"))
            timeout = min(LONG_POLL_MAX, max(0.0, float(self.query.get("timeout", "0"))))
        except ValueError:
            raise ProtocolError(400, "after and timeout must be numbers") from None
        deadline = time.monotonic() + timeout
        while True:  # in slices, so that a shutdown does not wait for a 30 s poll
            jobs = self.server.session.jobs
            left = deadline - time.monotonic()
            events, last = jobs.events(after, max(0.0, min(0.5, left)))
            if events or left <= 0.5 or self.server.stopping.is_set():
                break
        return self.send_json(protocol.validate("AOEvents", {"events": events, "last": last}))

    def ao_volume(self, seq: str) -> Response:
        if not seq.isdigit():
            raise ProtocolError(404, "no such AO result")
        ao = self.server.session.jobs.result(int(seq))
        if ao is None:
            raise ProtocolError(404, f"AO result {seq[:20]} is gone or never existed")
        body, headers = protocol.volume_payload(ao)
        return self.send_bytes(body, "application/octet-stream", headers=headers)

    def tf_random(self, _=None) -> Response:
        request = self.read_json("RandomTFRequest")
        current = self.server.session
        tf = session.random_tf(
            current.volume.data, request["seed"], request.get("variant", "paper")
        )
        return self.send_json(protocol.tf_to_message(current.normalized_tf(tf)))

    def tf_import(self, _=None) -> Response:
        """A TF file: its TF; a preset list without ``X-Dvao-Preset``: the names to pick from
        (``TFChoices``); a colour map only: its colours (``ColorMapMessage``)."""
        filename = self.headers.get("X-Dvao-Filename") or ""
        picked = self.headers.get("X-Dvao-Preset") or None
        body = self.body or b""
        entries = session.tf_file_presets(body, filename)
        if picked is None and len(entries) > 1:
            reply = {
                "file": Path(filename).name[:200],
                "choices": [{"name": e.name, "colors_only": e.colors_only} for e in entries],
            }
            return self.send_json(protocol.validate("TFChoices", reply))
        entry = entries[0] if picked is None and entries else None  # a list of one
        entry = next((e for e in entries if e.name == picked), entry)
        current = self.server.session
        if entry is not None and entry.colors_only:
            cmap = session.read_colors_bytes(body, filename, picked)
            tf = TransferFunction([[0.0, 1.0]], cmap.points, data_range=cmap.data_range)
            color = protocol.tf_to_message(current.normalized_tf(tf))["color"]
            reply = {"name": cmap.name[:200], "colors_only": True, "color": color}
            return self.send_json(protocol.validate("ColorMapMessage", reply))
        tf = session.read_tf_bytes(body, filename, picked)
        return self.send_json(protocol.tf_to_message(current.normalized_tf(tf)))

    def tf_export(self, _=None) -> Response:
        request = self.read_json("ExportRequest")
        tf = self.server.session.in_data_values(protocol.tf_from_message(request["tf"]))
        body, filename = session.write_tf_bytes(tf, request["format"])
        return self.send_bytes(
            body,
            "application/octet-stream",
            headers={"Content-Disposition": f'attachment; filename="{filename}"'},
        )

    def volume_open(self, _=None) -> Response:
        request = self.read_json("OpenPathRequest")
        root = self.server.config.open_root
        if root is None:
            raise ProtocolError(
                403, "opening server-side paths is off; start dvao view with --open-root FOLDER"
            )
        root = root.resolve()
        target = (root / request["path"]).resolve()
        if not target.is_relative_to(root):
            raise ProtocolError(403, "that path is outside the folder this server may open")
        if not target.exists():
            raise ProtocolError(404, f"no such file below the open root: {request['path']}")
        self.server.replace_session(session.Session.open(target, self.server.config.session))
        return self.info()

    def settings(self, _=None) -> Response:
        request = self.read_json("SettingsRequest")
        current = self.server.session
        tf = protocol.tf_from_message(request["tf"]) if "tf" in request else None
        new = current.with_settings(
            window=request.get("window", "keep"),
            max_ao=request.get("ao_grid"),
            gt_rays=request.get("gt_rays"),
            lao_preset=request.get("lao"),
            tf=tf,
        )
        self.server.replace_session(new, keep_initial_tf=True)
        return self.info()

    def volume_upload(self, _=None) -> Response:
        name = self.headers.get("X-Dvao-Filename") or ""
        new = session.Session.from_upload(self.body or b"", name, self.server.config.session)
        self.server.replace_session(new)
        return self.info()


UPLOAD = "upload"
"""A route's body limit that is the server's ``max_upload``."""


def _route(path: str, handler, method: str = "GET", body: int | str | None = None) -> Route:
    route = Route(path, handler, methods=[method])
    route.body_limit = body  # bytes, UPLOAD, or None: the route reads no body
    return route


ROUTES = [
    _route("/", Handler.static),
    _route("/static/{name}", Handler.static),
    _route("/api/health", Handler.health),
    _route("/api/info", Handler.info),
    _route("/api/histogram", Handler.histogram),
    _route("/api/volume/intensity", Handler.intensity),
    _route("/api/tf/initial", Handler.initial_tf),
    _route("/api/presets/{name}", Handler.preset),
    _route("/api/ao", Handler.ao_submit, "POST", MAX_JSON),
    _route("/api/ao/events", Handler.ao_events),
    _route("/api/ao/volume/{seq}", Handler.ao_volume),
    _route("/api/tf/random", Handler.tf_random, "POST", MAX_JSON),
    _route("/api/tf/import", Handler.tf_import, "POST", MAX_JSON),
    _route("/api/tf/export", Handler.tf_export, "POST", MAX_JSON),
    _route("/api/volume/open", Handler.volume_open, "POST", MAX_JSON),
    _route("/api/settings", Handler.settings, "POST", MAX_JSON),
    _route("/api/volume/upload", Handler.volume_upload, "POST", UPLOAD),
]
"""Starlette routes (a GET route answers HEAD too); each handler takes the :class:`Handler` and
the route's one path parameter, if any."""


def match(scope: dict[str, Any]) -> tuple[Route | None, dict[str, Any], str]:
    """``(route, path parameters, Allow header)``: the route that serves this method and path
    (None when none does), and the methods served on the path ("" when nothing is)."""
    found, params, methods = None, {}, set()
    for route in ROUTES:
        kind, child = route.matches(scope)
        if kind == Match.NONE:
            continue
        methods |= route.methods
        if kind == Match.FULL and found is None:
            found, params = route, child.get("path_params", {})
    order = [m for m in ("GET", "HEAD", "POST") if m in methods]
    return found, params, ", ".join([*order, "OPTIONS"]) if order else ""
