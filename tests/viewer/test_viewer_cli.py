"""``dvao view`` as a user runs it: prints its address, serves, stops cleanly on Ctrl-C; bad input
is one line and exit status 2. Also the AO and display grids of a session."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from dvao.viewer import session
from dvao.volume.volume import Volume, normalize


def dvao(*args: str, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "dvao.cli.main", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_view_prints_its_address_serves_and_stops_on_ctrl_c(tmp_path):
    path = tmp_path / "v.npy"
    np.save(path, np.random.default_rng(0).random((6, 7, 8), dtype=np.float32))
    proc = dvao("view", str(path), "--no-browser", "--port", "0")
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line and "v.npy" in line, line + proc.stderr.read()
        url = line.split(" at ")[1].split()[0]
        assert json.load(urllib.request.urlopen(url + "api/health", timeout=10)) == {"status": "ok"}
        info = json.load(urllib.request.urlopen(url + "api/info", timeout=10))
        assert info["shape"] == [6, 7, 8]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        err = proc.stderr.read()
        assert "stopped" in err and "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize(
    "args, words",
    [
        (["no-such-volume.nii.gz"], "no such"),
        (["--port", "70000"], "port"),
        (["--open-root", "/no/such/folder"], "not a folder"),
    ],
)
def test_bad_input_is_one_line_and_status_2(args, words):
    proc = dvao("view", "--no-browser", *args)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert err.count("\n") == 1 and err.startswith("dvao: error:") and words in err


def test_non_loopback_host_warns(tmp_path):
    # SIGINT right after the address line, with SIGINT ignored by the parent: the handler must
    # already be in place when the address is printed.
    proc = dvao(
        "view",
        "--no-browser",
        "--host",
        "0.0.0.0",
        "--port",
        "0",
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line and "?token=" in line  # an address a browser opens
        assert "listening on every address" in line
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
        assert "warning" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()


def test_fit_shape_keeps_aspect_and_never_grows():
    assert session.fit_shape((46, 512, 512), 128) == (12, 128, 128)
    assert session.fit_shape((64, 64, 64), 128) == (64, 64, 64)
    assert session.fit_shape((3, 300, 600), 128) == (2, 64, 128)


def test_reduced_ao_grid_keeps_the_box_unit_and_diagonal():
    data = np.random.default_rng(1).random((20, 40, 60), dtype=np.float32)
    vol = normalize(Volume(data, spacing=(2.5, 1.0, 1.0)))
    s = session.Session(vol, "aniso", session.SessionConfig(max_ao=30))
    try:
        assert s.ao_volume.shape == (20, 20, 30) and s.reduced  # 2 mm AO voxels: z kept
        np.testing.assert_allclose(s.ao_volume.extent_mm, vol.extent_mm)  # same box
        assert s.unit == 1.0
        assert math.isclose(s.diagonal, math.sqrt(50**2 + 40**2 + 60**2))
        assert s.info()["ao_reduced"] is True and s.display.shape == (20, 40, 60)
    finally:
        s.close()


def test_data_space_tf_is_re_expressed_on_the_volume_normalisation():
    from dvao.tf.transfer_function import TransferFunction

    vol = normalize(Volume(np.linspace(0, 200, 64, dtype=np.float32).reshape(4, 4, 4)))
    s = session.Session(vol, "ramp")
    try:
        # A TF made for data values 0…400: its x = 0.5 (data 200) is this volume's x = 1.
        tf = TransferFunction(np.array([[0.0, 0.0], [0.5, 1.0], [1.0, 1.0]]), data_range=(0, 400))
        out = s.normalized_tf(tf)
        np.testing.assert_allclose(out.opacity(np.array([0.0, 0.5, 1.0])), [0.0, 0.5, 1.0])
    finally:
        s.close()


def test_sample_exists():
    assert Path(session.SAMPLE).is_file()


def test_ctrl_c_stops_the_viewer_even_when_started_with_sigint_ignored(tmp_path):
    """A parent that ignores SIGINT (process pools, some job runners) passes that on to its
    children; Python then installs no KeyboardInterrupt handler, so ``dvao view`` must."""
    np.save(tmp_path / "v.npy", np.random.default_rng(0).random((6, 7, 8), dtype=np.float32))
    proc = dvao(
        "view",
        str(tmp_path / "v.npy"),
        "--no-browser",
        "--port",
        "0",
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        assert "http://127.0.0.1:" in proc.stdout.readline()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert "stopped" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
