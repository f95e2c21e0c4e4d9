"""TF files as the tools write them: ParaView preset lists (trailing commas, ``FILE:NAME``, colour-only
and ``IndexedColors`` presets, colour spaces), VolView ``OpacityPoints``, ``.itf`` export of
absolute TFs, Slicer gradient opacity and ``presets.xml``, per-function ParaView ranges, bounded
expansion of non-linear segments and refused ±1e308 positions."""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
import pytest

from dvao.cli.main import main
from dvao.errors import DvaoError
from dvao.tf import TransferFunction
from dvao.tf.formats import (
    MAX_POINTS,
    apply_colors,
    dumps_tf,
    loads_tf,
    read_colors,
    read_tf,
    write_tf,
)

COLOR_PRESETS = """[
  {"Name": "warm", "ColorSpace": "RGB", "RGBPoints": [0, 1, 0, 0, 10, 1, 1, 0],},
  {"Name": "steps", "ColorSpace": "Step", "RGBPoints": [0, 1, 0, 0, 1, 0, 1, 0, 2, 0, 0, 1]},
  {"Name": "lab", "ColorSpace": "Lab", "RGBPoints": [-1, 0, 0, 0, 1, 1, 1, 1]},
  {"Name": "cats", "IndexedColors": [1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 1, 1]},
  {"Name": "warm", "RGBPoints": [0, 0, 0, 0, 1, 0, 0, 0]},
  {"Name": "tf", "Points": [0, 0, 0.5, 0, 100, 1, 0.5, 0], "RGBPoints": [0, 0, 0, 1, 100, 1, 0, 0]},
]
"""


@pytest.fixture
def color_file(tmp_path):
    path = tmp_path / "maps.json"
    path.write_text(COLOR_PRESETS)
    return path


def one_line_warnings(err: str) -> list[str]:
    lines = err.splitlines()
    assert all(line.startswith("dvao: warning: ") for line in lines), err
    return lines


def test_trailing_commas_are_accepted_as_paraview_does(color_file):
    tf = read_tf(f"{color_file}:tf")  # the file has a trailing comma in a preset and in the list
    np.testing.assert_allclose(tf.opacity_points, [[0, 0], [1, 1]])
    # ... but not inside strings, and other broken JSON is still refused.
    assert loads_tf('[{"Name": "a,]", "Points": [0, 1, 0.5, 0,],},]').name == "a,]"
    with pytest.raises(DvaoError, match="malformed JSON"):
        loads_tf('[{"Points": [0, 1, 0.5, 0]')


def test_preset_by_name_first_of_a_repeated_name_with_a_warning(color_file, capsys):
    cmap = read_colors(f"{color_file}:warm")
    np.testing.assert_allclose(cmap.points, [[0, 1, 0, 0], [1, 1, 1, 0]])  # the first "warm"
    assert "2 presets are named 'warm'; using the first" in capsys.readouterr().err
    with pytest.raises(DvaoError, match=r"maps.json: no preset named 'nope'; it holds 'warm'"):
        read_tf(f"{color_file}:nope")
    # Without a name: the first preset, and a line saying so (it used to be silent).
    read_colors(color_file)
    err = one_line_warnings(capsys.readouterr().err)
    assert err == [
        "dvao: warning: maps.json holds 6 presets; using the first 'warm' (pick one "
        "with maps.json:NAME)"
    ]


def test_colour_only_preset_is_refused_as_a_tf_saying_what_is_missing(color_file, capsys):
    with pytest.raises(DvaoError) as exc:
        read_tf(f"{color_file}:steps")
    text = str(exc.value)
    assert "\n" not in text and "'steps' is a colour map only (no opacity 'Points')" in text
    assert "--colors maps.json:steps" in text
    assert capsys.readouterr().err == ""  # no warnings before the error


def test_step_indexed_and_lab_colour_maps(color_file, capsys):
    steps = read_colors(f"{color_file}:steps")  # VTK Step: the next point's colour holds up to it
    np.testing.assert_allclose(steps.color([0.25, 0.75, 1.0]), [[0, 1, 0], [0, 0, 1], [0, 0, 1]])
    assert capsys.readouterr().err == ""
    cats = read_colors(f"{color_file}:cats")  # 4 categorical colours: 4 equal steps
    np.testing.assert_allclose(
        cats.color([0.1, 0.3, 0.6, 0.9]), [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]
    )
    assert cats.meta["indexed_colors"] == 4
    lab = read_colors(f"{color_file}:lab")
    np.testing.assert_allclose(lab.color(0.5), [0.5, 0.5, 0.5])  # RGB, and it says so
    (line,) = one_line_warnings(capsys.readouterr().err)
    assert "'lab' asks for Lab colour interpolation; dvao interpolates colours in RGB" in line


def test_apply_colors_relative_and_absolute(color_file):
    hu = TransferFunction([[0, 0], [1, 1]], data_range=(-1000.0, 1000.0))
    out = apply_colors(hu, read_colors(f"{color_file}:cats"))  # relative: spans the TF's range
    np.testing.assert_allclose(out.color(0.1), [1, 0, 0])
    assert out.data_range == (-1000.0, 1000.0) and out.meta["colors"] == "cats"
    plain = read_colors(f"{color_file}:tf")  # the colours of a full preset
    assert plain.data_range is None  # a plain ParaView preset: its own range
    np.testing.assert_allclose(plain.points, [[0, 0, 0, 1], [1, 1, 0, 0]])


def test_apply_colors_places_absolute_colours_by_data_value(tmp_path):
    path = tmp_path / "abs.json"
    path.write_text(
        json.dumps([{"Name": "a", "AbsoluteRange": True, "RGBPoints": [0, 0, 0, 0, 500, 1, 1, 1]}])
    )
    cmap = read_colors(path)
    assert cmap.data_range == (0.0, 500.0)
    hu = TransferFunction([[0, 0], [1, 1]], data_range=(-1000.0, 1000.0))
    out = apply_colors(hu, cmap)
    np.testing.assert_allclose(out.color((250 + 1000) / 2000), [0.5, 0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(out.color(0.0), [0, 0, 0])
    np.testing.assert_allclose(out.color(1.0), [1, 1, 1])


def test_tf_convert_colors_option(tmp_path, color_file):
    src = tmp_path / "op.json"
    write_tf(TransferFunction([[0, 0], [1, 0.5]], data_range=(0.0, 100.0)), src)
    out = tmp_path / "out.json"
    rc = main(["tf", "convert", str(src), str(out), "--colors", f"{color_file}:steps"])
    assert rc == 0
    tf = read_tf(out)
    np.testing.assert_allclose(tf.opacity(1.0), 0.5)
    np.testing.assert_allclose(tf.color([0.25, 0.75]), [[0, 1, 0], [0, 0, 1]])
    # FILE:NAME works as the input too, and a colour-only input is one clear error (exit 2).
    assert main(["tf", "convert", f"{color_file}:tf", str(tmp_path / "b.itf")]) == 0
    assert main(["tf", "convert", f"{color_file}:lab", str(tmp_path / "c.json")]) == 2
    assert main(["tf", "convert", str(src), str(out), "--colors", "missing.json:x"]) == 2


VOLVIEW = [
    {
        "Name": "CT-Test",
        "ColorSpace": "RGB",
        "AbsoluteRange": True,
        "OpacityPoints": [-1000.0, 0.0, 40.0, 0.0, 240.0, 0.8, 1000.0, 0.8],
        "RGBPoints": [-1000.0, 0, 0, 0, 1000.0, 1, 1, 1],
        "EffectiveRange": [40.0, 240.0],
    }
]


def test_volview_opacity_points_in_data_space():
    tf = loads_tf(json.dumps(VOLVIEW))  # used to be "no opacity 'Points'"
    assert tf.data_range == (-1000.0, 1000.0) and tf.meta["effective_range"] == [40.0, 240.0]
    ct = tf.to_normalized(-1024.0, 3071.0)
    assert ct.opacity((140 + 1024) / 4095) == pytest.approx(0.4)
    assert ct.opacity((40 + 1024) / 4095) == pytest.approx(0.0)


def test_itf_export_of_an_absolute_tf_keeps_its_data_values(tmp_path):
    # Soft tissue at 40 HU: opacity 0 there, rising to 0.8 at 240 HU.
    tf = loads_tf(json.dumps(VOLVIEW))
    path = tmp_path / "hu.itf"
    write_tf(tf, path)
    assert '<type content="1" />' in path.read_text()
    back = read_tf(path)
    assert back.data_range == tf.data_range
    for window in ((-1024.0, 3071.0), (-200.0, 400.0)):
        a, b = tf.to_normalized(*window), back.to_normalized(*window)
        for hu in (40.0, 140.0, 240.0):
            v = (hu - window[0]) / (window[1] - window[0])
            assert b.opacity(v) == pytest.approx(a.opacity(v), abs=1e-12)
    assert back.to_normalized(-1024.0, 3071.0).opacity((40 + 1024) / 4095) == pytest.approx(0.0)
    # A relative TF stays relative (type 0).
    assert '<type content="0" />' in dumps_tf(TransferFunction([[0, 0], [1, 1]]), "itf")


VP = """1
1
0.9
0.1
0.2
10
8 -1000 0 100 0.2 300 0.8 3000 0.8
{gradient}
16 -1000 0 0 0 100 1 0.5 0.3 300 1 1 0.9 3000 1 1 1
"""

PRESETS_XML = """<?xml version="1.0" encoding="UTF-8"?>
<MRML>
  <VolumeProperty name="A" scalarOpacity="4 0 0 100 1" gradientOpacity="4 0 1 255 1"
    colorTransfer="8 0 0 0 0 100 1 1 1" effectiveRange="0 100"/>
  <VolumeProperty name="B" scalarOpacity="4 -100 0 500 0.5" gradientOpacity="6 0 0 10 1 255 1"
    colorTransfer="8 -100 1 0 0 500 0 0 1" effectiveRange="0 500"/>
</MRML>
"""


def test_slicer_gradient_opacity_is_reported_when_dropped(capsys):
    loads_tf(VP.format(gradient="4 0 1 255 1"), "slicer-vp")
    assert capsys.readouterr().err == ""  # constant 1: nothing lost
    tf = loads_tf(VP.format(gradient="6 0 0 10 1 255 1"), "slicer-vp")
    (line,) = one_line_warnings(capsys.readouterr().err)
    assert "gradient opacity" in line and "ignored" in line
    assert tf.data_range == (-1000.0, 3000.0)


def test_slicer_presets_xml_by_name(tmp_path, capsys):
    path = tmp_path / "presets.xml"
    path.write_text(PRESETS_XML)
    b = read_tf(f"{path}:B")
    assert b.name == "B" and b.data_range == (-100.0, 500.0)
    assert b.opacity((200 + 100) / 600) == pytest.approx(0.25)
    np.testing.assert_allclose(b.color(1.0), [0, 0, 1])
    (line,) = one_line_warnings(capsys.readouterr().err)
    assert "'B': the gradient opacity" in line
    a = read_tf(path)  # the first, with a line saying there are more
    assert a.name == "A" and "holds 2 presets" in capsys.readouterr().err
    out = tmp_path / "b.json"
    assert main(["tf", "convert", f"{path}:B", str(out)]) == 0
    assert read_tf(out).data_range == (-100.0, 500.0)
    with pytest.raises(DvaoError, match="no preset named 'C'"):
        read_tf(f"{path}:C")


def test_many_non_linear_segments_are_refused_before_expanding():
    n = 4000  # 4000 sharp segments would expand to about a million points
    x = np.arange(n + 1, dtype=float)
    y = (np.arange(n + 1) % 2).astype(float)
    points = np.column_stack([x, y, np.full(n + 1, 0.5), np.full(n + 1, 0.8)]).ravel().tolist()
    start = time.perf_counter()
    with pytest.raises(
        DvaoError, match=rf"would expand to \d+ points, over the limit of {MAX_POINTS}"
    ):
        loads_tf(json.dumps({"Points": points}))
    assert time.perf_counter() - start < 2.0
    # A few hundred are fine and expand exactly as before (255 inner samples per segment).
    few = np.column_stack([x[:301], y[:301], np.full(301, 0.5), np.full(301, 0.8)]).ravel()
    tf = loads_tf(json.dumps({"Points": few.tolist()}))
    assert len(tf.opacity_points) == 301 + 300 * 255


@pytest.mark.parametrize(
    "points",
    [
        [-1e308, 0.0, 0.5, 0.0, 1e308, 1.0, 0.5, 0.0],
        [-1e308, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 1e308, 1.0, 0.5, 0.0],
    ],
)
def test_positions_of_plus_minus_1e308_are_refused_without_warnings(points, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow warning would fail here
        with pytest.raises(DvaoError, match="too wide for float64") as exc:
            loads_tf(json.dumps([{"Name": "huge", "Points": points}]))
    assert "\n" not in str(exc.value)
    assert capsys.readouterr().err == ""
