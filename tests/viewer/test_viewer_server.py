"""The viewer's HTTP API, over real requests to a server on 127.0.0.1, port 0, in a thread."""

from __future__ import annotations

import http.client
import json
import time
from pathlib import Path

import numpy as np
import pytest

from dvao.viewer import protocol, server, session
from dvao.volume.volume import Volume, normalize

TF = {"opacity": [[0.0, 0.0], [0.4, 0.0], [0.6, 0.8], [1.0, 0.8]], "color": []}


def sphere(n: int = 20) -> np.ndarray:
    z, y, x = np.mgrid[:n, :n, :n] - (n - 1) / 2
    return np.clip(1.0 - np.sqrt(x * x + y * y + z * z) / (0.45 * n), 0, 1).astype(np.float32)


class Client:
    def __init__(self, srv: server.ViewerServer):
        self.host, self.port = srv.server_address[:2]

    def request(self, verb, path, body=None, headers=None, host=None):
        conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
        hdrs = {"Host": host or f"127.0.0.1:{self.port}"}
        if verb == "POST":
            hdrs["X-Dvao-Client"] = "test"
        hdrs.update(headers or {})
        if isinstance(body, dict | list):
            body = json.dumps(body).encode()
            hdrs.setdefault("Content-Type", "application/json")
        conn.request(verb, path, body=body, headers=hdrs)
        r = conn.getresponse()
        data = r.read()
        conn.close()
        return r.status, r.headers, data  # names are case-insensitive (RFC 9110)

    def json(self, verb, path, body=None, **kw):
        status, _, data = self.request(verb, path, body, **kw)
        return status, json.loads(data)


def start(tmp_path: Path, **config):
    volume = normalize(Volume(sphere(), spacing=(1.0, 1.0, 1.0)))
    sess = session.Session(volume, "sphere", session.SessionConfig())
    srv, _ = server.serve_in_thread(sess, server.ServerConfig(**config))
    return srv, Client(srv)


@pytest.fixture
def served(tmp_path):
    srv, client = start(tmp_path)
    yield srv, client
    srv.shutdown()
    srv.server_close()


def test_health(served):
    _, c = served
    assert c.json("GET", "/api/health") == (200, {"status": "ok"})


def test_info_and_intensity(served):
    srv, c = served
    status, info = c.json("GET", "/api/info")
    assert status == 200 and info["shape"] == [20, 20, 20] and info["ao_reduced"] is False
    assert info["data_unit"] is None  # not a CT in HU: the TF editor's x axis has no unit
    protocol.validate("Info", info)  # the schema's Info, which the front end checks it against
    status, headers, body = c.request("GET", "/api/volume/intensity")
    assert status == 200 and headers["X-Dvao-Shape"] == "20,20,20"
    assert headers["X-Dvao-Dtype"] == "float16"
    got = np.frombuffer(body, dtype="<f2").reshape(20, 20, 20)
    np.testing.assert_allclose(got, srv.session.volume.data, atol=2**-11)


def test_histogram_matches_numpy(served):
    srv, c = served
    _, h = c.json("GET", "/api/histogram")
    expected, _ = np.histogram(srv.session.volume.data, bins=h["bins"], range=(0, 1))
    assert h["counts"] == expected.tolist() and sum(h["counts"]) == 20**3


def test_static_assets_and_nothing_else(served):
    _, c = served
    status, headers, body = c.request("GET", "/")
    assert (
        status == 200 and b"viewer.js" in body and headers["Content-Type"].startswith("text/html")
    )
    assert c.request("GET", "/static/viewer.js")[0] == 200
    for path in [
        "/static/",
        "/static/../server.py",
        "/static/%2e%2e/server.py",
        "/../server.py",
        "/static/..%2fserver.py",
        "/static/protocol.schema.json",
        "/server.py",
        "/static/.",
        "/etc/passwd",
        "/static//etc/passwd",
        "/api/../static/viewer.js",
    ]:
        status, _, body = c.request("GET", path)
        assert status in (403, 404), path
        assert b"import" not in body  # never a Python source


@pytest.mark.parametrize(
    "tf, words",
    [
        ({"opacity": [[0.0, 1.5]], "color": []}, "maximum"),
        ({"opacity": [[0.5, 0.0], [0.2, 1.0]], "color": []}, "sorted"),
        ({"opacity": [], "color": []}, "opacity"),
        ({"opacity": [[0, 0]], "color": [], "evil": 1}, "evil"),
    ],
)
def test_tf_validation_errors_are_400_with_a_message(served, tf, words):
    _, c = served
    status, reply = c.json("POST", "/api/ao", {"tf": tf, "method": "lao"})
    assert status == 400 and words in reply["error"]


def test_malformed_requests(served):
    _, c = served
    assert c.request("POST", "/api/ao", b"{nope", {"Content-Type": "application/json"})[0] == 400
    status, _, _ = c.request(
        "POST", "/api/ao", {"tf": TF, "method": "lao"}, headers={"X-Dvao-Client": ""}
    )
    assert status == 403  # a cross-site form cannot send the client header
    assert c.request("GET", "/api/health", host="evil.example:80")[0] == 403  # DNS rebinding
    status, reply = c.json(
        "POST",
        "/api/ao",
        b"x" * (server.MAX_JSON + 1),
        headers={"Content-Type": "application/json"},
    )
    assert status == 413 and "limit" in reply["error"]
    assert c.request("GET", "/api/nothing")[0] == 404
    assert c.request("GET", "/api/ao/volume/999")[0] == 404


def test_upload_too_large_is_413(tmp_path):
    srv, c = start(tmp_path, max_upload=1000)
    try:
        status, reply = c.json(
            "POST", "/api/volume/upload", b"\0" * 1001, headers={"X-Dvao-Filename": "v.npy"}
        )
        assert status == 413 and "1000" in reply["error"]
    finally:
        srv.shutdown()
        srv.server_close()


def test_upload_opens_the_volume(served, tmp_path):
    srv, c = served
    path = tmp_path / "small.npy"
    np.save(path, np.arange(4 * 5 * 6, dtype=np.float32).reshape(4, 5, 6))
    status, info = c.json(
        "POST", "/api/volume/upload", path.read_bytes(), headers={"X-Dvao-Filename": "small.npy"}
    )
    assert status == 200 and info["shape"] == [4, 5, 6] and info["name"] == "small.npy"
    protocol.validate("Info", info)
    status, reply = c.json(
        "POST", "/api/volume/upload", b"garbage", headers={"X-Dvao-Filename": "bad.npy"}
    )
    assert status == 400 and reply["error"]
    assert (
        c.json("POST", "/api/volume/upload", b"x", headers={"X-Dvao-Filename": "noext"})[0] == 400
    )


def test_open_path_is_off_by_default_and_confined_to_its_root(served, tmp_path):
    _, c = served
    status, reply = c.json("POST", "/api/volume/open", {"path": "a.npy"})
    assert status == 403 and "--open-root" in reply["error"]
    root = tmp_path / "root"
    root.mkdir()
    np.save(root / "v.npy", np.ones((3, 4, 5), dtype=np.float32))
    np.save(tmp_path / "outside.npy", np.ones((3, 3, 3), dtype=np.float32))
    srv2, c2 = start(tmp_path, open_root=root)
    try:
        for path in ["../outside.npy", str(tmp_path / "outside.npy"), "../../../../etc/passwd"]:
            assert c2.json("POST", "/api/volume/open", {"path": path})[0] == 403, path
        assert c2.json("POST", "/api/volume/open", {"path": "missing.npy"})[0] == 404
        status, info = c2.json("POST", "/api/volume/open", {"path": "v.npy"})
        assert status == 200 and info["shape"] == [3, 4, 5]
        protocol.validate("Info", info)  # a constant volume, with open_path on
    finally:
        srv2.shutdown()
        srv2.server_close()


def test_random_tf_is_reproducible(served):
    _, c = served
    status, a = c.json("POST", "/api/tf/random", {"seed": 7})
    assert status == 200 and len(a["opacity"]) >= 1
    assert c.json("POST", "/api/tf/random", {"seed": 7}) == (200, a)
    assert c.json("POST", "/api/tf/random", {"seed": -1})[0] == 400


def test_initial_tf_is_a_valid_message(served):
    _, c = served
    status, tf = c.json("GET", "/api/tf/initial")
    assert status == 200 and tf["opacity"]


def test_presets_are_listed_and_served(served):
    _, c = served
    _, info = c.json("GET", "/api/info")
    assert "ct-bone" in info["presets"]
    status, tf = c.json("GET", f"/api/presets/{info['presets'][0]}")
    assert status == 200 and tf["opacity"]
    assert c.request("GET", "/api/presets/no-such-preset")[0] == 404


@pytest.mark.parametrize("fmt", ["json", "itf", "paraview"])
def test_export_then_import_round_trips(served, fmt):
    _, c = served
    status, headers, body = c.request("POST", "/api/tf/export", {"tf": TF, "format": fmt})
    assert status == 200, body
    name = headers["Content-Disposition"].split('filename="')[1].rstrip('"')
    ending = {"json": ".json", "itf": ".itf", "paraview": "-paraview.json"}[fmt]
    assert name.endswith(ending) and (fmt != "json" or not name.endswith("-paraview.json"))
    status, back = c.json("POST", "/api/tf/import", body, headers={"X-Dvao-Filename": name})
    assert status == 200
    from dvao.viewer.protocol import tf_from_message

    np.testing.assert_allclose(
        tf_from_message(back).lookup_table(), tf_from_message(TF).lookup_table(), atol=1e-6
    )


def test_import_garbage_is_400(served):
    _, c = served
    status, reply = c.json(
        "POST", "/api/tf/import", b"<not a tf", headers={"X-Dvao-Filename": "x.itf"}
    )
    assert status == 400 and reply["error"]


def events_until(c: Client, job: int, timeout: float = 60.0):
    after, seen = 0, []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        _, reply = c.json("GET", f"/api/ao/events?after={after}&timeout=5")
        after = reply["last"]
        seen += reply["events"]
        if any(e["job"] == job and e["final"] for e in seen):
            return seen
    raise AssertionError(f"job {job} did not finish: {seen}")


def _library_ao(sess, method: str, tf):
    """The AO the library computes for the session's AO grid (the reference for the server's)."""
    from dvao.infer import ambient_occlusion

    return ambient_occlusion(sess.ao_volume, tf, "lao-32" if method == "lao" else "mc").ao


def _fast_method(c: Client) -> str:
    """LAO: the viewer's fast classical mode (it must be available, never swapped for MC)."""
    _, info = c.json("GET", "/api/info")
    assert info["methods"]["mc"] == "ok" and info["methods"]["lao"] == "ok"
    return "lao"


def test_ao_job_result_equals_the_library_and_a_second_edit_cancels_the_first(served):
    srv, c = served
    fast = _fast_method(c)
    status, first = c.json("POST", "/api/ao", {"tf": TF, "method": "mc"})
    assert status == 200
    tf2 = {"opacity": [[0.0, 0.0], [0.5, 0.0], [0.7, 1.0], [1.0, 1.0]], "color": []}
    _, second = c.json("POST", "/api/ao", {"tf": tf2, "method": fast, "refine": False})
    events = events_until(c, second["job"])
    mine = [e for e in events if e["job"] == first["job"]]
    assert mine[-1]["state"] in ("cancelled", "done") and mine[-1]["final"]
    done = [e for e in events if e["job"] == second["job"] and e["state"] == "done"]
    assert len(done) == 1 and done[0]["method"] == fast and done[0]["seconds"] > 0
    status, headers, body = c.request("GET", f"/api/ao/volume/{done[0]['seq']}")
    assert status == 200 and headers["X-Dvao-Shape"] == "20,20,20"
    ao = np.frombuffer(body, dtype="<f2").reshape(20, 20, 20).astype(np.float32)
    from dvao.viewer.protocol import tf_from_message

    expected = _library_ao(srv.session, fast, tf_from_message(tf2))
    np.testing.assert_allclose(ao, expected, atol=2**-10)  # float16 transport
    assert 0.0 <= ao.min() and ao.max() <= 1.0 and ao.min() < 0.9  # it did occlude something


def test_a_new_edit_cancels_a_running_ground_truth(tmp_path):
    volume = normalize(Volume(sphere(64)))
    sess = session.Session(volume, "sphere64", session.SessionConfig(gt_rays=512))
    srv, _ = server.serve_in_thread(sess)
    c = Client(srv)
    try:
        _fast_method(c)
        # Faint everywhere: every ray runs its full length (no early stop, nothing to skip).
        faint = {"opacity": [[0.0, 0.02], [1.0, 0.02]], "color": []}
        _, first = c.json("POST", "/api/ao", {"tf": faint, "method": "mc"})
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # wait until it runs
            _, reply = c.json("GET", "/api/ao/events?after=0&timeout=1")
            if any(e["job"] == first["job"] and e["state"] == "running" for e in reply["events"]):
                break
        t0 = time.monotonic()
        c.json("POST", "/api/ao", {"tf": TF, "method": "none"})
        events = events_until(c, first["job"])
        states = [e["state"] for e in events if e["job"] == first["job"]]
        assert states[-1] == "cancelled", states
        assert time.monotonic() - t0 < 5.0  # the 512-ray 64³ ground truth takes far longer
    finally:
        srv.shutdown()
        srv.server_close()


def test_dvao_mode_answers_or_says_no_model_installed(served):
    _, c = served
    _, info = c.json("GET", "/api/info")
    _, job = c.json("POST", "/api/ao", {"tf": TF, "method": "dvao", "refine": False})
    final = events_until(c, job["job"])[-1]
    if info["methods"]["dvao"] == "ok":
        assert final["state"] == "done" and final["grid"] == [20, 20, 20]
    else:
        assert final["state"] == "unavailable" and "no model installed" in final["message"]


def test_dvao_answers_first_then_the_ground_truth_replaces_it(tmp_path):
    """With a (small, untrained) model: the DVAO stage is done, then the ground truth follows."""
    import torch

    from dvao.models.folder import save_model_dir
    from dvao.nn.config import ModelConfig
    from dvao.nn.unet import build_model

    torch.manual_seed(0)
    config = ModelConfig(size=16, filters=4, max_filters=16)
    model = save_model_dir(tmp_path / "model", build_model(config), config)
    sess = session.Session(
        normalize(Volume(sphere())), "sphere", session.SessionConfig(model=str(model), gt_rays=32)
    )
    srv, _ = server.serve_in_thread(sess)
    c = Client(srv)
    try:
        _, info = c.json("GET", "/api/info")
        assert info["methods"]["mc"] == "ok" and info["methods"]["dvao"] == "ok"
        _, job = c.json("POST", "/api/ao", {"tf": TF, "method": "dvao"})
        events = [
            e
            for e in events_until(c, job["job"])
            if e["job"] == job["job"] and e["state"] != "progress"  # progress: timing-dependent
        ]
        assert [(e["method"], e["state"], e["final"]) for e in events] == [
            ("dvao", "running", False),
            ("dvao", "done", False),
            ("mc", "running", False),
            ("mc", "done", True),
        ]
        for e in events[1], events[3]:
            status, _, body = c.request("GET", f"/api/ao/volume/{e['seq']}")
            ao = np.frombuffer(body, dtype="<f2")
            assert status == 200 and ao.size == 20**3 and 0 <= ao.min() and ao.max() <= 1
    finally:
        srv.shutdown()
        srv.server_close()


def test_ground_truth_reports_progress_from_the_real_kernel():
    """While the real Monte Carlo kernel runs, progress events arrive carrying the part done (the
    kernel's own row count) from the first run on, and after one finished run its duration."""
    from dvao.viewer import protocol

    # 512 rays on 80³: about 2 s on the development cores, so that even a machine 3× faster
    # runs long enough for several progress events (at most one per PROGRESS_EVERY = 0.25 s).
    volume = normalize(Volume(sphere(80)))
    # No preview grid: one stage, whose progress rises from 0.
    config = session.SessionConfig(gt_rays=512, preview_ao=0)
    sess = session.Session(volume, "sphere80", config)
    srv, _ = server.serve_in_thread(sess)
    c = Client(srv)
    try:
        faint = {"opacity": [[0.0, 0.02], [1.0, 0.02]], "color": []}  # full-length rays
        runs = []
        for _ in range(2):
            _, job = c.json("POST", "/api/ao", {"tf": faint, "method": "mc"})
            runs.append([e for e in events_until(c, job["job"]) if e["job"] == job["job"]])
        for events in runs:
            for e in events:
                protocol.validate("AOEvent", e)
            assert events[-1]["state"] == "done"
        first, second = runs
        took = first[-1]["seconds"]
        assert took > 0.5, took  # long enough for progress events to be due
        early = [e["fraction"] for e in first if e["state"] == "progress"]
        assert early and all(0 <= f < 1 for f in early) and early == sorted(early), first
        progress = [e for e in second if e["state"] == "progress"]
        assert progress, second
        fractions = [e["fraction"] for e in progress]
        assert all(0 <= f < 1 for f in fractions) and fractions == sorted(fractions)
        assert any(f > 0 for f in fractions), fractions
        assert all(e["estimate"] == pytest.approx(took, abs=1e-3) for e in progress)
        assert second[0]["state"] == "running" and second[0]["estimate"] == pytest.approx(
            took, abs=1e-3
        )
        seconds = [e["seconds"] for e in progress]
        assert seconds == sorted(seconds) and seconds[-1] <= second[-1]["seconds"]
    finally:
        srv.shutdown()
        srv.server_close()
