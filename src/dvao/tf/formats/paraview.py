"""dvao's native JSON, ParaView and VolView presets (:mod:`dvao.tf.formats`, "Native JSON"):
reading a preset or a list of them, writing one, and the JSON parse with ParaView's trailing
commas."""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.formats.common import (
    MAX_POINTS,
    ColorMap,
    check_unit_x,
    make_tf,
    numbers,
    own_range,
    pad_ends,
    parse_range,
    pick_preset,
    piecewise,
    preset_names,
    warn,
)
from dvao.tf.formats.slicer import read_slicer_json
from dvao.tf.transfer_function import TransferFunction


def tf_to_document(tf: TransferFunction, flavor: str = "dvao") -> dict[str, Any]:
    """One preset dict: native (``flavor="dvao"``) or plain ParaView (``"paraview"``)."""
    op, cp = tf.opacity_points, tf.color_points
    if flavor == "paraview":
        op, cp = pad_ends(op), pad_ends(cp)
    lo, hi = tf.data_range if tf.data_range is not None else (0.0, 1.0)

    def to_x(x: np.ndarray) -> list[float]:
        return (x * (hi - lo) + lo).tolist() if tf.data_range is not None else x.tolist()

    doc: dict[str, Any] = {"Name": tf.name or "dvao", "ColorSpace": "RGB"}
    if flavor == "dvao":
        doc["space"] = "data" if tf.data_range is not None else "normalized"
        doc["range"] = list(tf.data_range) if tf.data_range is not None else None
    elif flavor != "paraview":
        raise DvaoError(f"unknown JSON flavour {flavor!r}; use 'dvao' or 'paraview'")
    doc["Points"] = [v for x, o in zip(to_x(op[:, 0]), op[:, 1].tolist()) for v in (x, o, 0.5, 0.0)]
    if len(cp):
        doc["RGBPoints"] = [
            v for x, rgb in zip(to_x(cp[:, 0]), cp[:, 1:].tolist()) for v in (x, *rgb)
        ]
    if flavor == "dvao" and tf.meta:
        doc["dvao"] = tf.meta
    return doc


def tf_from_document(
    doc: Any, source: str = "transfer function", name: str | None = None
) -> TransferFunction:
    """A TF from a parsed JSON document: a native, ParaView or VolView preset (or a list of them;
    ``name`` picks one, else the first is used, with a warning when there are several) or a
    Slicer ``volumeProperties`` document."""
    if isinstance(doc, dict) and "volumeProperties" in doc:
        if name is not None:
            raise DvaoError(
                f"{source}: holds one Slicer volume property; there is no preset {name!r} to pick"
            )
        return read_slicer_json(doc, source)
    preset, notes = _select_preset(doc, name, source)
    if "Points" not in preset and "OpacityPoints" not in preset:
        label = preset.get("Name") if isinstance(preset.get("Name"), str) else ""
        if any(k in preset for k in ("RGBPoints", "IndexedColors")):
            raise DvaoError(
                f"{source}: {label or 'the preset'!r} is a colour map only (no opacity 'Points'); "
                "a transfer function needs an opacity too: give it one with `dvao tf convert TF "
                f"OUT --colors {source}:{label or 'NAME'}`"
            )
        raise DvaoError(f"{source}: the preset has no opacity 'Points'")
    p = _preset_parts(preset, source)
    tf = make_tf(
        p["op"], p["cp"], p["orange"], p["crange"], p["data_range"], p["name"], p["meta"], source
    )
    for note in notes + p["notes"]:
        warn(note)
    return tf


def colors_from_document(doc: Any, source: str = "colour map", name: str | None = None) -> ColorMap:
    """The colours of a ParaView / VolView / native preset (opacity, if any, is ignored)."""
    preset, notes = _select_preset(doc, name, source)
    p = _preset_parts(preset, source)
    if len(p["cp"]) == 0:
        raise DvaoError(f"{source}: {p['name'] or 'the preset'!r} holds no colours")
    op = np.array([[0.0, 1.0]])
    tf = make_tf(
        op, p["cp"], (0.0, 1.0), p["crange"], p["data_range"], p["name"], p["meta"], source
    )
    for note in notes + p["notes"]:
        warn(note)
    return ColorMap(tf.color_points, tf.data_range, tf.name, dict(tf.meta))


def _select_preset(doc: Any, name: str | None, source: str) -> tuple[dict, list[str]]:
    notes: list[str] = []
    if isinstance(doc, list):
        names = [p.get("Name") if isinstance(p, dict) else None for p in doc]
        doc, notes = pick_preset(doc, names, name, source)
    elif isinstance(doc, dict) and name is not None and doc.get("Name") != name:
        raise DvaoError(
            f"{source}: no preset named {name!r}; it holds {preset_names([doc], [doc.get('Name')])}"
        )
    if not isinstance(doc, dict):
        raise DvaoError(f"{source}: expected a preset object, got {type(doc).__name__}")
    return doc, notes


def _groups(doc: dict, key: str, width: int, what: str, source: str) -> np.ndarray:
    arr = numbers(doc[key], f"{source}: '{key}'")
    if len(arr) == 0 or len(arr) % width:
        raise DvaoError(f"{source}: '{key}' must hold groups of {width} numbers ({what})")
    return arr.reshape(-1, width)


def _preset_parts(doc: dict, source: str) -> dict[str, Any]:
    """Opacity and colour points of one preset, in the preset's units, and how they map to
    ``[0, 1]`` (``orange``, ``crange``: the ``x`` that become 0 and 1)."""
    name = doc.get("Name", "")
    name = name if isinstance(name, str) else str(name)
    meta = doc.get("dvao", {})
    if not isinstance(meta, dict):
        raise DvaoError(f"{source}: 'dvao' must be an object")
    meta = dict(meta)
    if "Points" in doc:
        pts = _groups(doc, "Points", 4, "x, opacity, midpoint, sharpness", source)
    elif "OpacityPoints" in doc:  # VolView / vtk.js: (x, opacity) pairs
        pairs = _groups(doc, "OpacityPoints", 2, "x, opacity", source)
        pts = np.column_stack([pairs, np.full(len(pairs), 0.5), np.zeros(len(pairs))])
    else:
        pts = None
    color_space = doc.get("ColorSpace", "RGB")
    if not isinstance(color_space, str):
        raise DvaoError(f"{source}: 'ColorSpace' must be a string")
    indexed = None
    if "RGBPoints" in doc and doc["RGBPoints"] != []:
        rgb = _groups(doc, "RGBPoints", 4, "x, r, g, b", source)
        if np.all(np.diff(rgb[:, 0]) >= 0):
            rgb = _drop_inner_repeats(rgb)
    elif "IndexedColors" in doc:  # categorical: N colours, shown as N equal steps
        indexed = _groups(doc, "IndexedColors", 3, "r, g, b", source)
        rgb = np.zeros((0, 4))
    else:
        rgb = np.zeros((0, 4))
    if pts is None and len(rgb) == 0 and indexed is None:
        raise DvaoError(
            f"{source}: the preset has neither opacity ('Points', 'OpacityPoints') nor colours "
            "('RGBPoints', 'IndexedColors')"
        )
    ox = pts[:, 0] if pts is not None else np.zeros(0)
    notes: list[str] = []
    space = doc.get("space")
    data_range = None
    if space is None:  # plain ParaView: Points and RGBPoints each map their own range onto [0, 1]
        if doc.get("AbsoluteRange") is True:  # vtk.js / VolView: absolute data values
            orange = crange = own_range(source, ox, rgb[:, 0])
            data_range = orange if orange[1] > orange[0] else None
            meta["paraview_range"] = list(orange)
            if "EffectiveRange" in doc:
                meta["effective_range"] = list(parse_range(doc["EffectiveRange"], source))
        else:
            orange = own_range(source, ox) if len(ox) else (0.0, 1.0)
            crange = own_range(source, rgb[:, 0]) if len(rgb) else (0.0, 1.0)
            if len(ox):
                meta["paraview_range"] = list(orange)
            if len(rgb):
                meta["paraview_color_range"] = list(crange)
    elif space == "normalized":
        if doc.get("range") is not None:
            meta["range"] = list(parse_range(doc["range"], source))
        orange = crange = (0.0, 1.0)
    elif space == "data":
        if doc.get("range") is None:
            raise DvaoError(f"{source}: 'space': 'data' needs 'range': [low, high]")
        orange = crange = data_range = parse_range(doc["range"], source)
    else:
        raise DvaoError(f"{source}: 'space' must be 'normalized' or 'data', got {space!r}")
    op = (
        piecewise(ox, pts[:, 1:2], pts[:, 2], pts[:, 3], source, "opacity")
        if pts is not None
        else None
    )
    if indexed is not None:
        cp = _indexed_points(indexed, source)
        crange = (0.0, 1.0)  # the steps cover the range as given
        if data_range is not None:  # ... which for a data-space preset is the data range
            cp = np.column_stack(
                [data_range[0] + cp[:, 0] * (data_range[1] - data_range[0]), cp[:, 1:]]
            )
            crange = data_range
        meta["indexed_colors"] = len(indexed)
    elif len(rgb):
        cp = piecewise(rgb[:, 0], rgb[:, 1:4], None, None, source, "colour")
        if color_space == "Step":  # VTK: the colour of the next point holds up to it
            cp = _step_points(rgb[:, 0], rgb[:, 1:4])
        elif color_space != "RGB":
            meta["paraview_color_space"] = color_space
            if len(np.unique(rgb[:, 1:4], axis=0)) > 1:
                label = f"{name!r}" if name else "the preset"
                notes.append(
                    f"{source}: {label} asks for {color_space} colour interpolation; dvao "
                    "interpolates colours in RGB between the preset's points"
                )
    else:
        cp = np.zeros((0, 4))
    if space == "normalized":
        check_unit_x(op if op is not None else np.zeros((0, 2)), cp, source)
    return {
        "op": op,
        "cp": cp,
        "orange": orange,
        "crange": crange,
        "data_range": data_range,
        "name": name,
        "meta": meta,
        "notes": notes,
    }


def _indexed_points(colors: np.ndarray, source: str) -> np.ndarray:
    """``N`` colours as ``N`` equal steps over ``[0, 1]`` (colour ``i`` on ``[i/N, (i+1)/N)``)."""
    if colors.min() < 0 or colors.max() > 1:
        raise DvaoError(f"{source}: 'IndexedColors' values must lie in [0, 1]")
    n = len(colors)
    if n > MAX_POINTS // 2:
        raise DvaoError(f"{source}: {n} indexed colours, over the limit of {MAX_POINTS // 2}")
    rows = [np.concatenate([[0.0], colors[0]])]
    for i in range(1, n):
        rows += [np.concatenate([[i / n], colors[i - 1]]), np.concatenate([[i / n], colors[i]])]
    rows.append(np.concatenate([[1.0], colors[-1]]))
    return np.array(rows)


def _step_points(x: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """VTK's ``Step`` colour space as points: between ``x[i]`` and ``x[i+1]`` the colour is that
    of point ``i + 1`` (a step at every point)."""
    n = len(x)
    rows = np.empty((2 * n - 1, 1 + vals.shape[1]))
    rows[0::2, 0], rows[0::2, 1:] = x, vals
    rows[1::2, 0], rows[1::2, 1:] = x[:-1], vals[1:]
    return _drop_inner_repeats(rows)


def _drop_inner_repeats(rows: np.ndarray) -> np.ndarray:
    """Of three or more points at one position keep the first and the last: VTK sorts such
    points and never interpolates between those in the middle (ParaView's "Muted Blue-Green"
    has four colours at 0.5)."""
    px = rows[:, 0]
    inner = np.zeros(len(rows), dtype=bool)
    inner[1:-1] = (px[1:-1] == px[:-2]) & (px[1:-1] == px[2:])
    return rows[~inner] if inner.any() else rows


# A string literal (kept) or a comma before a closing bracket (dropped).
_TRAILING_COMMA = re.compile(r'("(?:[^"\\]|\\.)*")|,(\s*[\]}])')


def parse_json(text: str, source: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        first = exc
    except ValueError as exc:
        raise DvaoError(f"{source}: malformed JSON ({exc})") from None
    # ParaView's reader accepts a trailing comma before ] or } (its own ColorMaps.json has one).
    relaxed = _TRAILING_COMMA.sub(lambda m: m.group(1) or m.group(2), text)
    if relaxed != text:
        try:
            return json.loads(relaxed)
        except ValueError:
            pass
    raise DvaoError(f"{source}: malformed JSON ({first.msg} at line {first.lineno})") from None
