"""The viewer in headless Chromium (software WebGL2): TF edits, AO modes, and the image against
``dvao render`` for the same volume, TF, AO and camera.

Needs node, ``/usr/bin/chromium`` and ``playwright-core`` (``npm ci`` in the front-end folder);
skipped otherwise. Screenshots and the compared images go to ``test-artifacts/viewer/``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dvao.viewer import server, session

REPO = Path(__file__).resolve().parents[2]
FRONTEND = REPO / "src" / "dvao" / "viewer" / "frontend"
ARTIFACTS = REPO / "test-artifacts" / "viewer"
CHROMIUM = os.environ.get("DVAO_CHROMIUM", "/usr/bin/chromium")
COMPARE_TF = {
    "name": "compare",
    "opacity": [[0.0, 0.0], [0.45, 0.0], [0.65, 0.35], [0.85, 0.8], [1.0, 0.9]],
    "color": [[0.0, 0.9, 0.5, 0.3], [0.6, 0.95, 0.8, 0.6], [1.0, 1.0, 1.0, 1.0]],
}
MEAN_TOL = 2 / 255
P99_TOL = 10 / 255


def _missing() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed"
    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} is missing (apt-get install chromium)"
    if not (FRONTEND / "node_modules" / "playwright-core").is_dir():
        return "playwright-core is missing (npm ci in src/dvao/viewer/frontend)"
    return None


def write_png(path: Path, rgb: np.ndarray) -> None:
    from dvao.render.image import save_png

    save_png(rgb, path)


def _run_page_script(script: str, config, name: str, timeout: int):
    """Serve the built-in sample with ``config``, run ``frontend/SCRIPT URL ARTIFACTS`` in node;
    its log and JSON answer go to ``ARTIFACTS/NAME-log.txt`` and ``NAME.json``. Returns the
    answer and the server's AO events."""
    sess = session.Session.open(None, config)
    srv, _ = server.serve_in_thread(sess, server.ServerConfig(session=config))
    try:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        run = subprocess.run(
            ["node", script, srv.url, str(ARTIFACTS)],
            cwd=FRONTEND,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        (ARTIFACTS / f"{name}-log.txt").write_text(run.stderr)
        assert run.returncode == 0, run.stderr[-3000:]
        out = json.loads(run.stdout.strip().splitlines()[-1])
        (ARTIFACTS / f"{name}.json").write_text(json.dumps(out, indent=2))
        return out, sess.jobs.events(0)[0]
    finally:
        srv.shutdown()
        srv.server_close()


@pytest.mark.e2e
def test_viewer_end_to_end_in_headless_chromium():
    why = _missing()
    if why:
        pytest.skip(why)
    # AO on a reduced 48³ grid with a 64-ray ground truth keeps the run near a minute on two cores.
    config = session.SessionConfig(max_ao=48, gt_rays=64, start_mode="none")
    sess = session.Session.open(None, config)
    assert sess.info()["methods"]["mc"] == "ok" and sess.info()["methods"]["lao"] == "ok"
    fast = "lao"
    # Opened as with `--tf`: the fixed ramp this test's thresholds were set with (the first TF
    # chosen from the volume, checked in test_viewer_first_tf.py, shows the sample sparser).
    srv, _ = server.serve_in_thread(
        sess, server.ServerConfig(session=config), initial_tf=session.default_tf()
    )
    try:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        run = subprocess.run(
            ["node", "e2e.mjs", srv.url, str(ARTIFACTS), json.dumps(COMPARE_TF)],
            cwd=FRONTEND,
            capture_output=True,
            text=True,
            timeout=300,
            env={**os.environ, "DVAO_E2E_FAST": fast},
        )
        (ARTIFACTS / "e2e-log.txt").write_text(run.stderr)
        assert run.returncode == 0, run.stderr[-3000:]
        out = json.loads(run.stdout.strip().splitlines()[-1])
        (ARTIFACTS / "e2e.json").write_text(json.dumps(out, indent=2))
        assert out["errors"] == [], out["errors"]
        steps = out["steps"]

        # First use: no open-path row without --open-root (its
        # `hidden` used to lose against `.row {display: flex}`), data values rounded, and the
        # export menu in its own labelled row instead of the Import row.
        first = steps["first_use"]
        assert first["open_row_display"] == "none", first
        assert not re.search(r"\d\.\d{6,}", first["volume_info"]), first["volume_info"]
        assert not first["export_row_has_import"] and "Export as" in first["export_label"]

        # The TF editor's axes: x in the sample's data units (0 … 255; no unit known, so
        # "data"), at 1-2-5 steps with rounded labels, y opacity 0 … 1; both drawn.
        axes = steps["tf_axes"]
        low, high = axes["normalization"]["low"], axes["normalization"]["high"]
        assert (low, high) == (0.0, 255.0) and axes["data_unit"] is None, axes
        assert axes["xTitle"] == "data" and axes["yTitle"] == "opacity"
        values = [t["value"] for t in axes["x"]]
        assert len(values) >= 4 and values[-1] > 1, values  # data values, not 0 … 1
        step = values[1] - values[0]
        assert step in (10, 20, 50, 100), values
        assert values == [values[0] + k * step for k in range(len(values))], values
        for t in axes["x"]:
            assert re.fullmatch(r"-?\d+(\.\d{1,3})?", t["label"]), t
            assert float(t["label"]) == t["value"] and low <= t["value"] <= high, t
            assert t["at"] == pytest.approx((t["value"] - low) / (high - low)), t
        assert [t["label"] for t in axes["y"]][0] == "0.0" and axes["y"][-1]["label"] == "1.0"
        assert axes["x_label_ink"] > 50 and axes["y_label_ink"] > 50, axes

        # A click in the editor added a point and changed the picture.
        assert steps["tf_edit"]["points_after"] == steps["tf_edit"]["points_before"] + 1
        assert steps["tf_edit"]["canvas_change"] > 0.5
        # The AO arrived, darkened the picture, and was recomputed after the next edit.
        assert steps["lao"]["method"] == fast and steps["lao"]["canvas_change"] > 0.5
        assert steps["lao_after_edit"]["job"] > steps["lao"]["job"]
        assert steps["lao_after_edit"]["canvas_change"] > 0.05
        assert steps["delete"]["after"] == steps["delete"]["before"] - 1
        assert (
            steps["ground_truth"]["method"] == "mc"
            and "ground truth" in steps["ground_truth"]["status"]
        )
        assert steps["views"]["ao_only_change"] > 0.5 and steps["views"]["clip_change"] > 0.5
        assert "DVAO" in steps["dvao"]["status"]
        # With the server gone, the page says that, not "Failed to fetch".
        assert "server has stopped" in steps["server_gone"]["error"], steps["server_gone"]

        # The browser's image against dvao.render with the same AO (the server's result).
        from dvao.render import Camera, RenderSettings, render
        from dvao.viewer.protocol import tf_from_message

        cmp = out["compare"]
        tf = tf_from_message(COMPARE_TF)
        results = {}
        for name, view in (("compare", cmp), ("compare2", out["compare2"])):
            assert view["seq"] == cmp["seq"]  # the same AO in both views
            ao = sess.jobs.result(view["seq"])
            assert ao is not None and ao.shape == (48, 48, 48)
            ao16 = ao.astype(np.float16).astype(np.float32)  # what the browser received
            cam, s = view["camera"], view["settings"]
            assert cam["pan"] == [0, 0] and not s["jitter"] and not s["clip"]["enabled"]
            camera = Camera(
                azimuth=cam["azimuth"],
                elevation=cam["elevation"],
                zoom=cam["zoom"],
                fov=cam["fov"],
                projection=cam["projection"],
            )
            settings = RenderSettings(
                width=256,
                height=256,
                step=s["step"],
                shading=s["shading"],
                ao_strength=s["aoStrength"],
            )
            reference = render(
                sess.display, sess.volume.spacing, tf, ao=ao16, camera=camera, settings=settings
            )
            raw = (ARTIFACTS / f"{name}-browser.rgba").read_bytes()
            browser = np.frombuffer(raw, dtype=np.uint8).reshape(256, 256, 4)[..., :3]
            diff = np.abs(browser.astype(np.float32) / 255 - np.round(reference * 255) / 255)
            write_png(ARTIFACTS / f"{name}-python.png", reference)
            write_png(ARTIFACTS / f"{name}-diff-x10.png", np.clip(diff * 10, 0, 1))
            results[name] = {
                "mean_abs": float(diff.mean()),
                "p99": float(np.quantile(diff, 0.99)),
                "max": float(diff.max()),
                "reference_mean": float(reference.mean()),
            }
        (ARTIFACTS / "compare.json").write_text(json.dumps(results, indent=2))
        for stats in results.values():
            assert stats["mean_abs"] < MEAN_TOL and stats["p99"] < P99_TOL, results
            assert stats["reference_mean"] > 0.02  # the view actually shows the volume
    finally:
        srv.shutdown()
        srv.server_close()


@pytest.mark.e2e
def test_viewer_first_use_in_headless_chromium():
    """First use in the browser (``frontend/e2e_first_use.mjs``): the editor under a drag, the
    modes explained, AO progress."""
    why = _missing()
    if why:
        pytest.skip(why)
    # A 64³ AO grid and the 512-ray ground truth: seconds per run, so progress events arrive.
    config = session.SessionConfig(max_ao=64, gt_rays=512, start_mode="none")
    out, _ = _run_page_script("e2e_first_use.mjs", config, "first-use", timeout=400)
    assert out["errors"] == [], out["errors"]
    steps = out["steps"]

    # Each mode is explained; "replace by ground truth" is explained and only enabled
    # where it means something; the image names the AO on screen and its age.
    initial = steps["initial"]
    assert "No ambient occlusion" in initial["help"] and initial["refine_disabled"]
    assert initial["age"] == "AO: off"
    assert "brightest 10%" in initial["first_tf"]  # The page says how the TF was chosen
    mc = steps["mc_panel"]
    assert "Monte Carlo" in mc["help"] and "512 rays" in mc["help"] and mc["refine_disabled"]
    assert "nothing to replace" in mc["refine_help"]
    lao = steps["lao_panel"]
    assert "Hernell" in lao["help"] and not lao["refine_disabled"]
    assert "replaces it" in lao["refine_help"] and "compare LAO and DVAO" in lao["refine_help"]
    assert "benchmark" in steps["auto_panel"]["help"] and not steps["auto_panel"]["refine_disabled"]
    assert "DVAO" in steps["dvao_panel"]["help"] and not steps["dvao_panel"]["refine_disabled"]
    assert steps["none_panel"]["refine_disabled"]
    for name, step in steps.items():  # every explanation fits its fixed-height box
        if name.endswith("_panel") or name == "initial":
            assert step["clipped"] == [], (name, step)
    age = steps["mc"]
    assert re.fullmatch(r"AO: ground truth · [\d.]+ s old", age["age_after_done"]), age
    later = float(re.search(r"([\d.]+) s old", age["age_later"]).group(1))
    assert later >= 1.0, age  # the age counts up on the image (updated once a second)
    ages = steps["after_drag"]["seen"]["age"]
    assert any(a.startswith("AO: LAO") and "ground truth follows" in a for a in ages), ages
    assert any("for an earlier TF, updating…" in a for a in ages), ages
    assert steps["after_drag"]["panel"]["age"].startswith("AO: ground truth")

    # AO progress (the second ground-truth run knows its part done and the last run's
    # time), frame time on the image, and a note when a frame takes seconds.
    events = age["events"]
    progress = [e for e in events if e["state"] == "progress"]
    assert any(e["fraction"] is not None and 0 < e["fraction"] < 1 for e in progress), events
    statuses = steps["after_drag"]["seen"]["status"]
    assert any(
        re.search(r"computing ground truth AO… \d+ % [\d.]+ s \(last run", s) for s in statuses
    )
    assert re.search(r"256×256 · [\d.]+ (ms|s) per frame", steps["after_drag"]["panel"]["frame"])
    big = steps["big"]
    assert re.search(r"768×768 · [\d.]+ (ms|s) per frame", big["frame"]), big
    if big["frame_ms"] >= 1000:
        assert not big["note_hidden"] and "A frame takes" in big["note"], big
        if "SwiftShader" in big["renderer"]:
            assert "renders WebGL in software (SwiftShader)" in big["note"], big
    else:
        assert big["note_hidden"], big
    assert steps["small"]["note_hidden"] == (steps["small"]["frame_ms"] < 1000)

    # The editor stays put while a point is dragged, status lines change and an error
    # appears; the point follows the mouse, and a 1-px sideways move leaves its opacity.
    drag = steps["drag"]
    samples = drag["samples"]
    assert any(s["error"] for s in samples), "the mid-drag error never showed"
    assert len({s["status"] for s in samples}) > 1, "the status did not change during the drag"
    shift = max(
        max(abs(s["left"] - samples[0]["left"]), abs(s["top"] - samples[0]["top"])) for s in samples
    )
    assert shift == 0, samples
    assert not any(s["clipped"] for s in samples), [s["status"] for s in samples if s["clipped"]]
    px = 1.0 / drag["plot_height_px"]
    for s in samples:
        assert abs(s["point"][1] - s["a"]) <= 1.5 * px, s
    assert abs(drag["sideways"][1] - drag["before"][1]) <= 1.5 * px, drag


@pytest.mark.e2e
def test_a_reload_shows_no_earlier_pages_ao_in_headless_chromium():
    """After a reload the page (started with AO off, ``--ao-mode none``) shows
    none of the AO of the jobs before it, also of one that finishes after the reload
    (``frontend/e2e_reload.mjs``)."""
    why = _missing()
    if why:
        pytest.skip(why)
    # A 48³ AO grid whose 128-ray ground truth takes a few seconds: it finishes after the reload.
    config = session.SessionConfig(max_ao=48, gt_rays=128, start_mode="none")
    out, events = _run_page_script("e2e_reload.mjs", config, "reload", timeout=300)
    assert out["errors"] == [], (out["errors"], out.get("diagnosis"), events[-12:])
    assert out["steps"]["before"]["shown"]["method"] == "lao"
    after = out["steps"]["after"]
    assert after["mode"] == "none" and after["shown"] is None and after["uploads"] == 0, after
    assert "gone" not in after["error"] and "computing" not in after["status"], after
    # The earlier page's ground truth, started just before the reload, did finish (on a CPU after
    # the reload: the case being tested).
    mc_job = out["steps"]["mc_job"]
    assert any(e["job"] == mc_job and e["method"] == "mc" and e["state"] == "done" for e in events)


@pytest.mark.e2e
def test_the_page_starts_with_ao_on_in_headless_chromium():
    """In the default start mode (auto) the first TF's AO is computed and shown
    without a click, and the menu and the image say which (``frontend/e2e_start.mjs``)."""
    why = _missing()
    if why:
        pytest.skip(why)
    config = session.SessionConfig(max_ao=48, preview_ao=0, gt_rays=64)
    assert config.start_mode == "auto"
    out, events = _run_page_script("e2e_start.mjs", config, "start", timeout=300)
    assert out["errors"] == [], out["errors"]
    assert out["steps"]["loaded"]["mode"] == "auto"
    shown = out["steps"]["shown"]
    assert shown["mode"] == "auto" and "benchmark" in shown["help"], shown
    assert shown["uploads"] >= 1 and shown["shown"] is not None, shown
    assert shown["age"].startswith("AO: ") and shown["age"] != "AO: off", shown
    assert any(e["state"] == "done" and e["method"] != "none" for e in events), events
    # "on screen" is the time until the first frame with the AO finished, after its
    # upload (by at least part of a frame), and the status line says that time.
    seen = out["steps"]["on_screen"]
    last = seen["last"]
    assert last["onScreenMs"] >= last["latencyMs"] + 0.3 * seen["frameMs"], seen
    said = re.findall(r"on screen ([\d.]+) s after the edit", seen["status"])
    assert f"{last['onScreenMs'] / 1000:.2f}" in said, seen
    # A failed upload shows its error and puts the open volume's note back.
    failed = out["steps"]["failed_upload"]
    assert "voxels" in failed["before"] and failed["after"] == failed["before"], failed
    assert failed["error"], failed
    # A newer error is not hidden by an older one's timer, and a click dismisses it.
    second = out["steps"]["second_error"]
    assert not second["hidden"] and "second.nrrd" in second["text"], second
    assert out["steps"]["dismissed"]["hidden"], out["steps"]


@pytest.mark.e2e
def test_viewer_tools_that_slicer_and_volview_users_expect(tmp_path):
    """Preset lists, the panel's layout and notes, window/level, screenshots and saved views,
    points by value, shortcuts and AO settings, in the browser
    (``frontend/e2e_tools.mjs``); the screenshots are checked by their pixels."""
    why = _missing()
    if why:
        pytest.skip(why)
    from tests.viewer.test_viewer_settings import PRESETS, ct_like

    from dvao.render.image import read_png

    presets = tmp_path / "presets.json"
    presets.write_text(json.dumps(PRESETS))  # Cool (colours only), Ramp, Bone, Ramp again
    config = session.SessionConfig(max_ao=48, preview_ao=0, gt_rays=64, start_mode="none")
    sess = session.Session(ct_like(64, spacing=(1.0, 1.0, 1.0)), "ball.nrrd", config)
    srv, _ = server.serve_in_thread(sess, server.ServerConfig(session=config))
    try:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        run = subprocess.run(
            ["node", "e2e_tools.mjs", srv.url, str(ARTIFACTS), str(presets)],
            cwd=FRONTEND,
            capture_output=True,
            text=True,
            timeout=400,
        )
        (ARTIFACTS / "tools-log.txt").write_text(run.stderr)
        assert run.returncode == 0, run.stderr[-3000:]
        out = json.loads(run.stdout.strip().splitlines()[-1])
        (ARTIFACTS / "tools.json").write_text(
            json.dumps(
                {**out, "steps": {k: v for k, v in out["steps"].items() if k != "canvas_pixels"}},
                indent=2,
            )
        )
    finally:
        srv.shutdown()
        srv.server_close()
    assert out["errors"] == [], out["errors"]
    steps = out["steps"]

    # Each tab of the panel fits 1200 × 860; no note or label is cut off.
    for tab, lay in steps["layout"].items():
        assert lay["scroll"] <= lay["client"] and lay["bottom"] <= lay["height"], (tab, lay)
        assert lay["clipped"] == [], (tab, lay)

    # The picker accepts Slicer's .xml; a preset list offers its presets by name.
    assert ".xml" in steps["accept"].split(",")
    assert steps["choices"]["label"] == "presets.json holds 3 presets:"
    assert steps["choices"]["options"][1:] == [
        ["Cool", "Cool (colours only)"],
        ["Ramp", "Ramp"],
        ["Bone", "Bone"],
    ]
    from dvao.viewer.protocol import tf_from_message

    bone = tf_from_message(steps["bone"])  # in HU on the min-max window −1000 … 1000
    assert float(bone.opacity(0.6)) == pytest.approx(0.0, abs=1e-6)  # 200 HU
    assert float(bone.opacity(1.0)) == pytest.approx(0.8, abs=1e-6)
    cool = steps["cool"]  # the colour map alone: Bone's opacity, Cool's colours
    assert cool["opacity"] == steps["bone"]["opacity"]
    assert cool["color"] == [[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 0.0, 0.0]]

    # The second point, typed in HU and opacity, and coloured red at its place.
    sel = steps["selected"]
    assert sel["label"] == f"Point 2 of {len(cool['opacity'])}" and sel["unit"] == "HU", sel
    assert float(sel["x"]) == pytest.approx(-1000 + 2000 * cool["opacity"][1][0], abs=0.01)
    x, a = steps["typed"]["opacity"][1]
    assert (-1000 + 2000 * x, a) == (pytest.approx(300, abs=1e-6), pytest.approx(0.3))
    at_x = [p for p in steps["coloured"]["color"] if abs(p[0] - x) < 1e-9]
    assert at_x == [[x, 1.0, 0.0, 0.0]], steps["coloured"]["color"]
    assert steps["undo1"] == steps["typed"]  # undo: the colour goes
    assert steps["undo3"] == steps["before_edits"]  # two more: opacity, then position
    assert (
        steps["redo1"]["opacity"][1][0] == pytest.approx(x)
        and steps["redo1"]["opacity"][1][1] != 0.3
    )
    assert steps["redo3"] == steps["coloured"]

    # R resets the camera, A turns AO off and on again, the strength has its number.
    assert steps["reset"]["azimuth"] == 30 and steps["reset"]["zoom"] == 1.2
    key = steps["ao_key"]
    assert key["before"] == "none" and key["off"] == "auto" and key["on"] == "none", key
    assert steps["strength"]["fromNumber"] == {"s": 0.4, "range": "0.4"}
    assert steps["strength"]["fromRange"] == {"s": 0.7, "number": "0.7"}

    # CT presets for HU data; "CT bone" (W 1000, L 400) is −100 … 900 HU, the TF keeps
    # its HU values (200 → 600 HU), the axis shows the window, and the picture hardly changes.
    assert {"CT bone", "CT lung", "CT brain"} <= set(steps["window_presets"])
    w = steps["window"]
    assert w["after"]["window"] == [-100, 900] and w["after"]["norm"]["low"] == -100
    assert (w["fields"]["level"], w["fields"]["width"]) == ("400", "1000")
    before, after = tf_from_message(w["before"]["tf"]), tf_from_message(w["after"]["tf"])
    for hu in (-100, 100, 200, 300, 400, 500, 600, 800, 900):
        assert float(after.opacity((hu + 100) / 1000)) == pytest.approx(
            float(before.opacity((hu + 1000) / 2000)), abs=2e-3
        ), hu
    labels = [float(t.replace("−", "-")) for t in w["axis"]]
    assert min(labels) >= -100 and max(labels) <= 900 and len(labels) >= 3, w["axis"]
    assert w["mean_pixel"] > 0.02 and w["mean_pixel_diff"] < 0.1 * w["mean_pixel"], w
    assert "width > 0" in steps["bad_window"]["error"] and steps["bad_window"]["window"] == [
        -100,
        900,
    ]

    # The AO grid and rays from the page; the ground truth then runs on that grid.
    assert 32 in steps["grid_options"] and max(steps["grid_options"]) <= 64
    info = steps["settings"]["info"]
    assert info["ao_grid"] == 32 and max(info["ao_shape"]) == 32 and info["gt_rays"] == 64
    assert "32×32×32" in steps["settings"]["note"]
    assert any(
        e["grid"] == [32, 32, 32] and e["method"] == "mc" for e in steps["settings"]["events"]
    )

    # The PNG at the canvas size is the canvas's picture; at twice the size it is the
    # same view, finer; the canvas is back at its size.
    canvas = np.array(steps["canvas_pixels"], np.float64).reshape(160, 160, 4)[..., :3] / 255
    small = read_png(steps["shot_160"]["path"])[..., :3].astype(np.float64)  # 0 … 1
    large = read_png(steps["shot_320"]["path"])[..., :3].astype(np.float64)
    assert small.shape == (160, 160, 3) and large.shape == (320, 320, 3)
    assert steps["shot_160"]["name"] == "ball-160.png"
    assert canvas.mean() > 0.005, canvas.mean()  # the bone ball, darkened by its AO
    assert np.abs(small - canvas).max() <= 1 / 255
    halved = large.reshape(160, 2, 160, 2, 3).mean(axis=(1, 3))
    assert np.abs(halved - small).mean() < 0.25 * small.mean(), np.abs(halved - small).mean()
    assert steps["canvas_after_shots"] == [160, 160]

    # A reload shows the TF and the camera that were there.
    reload = steps["reload"]
    assert (
        reload["after"]["tf"] == reload["before"]["tf"] and reload["before"]["tf"]["name"] == "kept"
    )
    assert reload["after"]["camera"] == reload["before"]["camera"]
    assert reload["before"]["camera"]["azimuth"] == 123
