"""TF file formats: exact rules, hand-written files of each tool, round trips, fuzzing."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dvao.errors import DvaoError
from dvao.tf import TransferFunction
from dvao.tf.formats import (
    SEGMENT_SAMPLES,
    dumps_tf,
    loads_tf,
    read_tf,
    tf_to_document,
    write_tf,
)
from dvao.tf.formats.common import vtk_weight
from dvao.tf.presets import PRESETS, preset

# The example in Slicer's developer guide (Docs/developer_guide/modules/volumerendering.md).
SLICER_VP = """1
1
0.9
0.1
0.2
10
14 -3024 0 -86.9767 0 45.3791 0.169643 139.919 0.589286 347.907 0.607143 1224.16 0.607143 3071 0.616071
4 0 1 255 1
28 -3024 0 0 0 -86.9767 0 0.25098 1 45.3791 1 0 0 139.919 1 0.894893 0.894893 347.907 1 1 0.25098 1224.16 1 1 1 3071 0.827451 0.658824 1
"""

# An Inviwo TF as Inviwo 0.9 writes it (the authors' TFs are of this kind).
INVIWO_ITF = """<?xml version="1.0" ?>
<InviwoWorkspace version="2">
    <maskMin content="0" />
    <maskMax content="1" />
    <type content="0" />
    <Points>
        <Point>
            <pos content="0.2" />
            <rgba x="1" y="0" z="0" w="0" />
        </Point>
        <Point>
            <pos content="0.3" />
            <rgba x="1" y="1" z="0" w="0.8" />
        </Point>
        <Point>
            <pos content="0.5" />
            <rgba x="0" y="0" z="1" w="0.2" />
        </Point>
    </Points>
</InviwoWorkspace>
"""


def slicer_json(opacity, color):
    return {
        "@schema": "https://raw.githubusercontent.com/Slicer/Slicer/main/Modules/Loadable/"
        "VolumeRendering/Resources/Schema/volume-property-schema-v1.0.0.json#",
        "volumeProperties": [
            {
                "effectiveRange": [-3024, 3071],
                "components": [
                    {
                        "scalarOpacity": {
                            "points": [
                                {"x": x, "y": y, "midpoint": m, "sharpness": s}
                                for x, y, m, s in opacity
                            ]
                        },
                        "rgbTransferFunction": {
                            "points": [
                                {"x": x, "color": c, "midpoint": 0.5, "sharpness": 0.0}
                                for x, c in color
                            ]
                        },
                    }
                ],
            }
        ],
    }


def example_tf(data_range=None):
    return TransferFunction(
        [[0.1, 0.0], [0.3, 0.5], [0.3, 0.8], [0.9, 0.2]],  # with a step at 0.3
        [[0.0, 1.0, 0.0, 0.0], [0.6, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 1.0]],
        data_range=data_range,
        name="example",
        meta={"seed": 3, "trapezoids": [{"center": 0.5}]},
    )


def assert_same_function(a: TransferFunction, b: TransferFunction, atol=1e-6):
    np.testing.assert_allclose(a.lookup_table(), b.lookup_table(), atol=atol, rtol=0)
    np.testing.assert_allclose(a.color_table(), b.color_table(), atol=atol, rtol=0)


# ---------------------------------------------------------------- native JSON


@pytest.mark.parametrize("data_range", [None, (-1024.0, 3071.0)])
@pytest.mark.parametrize("fmt,suffix", [("dvao", ".json"), ("paraview", ".json"), ("itf", ".itf")])
def test_round_trip_with_a_step(tmp_path, fmt, suffix, data_range):
    tf = example_tf(data_range)
    path = tmp_path / f"tf{suffix}"
    write_tf(tf, path, fmt)
    back = read_tf(path)
    assert_same_function(tf, back)
    if fmt == "dvao":
        assert back.data_range == data_range and back.name == "example"
        assert back.meta == tf.meta
        np.testing.assert_allclose(back.opacity_points, tf.opacity_points, atol=1e-12)


def test_native_data_space_rule():
    doc = [
        {
            "Name": "hu",
            "space": "data",
            "range": [-1000, 1000],
            "Points": [-2000, 0.0, 0.5, 0, 0, 1.0, 0.5, 0, 500, 0.5, 0.5, 0],
            "RGBPoints": [0, 1, 0, 0, 1000, 0, 0, 1],
        }
    ]
    tf = loads_tf(json.dumps(doc))
    assert tf.data_range == (-1000.0, 1000.0)
    # -2000 lies outside the range: cut at x = 0 with the exact value there (0.5 of the ramp).
    np.testing.assert_allclose(tf.opacity_points, [[0.0, 0.5], [0.5, 1.0], [0.75, 0.5]])
    np.testing.assert_allclose(tf.color_points, [[0.5, 1, 0, 0], [1.0, 0, 0, 1]])
    # Re-expressed for a CT volume normalised with the window (-1024, 3071).
    n = tf.to_normalized(-1024, 3071)
    assert n.opacity((0 + 1024) / 4095) == pytest.approx(1.0)
    assert n.opacity((250 + 1024) / 4095) == pytest.approx(0.75)


def test_native_normalized_space_rule():
    doc = {
        "Name": "n",
        "space": "normalized",
        "range": None,
        "Points": [0.2, 0.0, 0.5, 0, 0.8, 1.0, 0.5, 0],
    }
    tf = loads_tf(json.dumps(doc))
    assert tf.data_range is None
    np.testing.assert_allclose(tf.opacity_points, [[0.2, 0.0], [0.8, 1.0]])
    doc["range"] = [0, 255]  # informative only: a normalised TF applies as it is
    tf = loads_tf(json.dumps(doc))
    assert tf.data_range is None and tf.meta["range"] == [0.0, 255.0]
    doc["Points"][4] = 1.5
    with pytest.raises(DvaoError, match=r"\[0, 1\]"):
        loads_tf(json.dumps(doc))


def test_plain_paraview_preset_uses_its_own_range():
    doc = [
        {
            "Name": "pv",
            "ColorSpace": "Diverging",
            "Points": [100, 0.0, 0.5, 0, 300, 1.0, 0.5, 0],
            "RGBPoints": [100, 0, 0, 0, 500, 1, 1, 1],
        }
    ]
    tf = loads_tf(json.dumps(doc))
    # ParaView rescales Points and RGBPoints each by its own range.
    assert tf.data_range is None and tf.meta["paraview_range"] == [100.0, 300.0]
    assert tf.meta["paraview_color_range"] == [100.0, 500.0]
    assert tf.meta["paraview_color_space"] == "Diverging"
    np.testing.assert_allclose(tf.opacity_points, [[0.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(tf.color_points, [[0.0, 0, 0, 0], [1.0, 1, 1, 1]])
    doc[0]["AbsoluteRange"] = True  # vtk.js medical presets: absolute data values
    absolute = loads_tf(json.dumps(doc))
    assert absolute.data_range == (100.0, 500.0)
    np.testing.assert_allclose(absolute.opacity_points, [[0.0, 0.0], [0.5, 1.0]])
    out = tf_to_document(tf, "paraview")
    assert "space" not in out and "dvao" not in out
    assert out["Points"][:4] == [0.0, 0.0, 0.5, 0.0] and out["Points"][-4:] == [1.0, 1.0, 0.5, 0.0]


# ---------------------------------------------------------------- VTK non-linear segments


def vtk_segment_reference(t: float, midpoint: float, sharpness: float) -> float:
    """One value of vtkPiecewiseFunction::GetTable between y1 = 0 and y2 = 1, transcribed
    scalar by scalar from the C++ (VTK, Common/DataModel/vtkPiecewiseFunction.cxx)."""
    midpoint = min(max(midpoint, 0.00001), 0.99999)
    s = 0.5 * t / midpoint if t < midpoint else 0.5 + 0.5 * (t - midpoint) / (1.0 - midpoint)
    if sharpness < 0.01:
        return s
    if s < 0.5:
        s = 0.5 * (s * 2) ** (1.0 + 10 * sharpness)
    elif s > 0.5:
        s = 1.0 - 0.5 * ((1.0 - s) * 2) ** (1 + 10 * sharpness)
    ss, sss = s * s, s * s * s
    h1, h2, h3, h4 = 2 * sss - 3 * ss + 1, -2 * sss + 3 * ss, sss - 2 * ss + s, sss - ss
    slope = 1.0
    tangent = (1.0 - sharpness) * slope
    return min(max(h1 * 0 + h2 * 1 + h3 * tangent + h4 * tangent, 0.0), 1.0)


@pytest.mark.parametrize("midpoint,sharpness", [(0.5, 0.3), (0.2, 0.6), (0.8, 0.99), (0.35, 1.0)])
def test_vtk_weight_matches_scalar_reference(midpoint, sharpness):
    t = np.linspace(0, 1, 101)
    ref = [vtk_segment_reference(v, midpoint, sharpness) for v in t]
    np.testing.assert_allclose(vtk_weight(t, midpoint, sharpness), ref, atol=1e-12)
    w = vtk_weight(t, midpoint, sharpness)
    assert np.all(np.diff(w) >= -1e-12) and w[0] == 0 and w[-1] == 1
    # Half way at the midpoint, whatever the sharpness.
    assert vtk_weight(np.array([midpoint]), midpoint, sharpness)[0] == pytest.approx(0.5)


def test_nonlinear_segments_are_imported():
    kink = {"Points": [0, 0.0, 0.25, 0.0, 1, 1.0, 0.5, 0]}  # linear, kink at the midpoint
    tf = loads_tf(json.dumps(kink))
    np.testing.assert_allclose(tf.opacity_points, [[0, 0], [0.25, 0.5], [1, 1]])
    sharp = {"Points": [0, 0.0, 0.5, 1.0, 1, 0.8, 0.5, 0]}  # sharpness 1: almost a step
    tf = loads_tf(json.dumps(sharp))
    assert len(tf.opacity_points) == SEGMENT_SAMPLES + 1
    assert (
        tf.opacity(0.4) < 0.01 and tf.opacity(0.6) > 0.79 and tf.opacity(0.5) == pytest.approx(0.4)
    )
    curve = {"Points": [0, 0.0, 0.3, 0.5, 1, 1.0, 0.5, 0]}
    tf = loads_tf(json.dumps(curve))
    x = np.linspace(0, 1, 1001)
    ref = np.array([vtk_segment_reference(v, 0.3, 0.5) for v in x])
    # Dense sampling: error below the curve's change over one sample interval.
    assert np.abs(tf.opacity(x) - ref).max() < 2e-2


# ---------------------------------------------------------------- 3D Slicer


def test_slicer_vp_example():
    tf = loads_tf(SLICER_VP, "slicer-vp")
    assert tf.data_range == (-3024.0, 3071.0)
    ct = tf.to_normalized(-1024, 3071)
    for hu, opacity in [
        (-86.9767, 0.0),
        (139.919, 0.589286),
        (347.907, 0.607143),
        (3071, 0.616071),
    ]:
        assert ct.opacity((hu + 1024) / 4095) == pytest.approx(opacity, abs=1e-9)
    assert ct.color((45.3791 + 1024) / 4095) == pytest.approx([1, 0, 0], abs=1e-9)


def test_slicer_json_matches_vp():
    vals = [float(v) for v in SLICER_VP.splitlines()[6].split()[1:]]
    col = [float(v) for v in SLICER_VP.splitlines()[8].split()[1:]]
    opacity = [(vals[i], vals[i + 1], 0.5, 0.0) for i in range(0, len(vals), 2)]
    color = [(col[i], col[i + 1 : i + 4]) for i in range(0, len(col), 4)]
    tf = loads_tf(json.dumps(slicer_json(opacity, color)), "slicer-vp-json")
    assert_same_function(tf, loads_tf(SLICER_VP, "slicer-vp"), atol=1e-12)
    assert tf.meta["slicer_effective_range"] == [-3024, 3071]
    # The same document through the generic .json reader.
    assert_same_function(tf, loads_tf(json.dumps(slicer_json(opacity, color))), atol=0)


def test_format_must_match_extension(tmp_path):
    with pytest.raises(DvaoError, match="does not match"):
        write_tf(example_tf(), tmp_path / "x.itf", "paraview")
    with pytest.raises(DvaoError, match="does not match"):
        write_tf(example_tf(), tmp_path / "x.json", "itf")
    write_tf(example_tf(), tmp_path / "x.json", "paraview")
    assert "space" not in json.loads((tmp_path / "x.json").read_text())[0]


def test_slicer_files_cannot_be_written(tmp_path):
    for name in ("x.vp", "x.vp.json"):
        with pytest.raises(DvaoError, match="only be imported"):
            write_tf(example_tf(), tmp_path / name)
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------- Inviwo


def test_inviwo_itf():
    tf = loads_tf(INVIWO_ITF, "itf")
    np.testing.assert_allclose(tf.opacity_points, [[0.2, 0], [0.3, 0.8], [0.5, 0.2]])
    np.testing.assert_allclose(tf.color_points, [[0.2, 1, 0, 0], [0.3, 1, 1, 0], [0.5, 0, 0, 1]])
    assert tf.data_range is None


def test_old_inviwo_tree_data_format():
    text = """<?xml version="1.0" ?>
<InviwoTreeData version="1.0">
    <!-- Don't edit the following code -->
    <maskMin content="0" />
    <maskMax content="1" />
    <dataPoints>
        <point>
            <pos x="0.0" y="0.1" />
            <rgba x="0.5" y="0.5" z="0.5" w="0.1" />
        </point>
        <point>
            <pos x="1.0" y="0.9" />
            <rgba x="1" y="1" z="1" w="0.9" />
        </point>
    </dataPoints>
    <interpolationType_ content="0" />
</InviwoTreeData>
"""
    tf = loads_tf(text, "itf")
    np.testing.assert_allclose(tf.opacity_points, [[0, 0.1], [1, 0.9]])


def test_inviwo_mask_and_absolute_type():
    masked = INVIWO_ITF.replace('<maskMax content="1" />', '<maskMax content="0.4" />')
    tf = loads_tf(masked, "itf")
    assert tf.opacity(0.39) == pytest.approx(0.8 - 0.6 * 0.09 / 0.2) and tf.opacity(0.41) == 0
    absolute = INVIWO_ITF.replace('<type content="0" />', '<type content="1" />')
    absolute = absolute.replace('<maskMin content="0" />', "").replace(
        '<maskMax content="1" />', ""
    )
    absolute = absolute.replace('content="0.2"', 'content="100"').replace(
        'content="0.3"', 'content="200"'
    )
    absolute = absolute.replace('content="0.5"', 'content="500"')
    tf = loads_tf(absolute, "itf")
    assert tf.data_range == (100.0, 500.0)
    np.testing.assert_allclose(tf.opacity_points, [[0, 0], [0.25, 0.8], [1, 0.2]])


def test_itf_writer_output_is_read_like_inviwo_reads_it():
    # The authors' own reader: pos and rgba.w per <Point>, sorted by position.
    import xml.etree.ElementTree as ET

    text = dumps_tf(example_tf(), "itf")
    points = [
        (float(p.find("pos").get("content")), float(p.find("rgba").get("w")))
        for p in ET.fromstring(text).iter("Point")
    ]
    xs = np.array([p[0] for p in points])
    assert np.all(np.diff(xs) >= 0)
    assert (0.3, 0.5) in points and (0.3, 0.8) in points  # the step as two points


# ---------------------------------------------------------------- presets


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_valid_and_fresh(name):
    tf = preset(name)
    assert tf.name == name and not tf.is_transparent
    tf.meta["x"] = 1
    assert "x" not in preset(name).meta
    assert_same_function(tf, loads_tf(dumps_tf(tf)))


def test_ct_bone_in_hu():
    tf = preset("ct-bone").to_normalized(-1024, 3071)
    assert tf.opacity((0 + 1024) / 4095) == 0.0  # water
    assert tf.opacity((1200 + 1024) / 4095) == pytest.approx(0.85)  # dense bone
    with pytest.raises(DvaoError, match="unknown"):
        preset("nope")


# ---------------------------------------------------------------- bad input


BAD_JSON = [
    "",
    "{",
    "[]",
    "3",
    '{"RGBPoints": [0, 1, 1, 1]}',  # a colour map without opacity
    '{"Points": [0, 0, 0.5]}',  # not groups of 4
    '{"Points": [0, "a", 0.5, 0]}',
    '{"Points": [0, true, 0.5, 0]}',
    '{"Points": "0 0 0.5 0"}',
    '{"Points": [0, NaN, 0.5, 0]}',
    '{"Points": [0, 1e999, 0.5, 0]}',
    '{"Points": [0, 1.5, 0.5, 0]}',  # opacity > 1
    '{"Points": [0, -0.1, 0.5, 0]}',
    '{"Points": [1, 0, 0.5, 0, 0, 1, 0.5, 0]}',  # unsorted
    '{"Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0], "RGBPoints": [0, 2, 0, 0]}',
    '{"Points": [0, 0, 1.5, 0, 1, 1, 0.5, 0]}',  # midpoint > 1
    '{"Points": [0, 0, 0.5, 0], "space": "data"}',  # no range
    '{"Points": [0, 0, 0.5, 0], "space": "data", "range": [1, 1]}',
    '{"Points": [0, 0, 0.5, 0], "space": "weird"}',
    '{"Points": [0, 0, 0.5, 0], "dvao": 3}',
    '{"Points": [0, 0, 0.5, 0, 0, 0.1, 0.5, 0, 0, 0.2, 0.5, 0]}',  # three at one position
    '{"volumeProperties": []}',
    '{"volumeProperties": [{"components": [{"scalarOpacity": {"points": [{"x": 0}]}}]}]}',
    '{"volumeProperties": [{"components": [{"scalarOpacity": {"points": [{"x": 0, "y": [1]}]}}]}]}',
    "[" * 100000 + "]" * 100000,
]


@pytest.mark.parametrize("text", BAD_JSON)
def test_bad_json_is_one_clear_error(text):
    with pytest.raises(DvaoError) as info:
        loads_tf(text)
    assert "\n" not in str(info.value)


BAD_TEXT = [
    ("itf", "<InviwoWorkspace>"),
    ("itf", "<InviwoWorkspace><Points></Points></InviwoWorkspace>"),
    ("itf", INVIWO_ITF.replace('w="0.8"', 'w="1.8"')),
    ("itf", INVIWO_ITF.replace('content="0.3"', 'content="0.9"')),  # unsorted
    ("itf", INVIWO_ITF.replace('content="0.3"', 'content="abc"')),
    ("itf", INVIWO_ITF.replace(' w="0.8"', "")),
    ("itf", INVIWO_ITF.replace('<type content="0" />', '<type content="7" />')),
    ("itf", INVIWO_ITF.replace('content="0.5"', 'content="1.5"')),  # relative outside [0, 1]
    ("itf", '<!DOCTYPE x [<!ENTITY a "aaaa">]><InviwoWorkspace>&a;</InviwoWorkspace>'),
    ("slicer-vp", "1\n1\n"),
    ("slicer-vp", SLICER_VP.replace("14 -3024", "15 -3024")),
    ("slicer-vp", SLICER_VP.replace("14 -3024", "nan -3024")),
    ("slicer-vp", SLICER_VP.replace("-86.9767 0 45", "x 0 45")),
    ("slicer-vp", SLICER_VP.replace("139.919 0.589286", "139.919 nan")),
    ("slicer-vp", SLICER_VP.replace("139.919 0.589286", "1e999 0.5")),
]


@pytest.mark.parametrize("fmt,text", BAD_TEXT)
def test_bad_itf_and_vp_are_one_clear_error(fmt, text):
    with pytest.raises(DvaoError) as info:
        loads_tf(text, fmt)
    assert "\n" not in str(info.value)


def test_file_errors(tmp_path):
    with pytest.raises(DvaoError, match="no such"):
        read_tf(tmp_path / "missing.json")
    with pytest.raises(DvaoError, match="format"):
        read_tf(tmp_path / "tf.txt")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DvaoError):
        read_tf(tmp_path / "bin.json")
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(65 * 1024 * 1024)
    with pytest.raises(DvaoError, match="refused"):
        read_tf(big)


# ---------------------------------------------------------------- properties


@st.composite
def valid_tfs(draw):
    def points(width, min_size):
        # Gaps ≥ 1e-4: the core nudges repeated positions by 1e-12 per index, which moves very
        # steep segments (slope > 1e4) by more than 1e-6 when the point count changes.
        xs = sorted(
            draw(st.lists(st.integers(0, 10**4), min_size=min_size, max_size=10, unique=True))
        )
        vals = draw(
            st.lists(
                st.lists(st.floats(0, 1), min_size=width, max_size=width),
                min_size=len(xs),
                max_size=len(xs),
            )
        )
        return [[x / 10**4, *v] for x, v in zip(xs, vals)]

    data_range = draw(st.one_of(st.none(), st.tuples(st.floats(-5000, 5000), st.floats(1, 10000))))
    if data_range is not None:
        data_range = (data_range[0], data_range[0] + data_range[1])
    return TransferFunction(points(1, 1), points(3, 0), data_range=data_range, name="h")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_tfs())
def test_random_valid_tfs_round_trip_through_every_writable_format(tf):
    for fmt in ("dvao", "paraview", "itf"):
        back = loads_tf(dumps_tf(tf, fmt), "itf" if fmt == "itf" else "dvao")
        np.testing.assert_allclose(back.lookup_table(), tf.lookup_table(), atol=1e-6, rtol=0)
        np.testing.assert_allclose(back.color_table(), tf.color_table(), atol=1e-6, rtol=0)


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=600), st.sampled_from(["dvao", "itf", "slicer-vp", "slicer-vp-json"]))
def test_random_bytes_give_a_tf_or_a_dvao_error(data, fmt):
    try:
        tf = loads_tf(data, fmt)
    except DvaoError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(tf, TransferFunction)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)


def _mutate_json(doc, data):
    """Replace one random node of a JSON document by a random value, or delete it."""
    doc = copy.deepcopy(doc)
    paths = []

    def walk(node, path):
        paths.append(path)
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, (*path, k))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, (*path, i))

    walk(doc, ())
    path = data.draw(st.sampled_from(paths[1:]))
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if data.draw(st.booleans()):
        parent[path[-1]] = data.draw(JSON_VALUES)
    else:
        del parent[path[-1]]
    return doc


VALID_JSON_DOCS = [
    json.loads(dumps_tf(example_tf((-1024.0, 3071.0)))),
    json.loads(dumps_tf(example_tf(), "paraview")),
    slicer_json(
        [(-1000, 0, 0.5, 0), (0, 0.5, 0.3, 0.4), (1000, 1, 0.5, 0)],
        [(-1000, [1, 0, 0]), (1000, [0, 0, 1])],
    ),
]


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(range(len(VALID_JSON_DOCS))), st.data())
def test_mutated_json_documents_give_a_tf_or_a_dvao_error(index, data):
    doc = _mutate_json(VALID_JSON_DOCS[index], data)
    try:
        tf = loads_tf(json.dumps(doc))
    except DvaoError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(tf, TransferFunction)


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from(
        [("itf", INVIWO_ITF), ("slicer-vp", SLICER_VP), ("itf", dumps_tf(example_tf(), "itf"))]
    ),
    st.data(),
)
def test_mutated_itf_and_vp_give_a_tf_or_a_dvao_error(item, data):
    fmt, text = item
    i = data.draw(st.integers(0, len(text)))
    j = data.draw(st.integers(i, min(len(text), i + 20)))
    text = text[:i] + data.draw(st.text(max_size=10)) + text[j:]
    try:
        tf = loads_tf(text, fmt)
    except DvaoError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(tf, TransferFunction)
