"""Over the HTTP API: the intensity window and the AO settings changed from the page (``POST /api/settings``), and files holding many presets (``POST /api/tf/import``
answers their names to pick from; a colour map alone answers its colours)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tests.viewer.test_viewer_server import Client

from dvao.viewer import protocol, server, session
from dvao.volume.volume import Volume

TF_FILES = Path(__file__).resolve().parents[3] / "shared" / "tf-files"


def ct_like(n: int = 24, spacing=(2.0, 1.0, 1.0)) -> Volume:
    """A ball of bone (+1000 HU) in water (0) in air (−1000): HU data, as read (not normalised)."""
    z, y, x = (np.mgrid[:n, :n, :n] - (n - 1) / 2) / n
    r = np.sqrt(x * x + y * y + z * z)
    data = np.where(r < 0.2, 1000.0, np.where(r < 0.4, 0.0, -1000.0)).astype(np.float32)
    return Volume(data, spacing=spacing)


@pytest.fixture
def served():
    sess = session.Session(ct_like(), "ct", session.SessionConfig(max_ao=64, preview_ao=0))
    srv, _ = server.serve_in_thread(sess, server.ServerConfig())
    yield srv, Client(srv)
    srv.shutdown()
    srv.server_close()


def test_info_says_the_settings_and_the_data_range(served):
    _, c = served
    status, info = c.json("GET", "/api/info")
    assert status == 200
    protocol.validate("Info", info)
    assert info["value_range"] == [-1000.0, 1000.0] and info["window"] is None
    assert info["can_window"] and info["ao_grid"] == 64 and info["gt_rays"] == 512
    assert info["lao"] in info["lao_presets"]
    assert info["normalization"] == {"rule": "minmax", "low": -1000.0, "high": 1000.0}


def test_a_window_keeps_the_tf_at_its_data_values(served):
    srv, c = served
    # An opacity step at 0 HU (x = 0.5 of the min-max window −1000 … 1000).
    tf = {"name": "step", "opacity": [[0.0, 0.0], [0.5, 0.0], [0.75, 1.0], [1.0, 1.0]], "color": []}
    status, info = c.json("POST", "/api/settings", {"window": [-200, 1800], "tf": tf})
    assert status == 200, info
    assert info["window"] == [-200, 1800] and info["normalization"]["rule"] == "window"
    assert (info["normalization"]["low"], info["normalization"]["high"]) == (-200, 1800)
    # The intensity texture is the data on the new window: water (0 HU) at 0.1, bone at 0.6.
    vol = srv.session.volume.data
    assert {round(float(v), 4) for v in np.unique(vol)} == {0.0, 0.1, 0.6}
    # The page's next TF is the same function of HU: 0 HU → x 0.1, 500 HU → x 0.35.
    status, back = c.json("GET", "/api/tf/initial")
    assert status == 200
    t = protocol.tf_from_message(back)
    for hu, opacity in [(0, 0.0), (250, 0.5), (500, 1.0), (1500, 1.0)]:
        assert float(t.opacity((hu + 200) / 2000)) == pytest.approx(opacity, abs=1e-6), hu
    # Back to the data's min-max.
    status, info = c.json("POST", "/api/settings", {"window": None})
    assert info["window"] is None and info["normalization"]["low"] == -1000.0


def test_ao_settings_change_the_grid_the_rays_and_the_lao_preset(served):
    srv, c = served
    status, info = c.json("POST", "/api/settings", {"ao_grid": 12, "gt_rays": 64})
    assert status == 200, info
    assert info["ao_grid"] == 12 and max(info["ao_shape"]) == 12 and info["ao_reduced"]
    assert info["gt_rays"] == 64
    assert srv.session.front_door_method("mc").rays == 64
    other = next(p for p in info["lao_presets"] if p != info["lao"])
    status, info = c.json("POST", "/api/settings", {"lao": other})
    assert info["lao"] == other and info["ao_grid"] == 12  # unchanged keys stay
    # An AO job runs on the new grid.
    job = srv.session.jobs.submit(
        protocol.tf_from_message({"opacity": [[0, 0], [0.6, 0], [0.8, 1], [1, 1]], "color": []}),
        "lao",
        refine=False,
    )
    assert srv.session.jobs.wait_idle(120) and job > 0
    events, _ = srv.session.jobs.events(0)
    done = [e for e in events if e["job"] == job and e["state"] == "done"]
    assert done and max(done[-1]["grid"]) == 12


@pytest.mark.parametrize(
    "body, words",
    [
        ({"ao_grid": 4}, "4 is less than the minimum of 8"),
        ({"gt_rays": 100000}, "maximum"),
        ({"window": [5, 5]}, "low < high"),
        ({"lao": "lao-nope"}, "no LAO preset 'lao-nope'"),
        ({"colour": 1}, "colour"),
    ],
)
def test_bad_settings_are_one_line_400s_and_change_nothing(served, body, words):
    srv, c = served
    before = srv.session
    status, reply = c.json("POST", "/api/settings", body)
    assert status == 400 and words in reply["error"] and "\n" not in reply["error"], reply
    assert srv.session is before


def test_a_normalised_volume_cannot_be_rewindowed():
    from dvao.volume.volume import normalize

    sess = session.Session(normalize(ct_like()), "ct", session.SessionConfig(preview_ao=0))
    srv, _ = server.serve_in_thread(sess, server.ServerConfig())
    try:
        c = Client(srv)
        assert c.json("GET", "/api/info")[1]["can_window"] is False
        status, reply = c.json("POST", "/api/settings", {"window": [0, 1]})
        assert status == 400 and "cannot change" in reply["error"]
    finally:
        srv.shutdown()
        srv.server_close()


PRESETS = [
    {
        "Name": "Cool",
        "ColorSpace": "RGB",
        "RGBPoints": [-1000, 0, 0, 1, 1000, 1, 0, 0],
        "AbsoluteRange": True,
    },
    {
        "Name": "Ramp",
        "ColorSpace": "RGB",
        "Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0],
        "RGBPoints": [0, 1, 1, 1, 1, 1, 1, 1],
    },
    {
        "Name": "Bone",
        "ColorSpace": "RGB",
        "AbsoluteRange": True,
        "OpacityPoints": [-1000, 0, 200, 0, 1000, 0.8],
        "RGBPoints": [-1000, 1, 1, 1, 1000, 1, 1, 1],
    },
    {"Name": "Ramp", "ColorSpace": "RGB", "Points": [0, 1, 0.5, 0, 1, 1, 0.5, 0]},
]


def _import(c, body, name, preset=None):
    headers = {"X-Dvao-Filename": name}
    if preset is not None:
        headers["X-Dvao-Preset"] = preset
    return c.json("POST", "/api/tf/import", body, headers=headers)


def test_a_preset_list_answers_its_names_then_the_preset_picked(served):
    _, c = served
    body = json.dumps(PRESETS).encode()
    status, reply = _import(c, body, "many.json")
    assert status == 200
    protocol.validate("TFChoices", reply)
    assert reply == {
        "file": "many.json",
        "choices": [
            {"name": "Cool", "colors_only": True},
            {"name": "Ramp", "colors_only": False},  # a repeated name: listed once, the first wins
            {"name": "Bone", "colors_only": False},
        ],
    }
    status, tf = _import(c, body, "many.json", "Bone")
    assert status == 200
    t = protocol.tf_from_message(tf)
    # Absolute HU: the volume's min-max window is −1000 … 1000, so 200 HU is x = 0.6.
    assert float(t.opacity(0.6)) == pytest.approx(0.0, abs=1e-6)
    assert float(t.opacity(1.0)) == pytest.approx(0.8, abs=1e-6)
    status, reply = _import(c, body, "many.json", "Nope")
    assert status == 400 and "no preset named 'Nope'" in reply["error"]


def test_a_colour_map_alone_answers_its_colours(served):
    _, c = served
    body = json.dumps(PRESETS).encode()
    status, reply = _import(c, body, "many.json", "Cool")
    assert status == 200
    protocol.validate("ColorMapMessage", reply)
    assert reply["colors_only"] is True and reply["name"] == "Cool"
    assert reply["color"][0] == [0.0, 0.0, 0.0, 1.0] and reply["color"][-1] == [1.0, 1.0, 0.0, 0.0]
    status, reply = _import(c, json.dumps(PRESETS[:1]).encode(), "one.json")  # a list of one
    assert status == 200 and reply["colors_only"] is True


def test_a_slicer_presets_file_answers_its_names(served):
    _, c = served
    xml = (
        b'<MRML><VolumeProperty name="A" scalarOpacity="4 -1000 0 1000 1" '
        b'colorTransfer="8 -1000 0 0 0 1000 1 1 1"/>'
        b'<VolumeProperty name="B" scalarOpacity="4 -1000 0 1000 0.5" '
        b'colorTransfer="8 -1000 0 0 0 1000 1 1 1"/></MRML>'
    )
    status, reply = _import(c, xml, "presets.xml")
    assert status == 200 and [ch["name"] for ch in reply["choices"]] == ["A", "B"]
    status, tf = _import(c, xml, "presets.xml", "B")
    assert status == 200 and protocol.tf_from_message(tf).opacity(1.0) == pytest.approx(0.5)


@pytest.mark.parametrize(
    "path, count, first",
    [
        ("volview/MedicalColorPresets.json", 30, "CT-AAA"),
        ("slicer/presets.xml", 31, "CT-AAA"),
        ("paraview/ColorMaps.json", 198, "Cool to Warm"),
    ],
)
def test_the_real_preset_files_list_every_preset(served, path, count, first):
    if not (TF_FILES / path).is_file():
        pytest.skip(f"{TF_FILES} is absent")
    _, c = served
    body = (TF_FILES / path).read_bytes()
    status, reply = _import(c, body, Path(path).name)
    assert status == 200 and len(reply["choices"]) == count, reply
    assert reply["choices"][0]["name"] == first
    status, picked = _import(c, body, Path(path).name, reply["choices"][1]["name"])
    assert status == 200 and ("opacity" in picked or picked["colors_only"])
