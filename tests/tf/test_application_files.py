"""Every file in ``../shared/tf-files`` (TFs as ParaView, VolView, 3D Slicer and Inviwo ship them)
is read, or for a colour-only preset read as colours, and its numbers are checked against the file
as parsed here independently (json / ElementTree / split). Skipped when the folder is absent."""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.tf.formats import read_colors, read_tf

REPO = Path(__file__).resolve().parents[2]
SHARED_TF = Path(os.environ.get("DVAO_SHARED_TF", REPO.parent / "shared" / "tf-files"))

# Every file of the folder, each checked by the test named here.
COVERED = {
    "paraview/ColorMaps.json": "test_paraview_color_maps",
    "volview/MedicalColorPresets.json": "test_volview_medical_presets",
    "slicer/VolumeProperty.vp": "test_slicer_vp",
    "slicer/presets.xml": "test_slicer_presets_xml",
    "slicer/docs_example.vp.json": "test_slicer_vp_json",
    "inviwo/Accent_InviwoTreeData_d168881.itf": "test_inviwo_files",
    "inviwo/magma_WS2_onc_HEAD.itf": "test_inviwo_files",
    "inviwo/parula-like_WS3.itf": "test_inviwo_files",
    "inviwo/sky-like_WS3.itf": "test_inviwo_files",
    "inviwo/viridis_InviwoTreeData_ebd4df4.itf": "test_inviwo_files",
    "inviwo/viridis_WS2_23579f4.itf": "test_inviwo_files",
}


@pytest.fixture(scope="module")
def tf_files() -> Path:
    if not SHARED_TF.is_dir():
        pytest.skip(f"application TF folder {SHARED_TF} is absent")
    return SHARED_TF


def at_single_positions(x: np.ndarray, values: np.ndarray):
    """(x, value) pairs at positions that occur once (at a step the value is one-sided)."""
    ux, counts = np.unique(x, return_counts=True)
    once = set(ux[counts == 1].tolist())
    keep = np.array([v in once for v in x.tolist()])
    return x[keep], values[keep]


def test_every_file_is_covered(tf_files):
    present = {
        str(p.relative_to(tf_files))
        for p in tf_files.rglob("*")
        if p.is_file() and p.name not in ("README.md", "SHA256SUMS")
    }
    assert present == set(COVERED)


# ---------------------------------------------------------------- ParaView


def paraview_presets(path: Path) -> list[dict]:
    # The file has one trailing comma (accepted by ParaView's reader); json refuses it.
    text = path.read_text()
    with pytest.raises(json.JSONDecodeError):
        json.loads(text)
    return json.loads(re.sub(r",(\s*\])\s*$", r"\1", text))


def test_paraview_color_maps(tf_files, capsys):
    path = tf_files / "paraview" / "ColorMaps.json"
    presets = paraview_presets(path)
    assert len(presets) == 199
    # A TF needs an opacity: the colour-only presets are refused, saying what is missing.
    with pytest.raises(DvaoError, match=r"'Cool to Warm' is a colour map only .*--colors"):
        read_tf(path)
    seen: set[str] = set()
    indexed = steps = 0
    for preset in presets:
        name = preset["Name"]
        if name in seen:  # "Blues" twice: the first wins
            continue
        seen.add(name)
        cmap = read_colors(f"{path}:{name}")
        assert cmap.name == name and cmap.data_range is None
        if "RGBPoints" in preset:
            rgb = np.array(preset["RGBPoints"], dtype=float).reshape(-1, 4)
            lo, hi = rgb[:, 0].min(), rgb[:, 0].max()  # its own range ↦ [0, 1]
            t = (rgb[:, 0] - lo) / (hi - lo)
            if preset.get("ColorSpace") == "Step":
                steps += 1
                # VTK's Step: between two points the colour is the later point's.
                mid = (t[:-1] + t[1:]) / 2
                np.testing.assert_allclose(cmap.color(mid), rgb[1:, 1:], atol=1e-12)
            else:
                tx, vals = at_single_positions(t, rgb[:, 1:])
                np.testing.assert_allclose(cmap.color(tx), vals, atol=1e-12)
        else:
            indexed += 1
            colors = np.array(preset["IndexedColors"], dtype=float).reshape(-1, 3)
            n = len(colors)
            assert cmap.meta["indexed_colors"] == n
            np.testing.assert_allclose(cmap.color((np.arange(n) + 0.5) / n), colors, atol=1e-12)
    # 67 IndexedColors presets, one of them the second "Blues", which the first one hides.
    assert sum("IndexedColors" in p for p in presets) == 67
    assert len(seen) == 198 and indexed == 66 and steps == 10
    err = capsys.readouterr().err
    assert "2 presets are named 'Blues'; using the first" in err
    assert "asks for Lab colour interpolation; dvao interpolates colours in RGB" in err
    assert all(line.startswith("dvao: warning: ") for line in err.splitlines())


# ---------------------------------------------------------------- VolView


def test_volview_medical_presets(tf_files, capsys):
    path = tf_files / "volview" / "MedicalColorPresets.json"
    presets = json.loads(path.read_text())
    assert len(presets) == 30
    with_opacity = 0
    for preset in presets:
        name = preset["Name"]
        rgb = np.array(preset["RGBPoints"], dtype=float).reshape(-1, 4)
        if "OpacityPoints" not in preset:  # 2hot, Blue to Red Rainbow: colour maps
            with pytest.raises(DvaoError, match="colour map only"):
                read_tf(f"{path}:{name}")
            cmap = read_colors(f"{path}:{name}")
            t = (rgb[:, 0] - rgb[:, 0].min()) / np.ptp(rgb[:, 0])
            np.testing.assert_allclose(cmap.color(t), rgb[:, 1:], atol=1e-12)
            continue
        with_opacity += 1
        assert preset["AbsoluteRange"] is True
        op = np.array(preset["OpacityPoints"], dtype=float).reshape(-1, 2)
        tf = read_tf(f"{path}:{name}")
        lo = min(op[:, 0].min(), rgb[:, 0].min())
        hi = max(op[:, 0].max(), rgb[:, 0].max())
        assert tf.name == name and tf.data_range == (lo, hi)  # data values (HU)
        assert tf.meta["effective_range"] == preset["EffectiveRange"]
        # Re-expressed on a CT window, each point keeps its opacity at its HU value.
        ct = tf.to_normalized(-1024.0, 3071.0)
        x, vals = at_single_positions(op[:, 0], op[:, 1])
        inside = (x >= -1024) & (x <= 3071)
        np.testing.assert_allclose(ct.opacity((x[inside] + 1024) / 4095), vals[inside], atol=1e-9)
        x, vals = at_single_positions(rgb[:, 0], rgb[:, 1:])
        np.testing.assert_allclose(tf.color((x - lo) / (hi - lo)), vals, atol=1e-9)
    assert with_opacity == 28
    err = capsys.readouterr().err
    assert "Lab colour interpolation" in err  # 2hot


# ---------------------------------------------------------------- 3D Slicer


def vp_pairs(text: str, width: int) -> np.ndarray:
    values = [float(v) for v in text.split()]
    assert values[0] == len(values) - 1
    return np.array(values[1:]).reshape(-1, width)


def check_absolute(tf, opacity: np.ndarray, color: np.ndarray) -> None:
    lo = min(opacity[:, 0].min(), color[:, 0].min())
    hi = max(opacity[:, 0].max(), color[:, 0].max())
    assert tf.data_range == (lo, hi)
    x, vals = at_single_positions(opacity[:, 0], opacity[:, 1])
    np.testing.assert_allclose(tf.opacity((x - lo) / (hi - lo)), vals, atol=1e-9)
    x, vals = at_single_positions(color[:, 0], color[:, 1:])
    np.testing.assert_allclose(tf.color((x - lo) / (hi - lo)), vals, atol=1e-9)


def test_slicer_vp(tf_files, capsys):
    path = tf_files / "slicer" / "VolumeProperty.vp"
    lines = path.read_text().splitlines()
    tf = read_tf(path)
    check_absolute(tf, vp_pairs(lines[6], 2), vp_pairs(lines[8], 4))
    assert capsys.readouterr().err == ""  # its gradient opacity is constant (1)


def test_slicer_presets_xml(tf_files, capsys):
    path = tf_files / "slicer" / "presets.xml"
    nodes = ET.parse(path).getroot().findall("VolumeProperty")
    assert len(nodes) == 31
    warned = []
    for node in nodes:
        name = node.get("name")
        tf = read_tf(f"{path}:{name}")
        assert tf.name == name
        check_absolute(
            tf, vp_pairs(node.get("scalarOpacity"), 2), vp_pairs(node.get("colorTransfer"), 4)
        )
        if name == "CT-X-ray":  # its effectiveRange is "-250.0.0 1550.0": not kept
            assert "slicer_effective_range" not in tf.meta
        else:
            assert tf.meta["slicer_effective_range"] == [
                float(v) for v in node.get("effectiveRange").split()
            ]
        if "gradient opacity" in capsys.readouterr().err:
            warned.append(name)
    # Exactly the presets whose gradient opacity is not constant say it is ignored.
    varying = [n.get("name") for n in nodes if np.ptp(vp_pairs(n.get("gradientOpacity"), 2)[:, 1])]
    assert warned == varying and "uCT-Skull" in varying and len(varying) == 2


def test_slicer_vp_json(tf_files, capsys):
    path = tf_files / "slicer" / "docs_example.vp.json"
    comp = json.loads(path.read_text())["volumeProperties"][0]["components"][0]
    opacity = np.array([[p["x"], p["y"]] for p in comp["scalarOpacity"]["points"]])
    color = np.array([[p["x"], *p["color"]] for p in comp["rgbTransferFunction"]["points"]])
    tf = read_tf(path)
    check_absolute(tf, opacity, color)
    assert tf.meta["slicer_effective_range"] == [0.0, 220.0]
    assert capsys.readouterr().err == ""  # gradient opacity 1 everywhere: nothing dropped


# ---------------------------------------------------------------- Inviwo


@pytest.mark.parametrize(
    "name", sorted(k.split("/")[1] for k in COVERED if k.startswith("inviwo/"))
)
def test_inviwo_files(tf_files, name):
    path = tf_files / "inviwo" / name
    root = ET.parse(path).getroot()
    points = root.find("Points")
    points = root.find("dataPoints") if points is None else points
    rows = []
    for p in points:
        pos, rgba = p.find("pos"), p.find("rgba")
        x = float(pos.get("content") if pos.get("content") is not None else pos.get("x"))
        rows.append([x] + [float(rgba.get(k)) for k in "xyzw"])
    rows = np.array(rows)
    assert len(rows) in (2, 15, 256, 257) and np.all(np.diff(rows[:, 0]) >= 0)
    tf = read_tf(path)
    assert tf.data_range is None  # relative (type 0 or none): positions in [0, 1]
    x, vals = at_single_positions(rows[:, 0], rows[:, 1:])
    np.testing.assert_allclose(tf.opacity(x), vals[:, 3], atol=1e-9)
    np.testing.assert_allclose(tf.color(x), vals[:, :3], atol=1e-9)
