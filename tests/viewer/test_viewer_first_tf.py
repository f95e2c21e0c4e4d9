"""A volume opened without a TF shows structure in its first frame.

The first TF is the server's (``GET /api/tf/initial``, chosen by :func:`dvao.tf.first.first_tf`).
The first frame is measured with ``dvao.render`` — the renderer the browser's ray caster is checked
against in ``test_viewer_e2e.py`` (mean difference < 2/255) — at the page's default camera and
settings (azimuth 30°, elevation 20°, zoom 1.2, 30° perspective, step 0.5, no AO): the mean
accumulated opacity over the volume's screen footprint (the pixels whose ray meets the box, found by
rendering the box with an opaque TF) must lie in [0.05, 0.9].
"""

from __future__ import annotations

import http.client
import json
from pathlib import Path

import numpy as np
import pytest

from dvao.tf.first import bright_threshold, first_tf, looks_like_hu
from dvao.tf.transfer_function import TransferFunction
from dvao.viewer import server, session
from dvao.viewer.protocol import tf_from_message
from dvao.volume.volume import Volume, normalize

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
CTS = {
    "totalsegmentator": DATA / "totalsegmentator-example" / "example_ct.nii.gz",
    "bonelab-leg": DATA / "bonelab-leg-ct",
}
SIZE = 128


def get_json(srv: server.ViewerServer, path: str):
    host, port = srv.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=60)
    conn.request("GET", path, headers={"Host": f"127.0.0.1:{port}"})
    r = conn.getresponse()
    body = r.read()
    conn.close()
    assert r.status == 200, body
    return json.loads(body)


def served_first_tf(sess: session.Session) -> tuple[TransferFunction, dict]:
    """The TF and info a browser gets when it opens ``sess`` with no ``--tf``."""
    srv, _ = server.serve_in_thread(sess, server.ServerConfig())
    try:
        return tf_from_message(get_json(srv, "/api/tf/initial")), get_json(srv, "/api/info")
    finally:
        srv.shutdown()
        srv.server_close()


def footprint_alpha(sess: session.Session, tf: TransferFunction) -> float:
    """Mean opacity of the first frame over the pixels where the volume's box is seen."""
    from dvao.render import Camera, RenderSettings, render

    camera = Camera(azimuth=30, elevation=20, zoom=1.2, fov=30, projection="perspective")
    settings = RenderSettings(width=SIZE, height=SIZE, step=0.5)
    solid = TransferFunction(np.array([[0.0, 1.0], [1.0, 1.0]]), np.array([[0.0, 1, 1, 1]]))
    spacing = sess.volume.spacing
    _, box = render(
        sess.display, spacing, solid, camera=camera, settings=settings, return_alpha=True
    )
    _, alpha = render(
        sess.display, spacing, tf, camera=camera, settings=settings, return_alpha=True
    )
    inside = box > 0.5
    assert inside.mean() > 0.05  # the box is in view
    return float(alpha[inside].mean())


@pytest.mark.parametrize("name", sorted(CTS))
def test_real_ct_opens_showing_structure(name):
    path = CTS[name]
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared/data is a development-only folder)")
    sess = session.Session.open(path)
    try:
        tf, info = served_first_tf(sess)
        assert tf.name == "ct-bone", tf.name  # both are CT in HU
        assert "Hounsfield" in info["first_tf"]
        assert info["data_unit"] == "HU"  # the TF editor's x axis is labelled in HU
        alpha = footprint_alpha(sess, tf)
        # The fixed ramp the viewer used to open with showed almost nothing here.
        before = footprint_alpha(sess, session.default_tf())
        assert before < 0.05
        assert 0.05 <= alpha <= 0.9, alpha
    finally:
        sess.close()


def test_hu_range_picks_ct_bone_and_a_volume_without_bone_falls_back():
    rng = np.random.default_rng(0)
    # Soft tissue (~40 HU) in air, with a bone block of 1000 HU: looks like HU, has bone.
    hu = np.full((24, 24, 24), -1000.0, np.float32)
    hu[4:20, 4:20, 4:20] = 40 + 10 * rng.standard_normal((16, 16, 16))
    hu[8:14, 8:14, 8:14] = 1000
    hu[0, 0, 0] = 2000
    v = normalize(Volume(hu))
    assert looks_like_hu(v)
    tf = first_tf(v)
    assert tf.name == "ct-bone" and tf.meta["first"] == "ct-bone"
    sess = session.Session(v, "hu")
    assert sess.info()["data_unit"] == "HU"  # the TF editor labels its x axis in HU
    sess.close()
    # No bone at all: ct-bone would show nothing, so the histogram rule takes over.
    hu[8:14, 8:14, 8:14] = 40
    hu[0, 0, 0] = 1100  # one voxel keeps the range HU-like
    tf = first_tf(normalize(Volume(hu)))
    assert tf.meta["first"] == "histogram"
    # An 8-bit volume is not HU.
    assert not looks_like_hu(normalize(Volume(rng.integers(0, 256, (8, 8, 8)).astype(np.float32))))


def test_histogram_rule_covers_the_brightest_tenth_of_the_foreground():
    rng = np.random.default_rng(1)
    x = np.zeros(100_000, np.float32)  # half background at 0
    x[50_000:] = rng.uniform(0.2, 0.8, 50_000)
    t = bright_threshold(x)
    above = np.count_nonzero(x[50_000:] >= t) / 50_000
    assert 0.09 <= above <= 0.11, (t, above)
    assert abs(t - (0.2 + 0.9 * 0.6)) < 0.01
    # Bright voxels clipped at the top: the ramp still starts below 1.
    assert bright_threshold(np.ones(1000, np.float32)) <= 0.95


def test_server_serves_the_first_tf_and_says_why():
    rng = np.random.default_rng(2)
    data = rng.uniform(0, 1, (16, 16, 16)).astype(np.float32)
    sess = session.Session(normalize(Volume(data)), "noise")
    tf, info = served_first_tf(sess)
    sess.close()
    assert tf.opacity_points[1][0] == pytest.approx(bright_threshold(sess.volume.data), abs=1e-6)
    assert "brightest 10%" in info["first_tf"]
    assert info["data_unit"] is None  # 0 … 1 noise: no known unit
