"""3D Slicer volume properties (:mod:`dvao.tf.formats`): ``.vp``, ``.vp.json`` and
``presets.xml``, import only."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.formats.common import (
    make_tf,
    numbers,
    own_range,
    parse_xml,
    pick_preset,
    piecewise,
    warn,
)
from dvao.tf.transfer_function import TransferFunction


def read_vp(text: str, source: str) -> TransferFunction:
    # Layout written by Slicer's vtkMRMLVolumePropertyStorageNode (Slicer/Slicer,
    # Libs/MRML/Core/vtkMRMLVolumePropertyStorageNode.cxx): one value per line for
    # interpolation, shade, diffuse, ambient, specular, specular power; then the scalar opacity
    # "2N x y x y …", the gradient opacity (same form) and the colour "4N x r g b …".
    lines = text.splitlines()
    if len(lines) < 7:
        raise DvaoError(f"{source}: a Slicer .vp file needs at least 7 lines, got {len(lines)}")
    opacity = _vp_line(lines[6], 2, source, "scalar opacity")
    color = (
        _vp_line(lines[8], 4, source, "colour")
        if len(lines) > 8 and lines[8].strip()
        else np.zeros((0, 4))
    )
    if len(opacity) == 0:
        raise DvaoError(f"{source}: the scalar opacity has no points")
    if len(lines) > 7 and lines[7].strip():
        _warn_gradient(_vp_line(lines[7], 2, source, "gradient opacity"), source, "")
    return _absolute_tf(opacity[:, 0], opacity[:, 1:2], None, None, color, None, None, source, {})


def _warn_gradient(rows: np.ndarray, source: str, name: str) -> None:
    """One warning line when a gradient opacity that is not constant is dropped."""
    if len(rows) > 1 and np.ptp(rows[:, 1]) > 0:
        label = f"{name!r}: " if name else ""
        warn(
            f"{source}: {label}the gradient opacity (opacity by gradient magnitude) is not "
            "constant and is ignored; dvao uses the scalar opacity only"
        )


def read_slicer_xml(text: str, source: str, name: str | None) -> TransferFunction:
    # Slicer's presets.xml (Slicer/Slicer, Modules/Loadable/VolumeRendering/Resources/
    # presets.xml): <MRML> with <VolumeProperty name=… scalarOpacity="2N x y …"
    # gradientOpacity="…" colorTransfer="4N x r g b …" effectiveRange="lo hi"/>, the
    # attributes in the .vp line encoding.
    root = parse_xml(text, source)
    nodes = list(root.iter("VolumeProperty"))
    if not nodes:
        raise DvaoError(f"{source}: no <VolumeProperty> element (not a Slicer presets file)")
    node, notes = pick_preset(nodes, [n.get("name") for n in nodes], name, source)
    label = node.get("name") or ""
    where = f"{source}:{label}" if label else source
    if node.get("scalarOpacity") is None:
        raise DvaoError(f"{where}: the volume property has no scalarOpacity")
    opacity = _vp_line(node.get("scalarOpacity"), 2, where, "scalar opacity")
    if len(opacity) == 0:
        raise DvaoError(f"{where}: the scalar opacity has no points")
    color = _vp_line(node.get("colorTransfer", ""), 4, where, "colour")
    _warn_gradient(
        _vp_line(node.get("gradientOpacity", ""), 2, where, "gradient opacity"), source, label
    )
    meta: dict[str, Any] = {}
    try:  # informative only (Slicer's own CT-X-ray preset has "-250.0.0 1550.0")
        effective = [float(v) for v in node.get("effectiveRange", "").split()]
    except ValueError:
        effective = []
    if len(effective) == 2 and all(math.isfinite(v) for v in effective):
        meta["slicer_effective_range"] = effective
    tf = _absolute_tf(opacity[:, 0], opacity[:, 1:2], None, None, color, None, None, where, meta)
    tf.name = label
    for note in notes:
        warn(note)
    return tf


def _vp_line(line: str, width: int, source: str, what: str) -> np.ndarray:
    try:
        values = [float(v) for v in line.split()]
    except ValueError:
        raise DvaoError(f"{source}: the {what} line holds something other than numbers") from None
    if not values:
        return np.zeros((0, width))
    count = values[0]
    if (
        not math.isfinite(count)
        or count != int(count)
        or int(count) != len(values) - 1
        or count % width
    ):
        raise DvaoError(
            f"{source}: the {what} line must be a count then that many numbers ({width} per point)"
        )
    arr = np.array(values[1:], dtype=np.float64).reshape(-1, width)
    if not np.all(np.isfinite(arr)):
        raise DvaoError(f"{source}: the {what} line holds NaN or infinite numbers")
    return arr


def read_slicer_json(doc: dict, source: str) -> TransferFunction:
    # Slicer ≥ 5 volume-property JSON (Slicer/Slicer, Modules/Loadable/VolumeRendering/Resources/
    # Schema/volume-property-schema-v1.0.0.json): volumeProperties[0].components[0] holds
    # scalarOpacity.points [{x, y, midpoint, sharpness}] and rgbTransferFunction.points
    # [{x, color: [r, g, b], midpoint, sharpness}].
    try:
        props = doc["volumeProperties"]
        if not isinstance(props, list) or not props or not isinstance(props[0], dict):
            raise DvaoError(f"{source}: 'volumeProperties' must be a non-empty list of objects")
        comps = props[0].get("components")
        if not isinstance(comps, list) or not comps or not isinstance(comps[0], dict):
            raise DvaoError(f"{source}: the volume property has no components")
        comp = comps[0]
        opacity = _slicer_points(comp.get("scalarOpacity"), "y", source, "scalarOpacity")
        color = (
            _slicer_points(comp["rgbTransferFunction"], "color", source, "rgbTransferFunction")
            if comp.get("rgbTransferFunction") is not None
            else np.zeros((0, 6))
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise DvaoError(
            f"{source}: malformed Slicer volume property ({type(exc).__name__}: {exc})"
        ) from None
    if len(opacity) == 0:
        raise DvaoError(f"{source}: the scalar opacity has no points")
    meta = {}
    if "effectiveRange" in props[0]:
        meta["slicer_effective_range"] = props[0]["effectiveRange"]
    if comp.get("gradientOpacity") is not None:
        _warn_gradient(
            _slicer_points(comp["gradientOpacity"], "y", source, "gradientOpacity"), source, ""
        )
    return _absolute_tf(
        opacity[:, 0],
        opacity[:, 1:2],
        opacity[:, 2],
        opacity[:, 3],
        color[:, :4],
        color[:, 4] if len(color) else None,
        color[:, 5] if len(color) else None,
        source,
        meta,
    )


def _slicer_points(obj: Any, key: str, source: str, what: str) -> np.ndarray:
    """Rows ``(x, value…, midpoint, sharpness)`` from Slicer JSON points."""
    if not isinstance(obj, dict) or not isinstance(obj.get("points"), list):
        raise DvaoError(f"{source}: '{what}' must be an object with a 'points' list")
    width = 3 if key == "color" else 1
    rows = []
    for p in obj["points"]:
        if not isinstance(p, dict) or "x" not in p or key not in p:
            raise DvaoError(f"{source}: each '{what}' point must be an object with 'x' and '{key}'")
        value = p[key] if key == "color" else [p[key]]
        if not isinstance(value, list) or len(value) != width:
            raise DvaoError(
                f"{source}: '{what}' point '{key}' must be {'[r, g, b]' if width == 3 else 'a number'}"
            )
        row = [p["x"], *value, p.get("midpoint", 0.5), p.get("sharpness", 0.0)]
        rows.append(numbers(row, f"{source}: '{what}' point"))
    return np.array(rows) if rows else np.zeros((0, width + 3))


def _absolute_tf(ox, ov, om, osh, color, cm, csh, source, meta) -> TransferFunction:
    """A TF from absolute data-value points: own range → ``[0, 1]``, kept as ``data_range``."""
    op = piecewise(ox, ov, om, osh, source, "opacity")
    cp = (
        piecewise(color[:, 0], color[:, 1:4], cm, csh, source, "colour")
        if len(color)
        else np.zeros((0, 4))
    )
    lo, hi = own_range(source, ox, color[:, 0])
    return make_tf(op, cp, (lo, hi), (lo, hi), (lo, hi) if hi > lo else None, "", meta, source)
