"""The viewer server against an attacker and a careless network: request smuggling over
keep-alive, cross-origin state changes, DNS rebinding, the token off loopback, idle and half-open
connections, and error replies that say too much."""

from __future__ import annotations

import json
import re
import socket
import tempfile
import time

import numpy as np
import pytest

from dvao.viewer import server, session
from dvao.volume.volume import Volume, normalize

TF = {"opacity": [[0.0, 0.0], [0.4, 0.0], [0.6, 0.8], [1.0, 0.8]], "color": []}


def sphere(n: int = 16) -> np.ndarray:
    z, y, x = np.mgrid[:n, :n, :n] - (n - 1) / 2
    return np.clip(1.0 - np.sqrt(x * x + y * y + z * z) / (0.45 * n), 0, 1).astype(np.float32)


def start(**config) -> server.ViewerServer:
    sess = session.Session(normalize(Volume(sphere())), "sphere", session.SessionConfig())
    srv, _ = server.serve_in_thread(sess, server.ServerConfig(**config))
    return srv


@pytest.fixture
def srv():
    s = start()
    yield s
    s.shutdown()
    s.server_close()


def connections(s: server.ViewerServer) -> list:
    """The server's open connections (uvicorn's protocol objects)."""
    return list(s._uvicorn.server_state.connections)


def wait_until(condition, seconds: float = 10.0) -> None:
    """Return as soon as ``condition()`` holds; fail after ``seconds``."""
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "the server never reached the awaited state"
        time.sleep(0.01)


def host_of(s: server.ViewerServer) -> str:
    host, port = s.server_address[:2]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def raw_request(
    verb: str, path: str, host: str, body: bytes = b"", headers: dict[str, str] | None = None
) -> bytes:
    lines = [f"{verb} {path} HTTP/1.1", f"Host: {host}"]
    lines += [f"{k}: {v}" for k, v in (headers or {}).items()]
    if body or verb == "POST":
        lines.append(f"Content-Length: {len(body)}")
    return ("\r\n".join(lines) + "\r\n\r\n").encode() + body


def connect(s: server.ViewerServer, timeout: float = 10.0) -> socket.socket:
    host, port = s.server_address[:2]
    return socket.create_connection((host, port), timeout=timeout)


def read_all(sock: socket.socket, seconds: float) -> bytes:
    """Everything the server sends within ``seconds`` (or until it closes)."""
    data = b""
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            chunk = sock.recv(65536)
        except TimeoutError:
            break
        except ConnectionResetError:
            break
        if not chunk:
            break
        data += chunk
    return data


def closed_within(sock: socket.socket, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            if not sock.recv(65536):
                return True
        except TimeoutError:
            return False
        except ConnectionResetError:
            return True
    return False


def statuses(data: bytes) -> list[int]:
    return [int(m) for m in re.findall(rb"HTTP/1\.[01] (\d{3}) ", data)]


def no_ao_job(s: server.ViewerServer, wait: float = 1.0) -> bool:
    """No AO event so far, nor within ``wait`` s (event numbers are global across sessions)."""
    events, last = s.session.jobs.events(0, 0)
    if events:
        return False
    return s.session.jobs.events(last, wait)[0] == []


def post(s, path, message, headers=None, host=None):
    """One POST on a fresh connection → (status, parsed JSON reply or raw bytes)."""
    body = json.dumps(message).encode() if not isinstance(message, bytes) else message
    hdrs = {"X-Dvao-Client": "test", "Content-Type": "application/json", "Connection": "close"}
    hdrs.update(headers or {})
    with connect(s) as sock:
        sock.sendall(raw_request("POST", path, host or host_of(s), body, hdrs))
        data = read_all(sock, 10.0)
    head, _, payload = data.partition(b"\r\n\r\n")
    try:
        payload = json.loads(payload)
    except ValueError:
        pass
    return statuses(head)[0], payload


def get(s, path, headers=None, host=None, verb="GET"):
    """One request → (status, headers dict with lower-case names, body)."""
    with connect(s) as sock:
        sock.sendall(
            raw_request(
                verb, path, host or host_of(s), headers={"Connection": "close", **(headers or {})}
            )
        )
        data = read_all(sock, 10.0)
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    hdrs = {}
    for line in lines[1:]:
        k, _, v = line.partition(":")
        hdrs.setdefault(k.strip().lower(), v.strip())
    return int(lines[0].split()[1]), hdrs, body


# ------------------------------------------------------------------ smuggling
def smuggled_ao(host: str) -> bytes:
    body = json.dumps({"tf": TF, "method": "lao"}).encode()
    return raw_request(
        "POST", "/api/ao", host, body, {"X-Dvao-Client": "1", "Content-Type": "application/json"}
    )


def smuggled_upload(host: str) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.arange(3 * 4 * 5, dtype=np.float32).reshape(3, 4, 5))
    return raw_request(
        "POST",
        "/api/volume/upload",
        host,
        buf.getvalue(),
        {"X-Dvao-Client": "1", "X-Dvao-Filename": "attacker.npy"},
    )


REFUSALS = {
    "no-client-header": ("POST", "/api/ao", {}, None, 403),
    "foreign-host": ("POST", "/api/ao", {"X-Dvao-Client": "1"}, "evil.example:80", 403),
    "unknown-route": ("POST", "/api/nothing", {"X-Dvao-Client": "1"}, None, 404),
    "get-with-a-body": ("GET", "/api/nothing", {}, None, 404),
}


@pytest.mark.parametrize("inner", ["ao", "upload"])
@pytest.mark.parametrize("refusal", sorted(REFUSALS))
def test_a_refused_request_whose_body_is_a_second_request_never_runs_it(srv, refusal, inner):
    verb, path, headers, host, status = REFUSALS[refusal]
    second = (smuggled_ao if inner == "ao" else smuggled_upload)(host_of(srv))
    outer = raw_request(verb, path, host or host_of(srv), second, headers)
    with connect(srv) as sock:
        sock.sendall(outer)
        data = read_all(sock, 3.0)
    assert statuses(data) == [status], data[:500]
    assert no_ao_job(srv), "the smuggled AO request ran"
    info = srv.session.info()
    assert info["name"] == "sphere" and info["shape"] == [16, 16, 16], "the upload ran"


def test_a_refused_request_closes_the_connection(srv):
    with connect(srv) as sock:
        sock.sendall(raw_request("POST", "/api/ao", host_of(srv), b"{}", {}))
        data = read_all(sock, 5.0)
        assert statuses(data) == [403]
        assert b"connection: close" in data.lower()


def test_keep_alive_still_serves_several_requests_on_one_connection(srv):
    with connect(srv) as sock:
        req = raw_request("GET", "/api/health", host_of(srv))
        sock.sendall(req + req)
        data = b""
        while data.count(b'{"status": "ok"}') + data.count(b'{"status":"ok"}') < 2:
            chunk = sock.recv(65536)
            assert chunk, data
            data += chunk
        assert statuses(data) == [200, 200]


# --------------------------------------------------------------- same origin only
def cross_origin_cases(s) -> dict[str, dict[str, str]]:
    port = s.server_address[1]
    return {
        "other-port": {"Origin": f"http://127.0.0.1:{port + 1}"},
        "other-name": {"Origin": f"http://localhost:{port}"},  # Host says 127.0.0.1
        "https": {"Origin": f"https://127.0.0.1:{port}"},
        "null": {"Origin": "null"},
        "foreign": {"Origin": "http://evil.example"},
        "same-site-no-origin": {"Sec-Fetch-Site": "same-site"},
        "cross-site-no-origin": {"Sec-Fetch-Site": "cross-site"},
        "origin-wins-over-fetch-site": {
            "Origin": f"http://127.0.0.1:{port + 1}",
            "Sec-Fetch-Site": "same-origin",
        },
    }


def test_state_changing_requests_from_another_origin_are_refused(srv):
    for name, headers in cross_origin_cases(srv).items():
        status, reply = post(srv, "/api/ao", {"tf": TF, "method": "lao"}, headers)
        assert status == 403 and "origin" in reply["error"].lower(), (name, reply)
    assert no_ao_job(srv)


def test_state_changing_requests_from_the_servers_own_origin_pass(srv):
    port = srv.server_address[1]
    for headers in [
        {"Origin": f"http://127.0.0.1:{port}"},
        {"Origin": f"http://127.0.0.1:{port}", "Sec-Fetch-Site": "same-origin"},
        {"Sec-Fetch-Site": "same-origin"},
        {"Sec-Fetch-Site": "none"},
        {},  # not a browser (curl, scripts, the benchmark)
    ]:
        status, reply = post(srv, "/api/tf/random", {"seed": 3}, headers)
        assert status == 200 and reply["opacity"], (headers, reply)
    status, _ = post(
        srv,
        "/api/tf/random",
        {"seed": 3},
        {"Origin": f"http://localhost:{port}"},
        host=f"localhost:{port}",
    )
    assert status == 200


# ------------------------------------------------------------ off loopback, IPv6
def test_off_loopback_every_api_call_needs_the_per_start_token():
    srv = start(host="0.0.0.0")
    other = start(host="0.0.0.0")
    try:
        token = srv.token
        assert token and len(token) >= 20 and token != other.token
        assert f"?token={token}" in srv.url
        host = f"127.0.0.1:{srv.server_address[1]}"
        assert get(srv, "/api/health", host=host)[0] == 403
        assert get(srv, "/api/health?token=wrong", host=host)[0] == 403
        assert get(srv, f"/api/health?token={other.token}", host=host)[0] == 403
        assert get(srv, f"/api/health?token={token}", host=host)[0] == 200
        assert get(srv, "/api/info", {"X-Dvao-Token": token}, host=host)[0] == 200
        status, reply = post(srv, "/api/tf/random", {"seed": 1}, host=host)
        assert status == 403 and "token" in reply["error"]
        assert (
            post(srv, "/api/tf/random", {"seed": 1}, {"X-Dvao-Token": token}, host=host)[0] == 200
        )
        # The page itself is public; opened with the token it sets the cookie the API then takes.
        status, headers, body = get(srv, f"/?token={token}", host=host)
        assert status == 200 and b"viewer.js" in body
        cookie = headers["set-cookie"]
        assert "httponly" in cookie.lower() and "samesite=strict" in cookie.lower()
        pair = cookie.split(";")[0]
        assert get(srv, "/api/info", {"Cookie": pair}, host=host)[0] == 200
        assert get(srv, "/", host=host)[0] == 200
    finally:
        for s in (srv, other):
            s.shutdown()
            s.server_close()


def test_off_loopback_the_host_check_stays_and_allow_host_names_extra_names():
    srv = start(host="0.0.0.0", allow_hosts=("viewer.lan",))
    try:
        t = {"X-Dvao-Token": srv.token}
        port = srv.server_address[1]
        assert get(srv, "/api/health", t, host=f"evil.example:{port}")[0] == 403  # DNS rebinding
        assert get(srv, "/api/health", t, host=f"192.168.7.9:{port}")[0] == 200  # an address
        assert get(srv, "/api/health", t, host=f"[fe80::1]:{port}")[0] == 200
        assert get(srv, "/api/health", t, host=f"viewer.lan:{port}")[0] == 200
        assert get(srv, "/api/health", t, host=f"VIEWER.LAN:{port}")[0] == 200
        assert get(srv, "/api/health", t, host=f"viewer.lan.evil.example:{port}")[0] == 403
    finally:
        srv.shutdown()
        srv.server_close()


def test_loopback_needs_no_token_but_a_configured_one_is_enforced(srv):
    assert srv.token is None and "token" not in srv.url
    s2 = start(token="s3cret-s3cret-s3cret")
    try:
        assert get(s2, "/api/health")[0] == 403
        assert get(s2, "/api/health", {"X-Dvao-Token": "s3cret-s3cret-s3cret"})[0] == 200
    finally:
        s2.shutdown()
        s2.server_close()


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _ipv6_loopback(), reason="no IPv6 loopback on this machine")
def test_ipv6_loopback():
    srv = start(host="::1")
    try:
        port = srv.server_address[1]
        assert srv.url == f"http://[::1]:{port}/" and srv.token is None
        assert get(srv, "/api/health")[0] == 200
        origin = {"Origin": f"http://[::1]:{port}"}
        assert post(srv, "/api/tf/random", {"seed": 2}, origin)[0] == 200
        other = {"Origin": f"http://[::1]:{port + 1}"}
        assert post(srv, "/api/tf/random", {"seed": 2}, other)[0] == 403
    finally:
        srv.shutdown()
        srv.server_close()


# --------------------------------------------------------------------- the rest
def test_idle_and_half_open_connections_are_closed():
    srv = start(idle_timeout=0.5)
    try:
        with connect(srv) as silent, connect(srv) as slow:
            slow.sendall(b"GET /api/health HTTP/1.1\r\n")
            t0 = time.monotonic()
            for _ in range(8):  # a header byte every 0.2 s never completes the request
                time.sleep(0.2)
                try:
                    slow.sendall(b"X")
                except OSError:
                    break
            assert closed_within(slow, 2.0) and time.monotonic() - t0 < 3.0
            assert closed_within(silent, 2.0)
        with connect(srv) as stalled:  # a body that never arrives
            stalled.sendall(
                raw_request(
                    "POST", "/api/tf/random", host_of(srv), headers={"X-Dvao-Client": "1"}
                ).replace(b"Content-Length: 0", b"Content-Length: 100")
                + b'{"seed"'
            )
            data = read_all(stalled, 3.0)
            assert statuses(data) == [408]
        with connect(srv) as kept:  # after a reply, the connection idles out too
            kept.sendall(raw_request("GET", "/api/health", host_of(srv)))
            assert statuses(read_all(kept, 2.0)) == [200]
    finally:
        srv.shutdown()
        srv.server_close()


def test_idle_sockets_never_lock_a_user_out():
    """66 idle sockets (more than the bound) do not make the server refuse a
    new client: the longest-idle socket is closed to make room, the newest ones stay."""
    srv = start(idle_timeout=30)
    try:
        held = [connect(srv) for _ in range(66)]
        wait_until(lambda: len(connections(srv)) >= 64)  # the bound: the rest made room already
        status, _, body = get(srv, "/api/health")
        assert status == 200 and json.loads(body) == {"status": "ok"}
        assert closed_within(held[0], 2.0)  # the oldest idle sockets made room
        newest = held[-1]
        close = {"Connection": "close"}
        newest.sendall(raw_request("GET", "/api/health", host_of(srv), headers=close))
        assert statuses(read_all(newest, 2.0)) == [200]
        for s in held:
            s.close()
    finally:
        srv.shutdown()
        srv.server_close()


def test_open_connections_are_bounded_when_all_are_busy():
    """Connections busy with a request (long-polls) are never closed for a newcomer: beyond the
    bound a new one is answered 503."""
    srv = start(max_connections=4, idle_timeout=30)
    try:
        held = [connect(srv) for _ in range(4)]
        for s in held:
            poll = "/api/ao/events?after=0&timeout=3"
            s.sendall(raw_request("GET", poll, host_of(srv), headers={"Connection": "close"}))
        wait_until(lambda: len(connections(srv)) == 4 and all(c._busy() for c in connections(srv)))
        with connect(srv) as extra:  # answered at once, before it sends anything (no reset)
            data = read_all(extra, 3.0)
            assert statuses(data) == [503] and b"too many open connections" in data, data
        for s in held:  # the long-polls were answered in full
            assert statuses(read_all(s, 6.0)) == [200]
            s.close()
        wait_until(lambda: len(connections(srv)) < 4)
        assert get(srv, "/api/health")[0] == 200
    finally:
        srv.shutdown()
        srv.server_close()


def test_deeply_nested_json_is_400(srv):
    deep = b"[" * 100_000 + b"]" * 100_000
    status, reply = post(srv, "/api/ao", deep)
    assert status == 400 and "deep" in reply["error"], reply
    deep_tf = {"tf": {"opacity": [[0, 0]], "color": [], "name": json.loads("[" * 500 + "]" * 500)}}
    status, reply = post(srv, "/api/ao", {**deep_tf, "method": "lao"})
    assert status == 400


def test_error_messages_do_not_echo_huge_arrays(srv):
    points = [[i / 4096, 0.5] for i in range(4097)]
    status, reply = post(srv, "/api/ao", {"tf": {"opacity": points, "color": []}, "method": "lao"})
    assert status == 400 and len(reply["error"]) < 300, len(reply["error"])
    assert "4097" in reply["error"] and "long" in reply["error"]


def test_413_reports_the_size_that_was_sent(srv):
    n = server.MAX_JSON + 12345
    status, reply = post(srv, "/api/ao", b"x" * n)
    assert (
        status == 413 and f"{n} bytes" in reply["error"] and str(server.MAX_JSON) in reply["error"]
    )


@pytest.mark.parametrize("name", ["bad.npy", "bad.nii.gz", "bad.nii", "bad.dcm"])
def test_a_garbage_upload_does_not_show_the_servers_temporary_path(srv, name):
    status, reply = post(srv, "/api/volume/upload", b"garbage" * 100, {"X-Dvao-Filename": name})
    assert status == 400 and name in reply["error"]
    assert tempfile.gettempdir() not in reply["error"] and "dvao-upload" not in reply["error"]


def test_headers_head_and_options(srv):
    status, headers, body = get(srv, "/")
    assert status == 200 and "frame-ancestors 'none'" in headers["content-security-policy"]
    assert headers["x-content-type-options"] == "nosniff"
    status, headers, body = get(srv, "/api/health", verb="HEAD")
    assert status == 200 and body == b"" and int(headers["content-length"]) > 0
    status, headers, body = get(srv, "/", verb="HEAD")
    assert status == 200 and body == b""
    status, headers, _ = get(srv, "/api/ao", verb="OPTIONS")
    assert status == 204 and "POST" in headers["allow"]
    assert not any(k.startswith("access-control-") for k in headers)  # no CORS, ever
    assert get(srv, "/api/nothing", verb="OPTIONS")[0] == 404
    status, headers, _ = get(srv, "/api/ao")  # GET on a POST route
    assert status == 405 and headers["allow"] == "POST, OPTIONS"
    assert headers["allow"] == get(srv, "/api/ao", verb="OPTIONS")[1]["allow"]
    for path in ("/api/health", "/api/presets/bone", "/api/ao/volume/1", "/static/style.css"):
        status, headers, _ = get(srv, path, verb="OPTIONS")
        assert status == 204 and headers["allow"] == "GET, HEAD, OPTIONS", path
    assert get(srv, "/static/a/b.css", verb="OPTIONS")[0] == 404  # one path segment only


# ------------------------------------------- framing: Content-Length with Transfer-Encoding
def _both_framings(host: str, path: str, declared: int, payload: bytes) -> bytes:
    head = (
        f"POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
        "X-Dvao-Client: test\r\n"
        f"Content-Length: {declared}\r\nTransfer-Encoding: chunked\r\n\r\n"
    )
    return head.encode() + b"%x\r\n%s\r\n0\r\n\r\n" % (len(payload), payload)


def test_content_length_with_transfer_encoding_is_refused_and_closes(srv):
    """RFC 9112 §6.1: a message with both is an error; nothing after it is read as a request."""
    with connect(srv) as sock:
        sock.sendall(
            _both_framings(host_of(srv), "/api/tf/random", 4, b'{"seed": 1}')
            + raw_request("GET", "/api/health", host_of(srv))
        )
        data = read_all(sock, 5.0)
    assert statuses(data) == [400], data
    assert b"connection: close" in data.lower()
    assert b"Transfer-Encoding" in data


def test_both_framings_do_not_get_past_the_size_limit(srv):
    big = b'{"name": "x.json", "text": "' + b"a" * (8 << 20) + b'"}'
    with connect(srv) as sock:
        sock.sendall(_both_framings(host_of(srv), "/api/tf/import", 10, big[:65536]))
        data = read_all(sock, 5.0)
    assert statuses(data) == [400], data


def test_a_host_header_with_more_than_a_port_is_refused(srv):
    host, port = srv.server_address[:2]
    status, _, _ = get(srv, "/api/health", host=f"{host}:{port}@evil.example")
    assert status == 403
    assert get(srv, "/api/health")[0] == 200


def test_cross_site_reads_are_refused(srv):
    for path in ("/api/info", "/api/ao/events?after=0&timeout=0", "/"):
        assert get(srv, path, headers={"Sec-Fetch-Site": "cross-site"})[0] == 403, path
    assert get(srv, "/api/info", headers={"Sec-Fetch-Site": "same-origin"})[0] == 200
    assert get(srv, "/", headers={"Sec-Fetch-Site": "none"})[0] == 200  # typed in the address bar
