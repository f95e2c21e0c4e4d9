"""Transfer-function files: dvao's native JSON (ParaView-compatible), ParaView presets, Inviwo
``.itf`` and 3D Slicer ``.vp`` / ``.vp.json``.

Formats (chosen by file name, or ``format=``)

======================  ==========  =================  ===================================
format                  extension   read / write       x values in the file
======================  ==========  =================  ===================================
``dvao`` (native)       ``.json``   read, write        ``space`` says (below)
``paraview``            ``.json``   read, write        data values; own range ↦ [0, 1]
``itf`` (Inviwo)        ``.itf``    read, write        relative [0, 1] (or absolute data)
``slicer-vp``           ``.vp``     read               data values (e.g. HU)
``slicer-vp-json``      ``.vp.json``  read             data values (e.g. HU)
======================  ==========  =================  ===================================

A ``.json`` file is recognised by content: a Slicer document has ``volumeProperties``; a preset
with the key ``space`` is native; any other preset is a plain ParaView preset.

Native JSON is a ParaView colour-map preset list with one entry (ParaView's *Import Presets*
reads it and ignores the extra keys)::

    [{"Name": "...", "ColorSpace": "RGB",
      "Points": [x, opacity, 0.5, 0.0, ...], "RGBPoints": [x, r, g, b, ...],
      "space": "normalized" | "data", "range": [low, high] | null, "dvao": {...meta...}}]

The exact rule. With ``"space": "normalized"`` the ``x`` are normalised intensities in
``[0, 1]`` and the TF applies to any normalised volume as it is (no ``data_range``); a
``range`` there is only informative and is kept as ``meta["range"]``. With ``"space": "data"``
the ``x`` are data values,
``range = [low, high]`` is required, and reading maps ``x ↦ (x − low) / (high − low)`` and sets
``data_range = (low, high)``, so that :meth:`TransferFunction.to_normalized` can re-express the
TF on another volume's normalisation. Points that map outside ``[0, 1]`` are cut at 0 and 1
with the TF's exact values there (end values hold beyond the last point, as everywhere).
Writing uses ``"data"`` when the TF has a ``data_range`` and ``"normalized"`` otherwise;
``dvao`` holds ``tf.meta`` (provenance, e.g. the random generator's seed).

Plain ParaView presets and Slicer files carry data values without a stated normalisation. For
ParaView, the preset's own ``x`` range (min and max over ``Points`` and ``RGBPoints``) is
taken to map onto the volume's normalised range ``[0, 1]`` (what ParaView does when it applies
a preset to data), so the TF has no ``data_range``; a preset marked ``"AbsoluteRange": true``
(vtk.js medical presets) holds absolute data values and is treated like Slicer's. Slicer TFs
are absolute data values (HU for CT presets): their own range becomes ``data_range``, so
consumers re-express them on the volume's normalisation. Inviwo ``type`` 0 (relative) positions are normalised already;
``type`` 1 (absolute) positions are data values, treated like Slicer's. Inviwo's
``maskMin``/``maskMax`` zero the opacity outside the mask on import.

Non-linear segments. ParaView and Slicer points carry VTK's ``midpoint`` and ``sharpness``
(``vtkPiecewiseFunction``). ``(0.5, 0)`` is linear. A segment with sharpness < 0.01 is linear
with a kink at its midpoint: imported exactly as one extra point. Any other segment is sampled
with VTK's formula (midpoint shift, power squeeze ``1 + 10·sharpness``, Hermite with tangent
``(1 − sharpness)·slope``, clamped to the segment's end values) at
:data:`SEGMENT_SAMPLES` = 256 evenly spaced points per segment. Export always writes
``(0.5, 0)``: dvao TFs are piecewise linear.

Exports to ParaView and Inviwo also write points at ``x = 0`` and ``x = 1`` (with the end
values) so that the preset's own range is the full range and re-import is exact. Inviwo stores
one RGBA list: the writer emits the union of the opacity and colour positions (twice at a step).

Bad input (malformed JSON or XML, missing keys, wrong types, NaN, unsorted points, values
outside ``[0, 1]``, files over :data:`MAX_BYTES`) raises :class:`DvaoError` with one line.
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from dvao.atomic import atomic_write_text
from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction

READ_FORMATS = ("dvao", "paraview", "itf", "slicer-vp", "slicer-vp-json")
WRITE_FORMATS = ("dvao", "paraview", "itf")
SEGMENT_SAMPLES = 256
"""Samples per non-linear (midpoint/sharpness) segment on import."""
MAX_BYTES = 64 * 1024 * 1024
"""Larger TF files are refused."""

# ---------------------------------------------------------------- public API


def format_for_path(path: str | os.PathLike, writing: bool = False) -> str:
    """The format implied by a file name (``.json`` → ``dvao``, which also reads ParaView/Slicer)."""
    name = Path(path).name.lower()
    if name.endswith(".vp.json"):
        fmt = "slicer-vp-json"
    elif name.endswith(".vp"):
        fmt = "slicer-vp"
    elif name.endswith(".itf"):
        fmt = "itf"
    elif name.endswith(".json"):
        fmt = "dvao"
    else:
        raise DvaoError(
            f"cannot tell the transfer-function format of {Path(path).name!r}: use .json (dvao / "
            "ParaView), .itf (Inviwo), or .vp / .vp.json (3D Slicer, import only)"
        )
    if writing and fmt not in WRITE_FORMATS:
        raise DvaoError(
            f"{Path(path).name}: 3D Slicer volume properties can only be imported; "
            "write .json (dvao / ParaView) or .itf (Inviwo)"
        )
    return fmt


def read_tf(path: str | os.PathLike, format: str | None = None) -> TransferFunction:
    """Read a TF file (format by extension unless given; see the module docstring)."""
    path = Path(path)
    fmt = format or format_for_path(path)
    if fmt not in READ_FORMATS:
        raise DvaoError(
            f"unknown transfer-function format {fmt!r}; one of {', '.join(READ_FORMATS)}"
        )
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DvaoError(f"no such transfer-function file: {path}") from None
    except OSError as exc:
        raise DvaoError(f"cannot read {path}: {exc.strerror or exc}") from None
    if size > MAX_BYTES:
        raise DvaoError(
            f"{path.name} is {size} bytes; a transfer function over {MAX_BYTES} bytes is refused"
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DvaoError(f"cannot read {path}: {exc.strerror or exc}") from None
    return loads_tf(data, fmt, source=path.name)


def write_tf(tf: TransferFunction, path: str | os.PathLike, format: str | None = None) -> None:
    """Write ``tf`` atomically (``.json`` → native dvao, ``.itf`` → Inviwo; ``format="paraview"``
    writes a plain ParaView preset)."""
    implied = format_for_path(path, writing=True)
    fmt = format or implied
    if (fmt == "itf") != (implied == "itf"):
        raise DvaoError(
            f"{Path(path).name}: format {fmt!r} does not match the extension "
            "(.json for dvao / paraview, .itf for itf)"
        )
    atomic_write_text(path, dumps_tf(tf, fmt))


def loads_tf(
    data: bytes | str, format: str = "dvao", source: str = "transfer function"
) -> TransferFunction:
    """Parse a TF document held in memory (``format`` as in :func:`read_tf`; ``dvao`` and
    ``paraview`` both accept any ``.json`` document)."""
    if len(data) > MAX_BYTES:
        raise DvaoError(f"{source}: over {MAX_BYTES} bytes; refused")
    if isinstance(data, bytes):
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise DvaoError(f"{source}: not UTF-8 text") from None
    else:
        text = data
    try:
        if format in ("dvao", "paraview", "slicer-vp-json"):
            return tf_from_document(_parse_json(text, source), source)
        if format == "itf":
            return _read_itf(text, source)
        if format == "slicer-vp":
            return _read_vp(text, source)
    except RecursionError:
        raise DvaoError(f"{source}: nested too deeply") from None
    raise DvaoError(
        f"unknown transfer-function format {format!r}; one of {', '.join(READ_FORMATS)}"
    )


def dumps_tf(tf: TransferFunction, format: str = "dvao") -> str:
    """Serialise ``tf`` as ``dvao`` JSON, a plain ``paraview`` preset or an Inviwo ``itf``."""
    if format in ("dvao", "paraview"):  # one key per line, point lists on one line
        doc = tf_to_document(tf, format)
        items = (
            f"  {json.dumps(k)}: {json.dumps(v, default=_json_default)}" for k, v in doc.items()
        )
        return "[\n {\n" + ",\n".join(items) + "\n }\n]\n"
    if format == "itf":
        return _write_itf(tf)
    if format in ("slicer-vp", "slicer-vp-json"):
        raise DvaoError("3D Slicer volume properties can only be imported; write dvao JSON or .itf")
    raise DvaoError(
        f"unknown transfer-function format {format!r}; one of {', '.join(WRITE_FORMATS)}"
    )


def tf_to_document(tf: TransferFunction, flavor: str = "dvao") -> dict[str, Any]:
    """One preset dict: native (``flavor="dvao"``) or plain ParaView (``"paraview"``)."""
    op, cp = tf.opacity_points, tf.color_points
    if flavor == "paraview":
        op, cp = _pad_ends(op), _pad_ends(cp)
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


def tf_from_document(doc: Any, source: str = "transfer function") -> TransferFunction:
    """A TF from a parsed JSON document: a native or ParaView preset (or a list of them; the
    first is used) or a Slicer ``volumeProperties`` document."""
    if isinstance(doc, dict) and "volumeProperties" in doc:
        return _read_slicer_json(doc, source)
    if isinstance(doc, list):
        if not doc:
            raise DvaoError(f"{source}: empty preset list")
        doc = doc[0]
    if not isinstance(doc, dict):
        raise DvaoError(f"{source}: expected a preset object, got {type(doc).__name__}")
    if "Points" not in doc:
        raise DvaoError(
            f"{source}: the preset has no opacity 'Points' (a colour map alone is not a TF)"
        )
    pts = _numbers(doc["Points"], f"{source}: 'Points'")
    if len(pts) == 0 or len(pts) % 4:
        raise DvaoError(
            f"{source}: 'Points' must hold groups of 4 numbers (x, opacity, midpoint, sharpness)"
        )
    pts = pts.reshape(-1, 4)
    rgb = _numbers(doc.get("RGBPoints", []), f"{source}: 'RGBPoints'")
    if len(rgb) % 4:
        raise DvaoError(f"{source}: 'RGBPoints' must hold groups of 4 numbers (x, r, g, b)")
    rgb = rgb.reshape(-1, 4)
    name = doc.get("Name", "")
    name = name if isinstance(name, str) else str(name)
    meta = doc.get("dvao", {})
    if not isinstance(meta, dict):
        raise DvaoError(f"{source}: 'dvao' must be an object")
    meta = dict(meta)
    space = doc.get("space")
    if space is None:  # plain ParaView: the own range maps onto [0, 1]
        lo, hi = _own_range(pts[:, 0], rgb[:, 0])
        meta["paraview_range"] = [lo, hi]
        # "AbsoluteRange": true (vtk.js medical presets) means the x are absolute data values.
        data_range = (lo, hi) if doc.get("AbsoluteRange") is True and hi > lo else None
    elif space == "normalized":
        if doc.get("range") is not None:
            meta["range"] = list(_range(doc["range"], source))
        data_range, lo, hi = None, 0.0, 1.0
    elif space == "data":
        if doc.get("range") is None:
            raise DvaoError(f"{source}: 'space': 'data' needs 'range': [low, high]")
        lo, hi = data_range = _range(doc["range"], source)
    else:
        raise DvaoError(f"{source}: 'space' must be 'normalized' or 'data', got {space!r}")
    color_space = doc.get("ColorSpace", "RGB")
    if color_space != "RGB":
        meta["paraview_color_space"] = str(color_space)  # colours are interpolated in RGB
    op = _piecewise(pts[:, 0], pts[:, 1:2], pts[:, 2], pts[:, 3], source, "opacity")
    cp = (
        _piecewise(rgb[:, 0], rgb[:, 1:4], None, None, source, "colour")
        if len(rgb)
        else np.zeros((0, 4))
    )
    if space == "normalized":
        _check_unit_x(op, cp, source)
    return _make_tf(op, cp, lo, hi, data_range, name, meta, source)


# ---------------------------------------------------------------- piecewise helpers


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple | set):
        return list(o)
    return str(o)


def _parse_json(text: str, source: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DvaoError(f"{source}: malformed JSON ({exc.msg} at line {exc.lineno})") from None
    except ValueError as exc:
        raise DvaoError(f"{source}: malformed JSON ({exc})") from None


def _numbers(value: Any, what: str) -> np.ndarray:
    if not isinstance(value, list):
        raise DvaoError(f"{what} must be a list of numbers, got {type(value).__name__}")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise DvaoError(f"{what} must hold only numbers")
    try:
        arr = np.array(value, dtype=np.float64)
    except (OverflowError, ValueError):
        raise DvaoError(f"{what} holds a number too large for float64") from None
    if not np.all(np.isfinite(arr)):
        raise DvaoError(f"{what} holds NaN or infinite numbers")
    return arr


def _range(value: Any, source: str) -> tuple[float, float]:
    arr = _numbers(value, f"{source}: 'range'")
    if len(arr) != 2 or not arr[1] > arr[0]:
        raise DvaoError(f"{source}: 'range' must be [low, high] with low < high")
    return float(arr[0]), float(arr[1])


def _own_range(*xs: np.ndarray) -> tuple[float, float]:
    allx = np.concatenate([x for x in xs if len(x)])
    return float(allx.min()), float(allx.max())


def _vtk_weight(t: np.ndarray, midpoint: float, sharpness: float) -> np.ndarray:
    """Fraction of the way from y1 to y2 at relative position ``t`` in a VTK segment."""
    m = min(max(midpoint, 1e-5), 1 - 1e-5)
    s = np.where(t < m, 0.5 * t / m, 0.5 + 0.5 * (t - m) / (1.0 - m))
    p = 1.0 + 10.0 * sharpness
    s = np.where(s < 0.5, 0.5 * (2 * s) ** p, np.where(s > 0.5, 1.0 - 0.5 * (2 * (1 - s)) ** p, s))
    ss, sss = s * s, s * s * s
    h2, h3, h4 = -2 * sss + 3 * ss, sss - 2 * ss + s, sss - ss
    return np.clip(h2 + (1.0 - sharpness) * (h3 + h4), 0.0, 1.0)


def _piecewise(x, vals, mid, sharp, source: str, what: str) -> np.ndarray:
    """Validated ``(n, 1 + c)`` points, non-linear VTK segments expanded into linear pieces."""
    if np.any(np.diff(x) < 0):
        raise DvaoError(f"{source}: {what} point positions are not sorted in increasing order")
    if np.any(x[2:] == x[:-2]):
        raise DvaoError(f"{source}: {what} points repeat one position more than twice")
    if vals.min() < 0 or vals.max() > 1:
        raise DvaoError(
            f"{source}: {what} values must lie in [0, 1], got {vals.min():.6g} … {vals.max():.6g}"
        )
    if mid is not None and (mid.min() < 0 or mid.max() > 1 or sharp.min() < 0 or sharp.max() > 1):
        raise DvaoError(f"{source}: {what} midpoint and sharpness must lie in [0, 1]")
    rows = [np.column_stack([x[:1], vals[:1]])]
    for i in range(len(x) - 1):
        x1, x2, y1, y2 = x[i], x[i + 1], vals[i], vals[i + 1]
        m, s = (0.5, 0.0) if mid is None else (float(mid[i]), float(sharp[i]))
        if x2 > x1 and not (m == 0.5 and s == 0.0) and np.any(y1 != y2):
            if s < 0.01:  # linear with a kink at the midpoint: exact
                t = np.array([min(max(m, 1e-5), 1 - 1e-5)])
                w = np.array([0.5])
            else:
                t = np.linspace(0.0, 1.0, SEGMENT_SAMPLES + 1)[1:-1]
                w = _vtk_weight(t, m, s)
            rows.append(np.column_stack([x1 + t * (x2 - x1), y1 + w[:, None] * (y2 - y1)]))
        rows.append(np.column_stack([[x2], vals[i + 1 : i + 2]]))
    return np.concatenate(rows)


def _limits(points: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray]:
    """Values just left and just right of ``x`` (they differ at a step)."""
    px = points[:, 0]
    first = int(np.searchsorted(px, x, "left"))
    last = int(np.searchsorted(px, x, "right")) - 1
    if first <= last:  # x is a point position
        return points[first, 1:], points[last, 1:]
    if first == 0:
        return points[0, 1:], points[0, 1:]
    if first >= len(px):
        return points[-1, 1:], points[-1, 1:]
    x1, x2 = px[first - 1], px[first]
    v = points[first - 1, 1:] + (x - x1) / (x2 - x1) * (points[first, 1:] - points[first - 1, 1:])
    return v, v


def _clip_unit(points: np.ndarray) -> np.ndarray:
    """Cut points to ``0 ≤ x ≤ 1`` keeping the exact values at 0 and 1."""
    if len(points) == 0:
        return points
    px = points[:, 0]
    if px[0] >= 0 and px[-1] <= 1:
        return points
    if px[-1] <= 0:  # the whole TF lies left of 0: its last value holds on [0, 1]
        return np.concatenate([[0.0], points[-1, 1:]])[None]
    if px[0] >= 1:
        return np.concatenate([[0.0], points[0, 1:]])[None]
    keep = np.ones(len(px), dtype=bool)
    rows = []
    if px[0] < 0:
        keep &= px > 0
        rows.append(np.concatenate([[0.0], _limits(points, 0.0)[1]]))
    rows += list(points[keep & (px <= 1)] if px[-1] <= 1 else points[keep & (px < 1)])
    if px[-1] > 1:
        rows.append(np.concatenate([[1.0], _limits(points, 1.0)[0]]))
    return np.array(rows)


def _pad_ends(points: np.ndarray) -> np.ndarray:
    """Add points at x = 0 and x = 1 with the end values (no change to the function)."""
    if len(points) == 0:
        return points
    rows = [points]
    if points[0, 0] > 0:
        rows.insert(0, np.concatenate([[0.0], points[0, 1:]])[None])
    if points[-1, 0] < 1:
        rows.append(np.concatenate([[1.0], points[-1, 1:]])[None])
    return np.concatenate(rows)


def _check_unit_x(op: np.ndarray, cp: np.ndarray, source: str) -> None:
    for pts, what in ((op, "opacity"), (cp, "colour")):
        if len(pts) and (pts[0, 0] < 0 or pts[-1, 0] > 1):
            raise DvaoError(
                f"{source}: {what} positions must lie in [0, 1] for 'space': 'normalized', got "
                f"{pts[0, 0]:.6g} … {pts[-1, 0]:.6g}"
            )


def _make_tf(op, cp, lo, hi, data_range, name, meta, source) -> TransferFunction:
    """Map ``x`` from ``[lo, hi]`` to ``[0, 1]``, cut there, build the TF (errors → one line)."""
    if hi > lo:
        op = np.column_stack([(op[:, 0] - lo) / (hi - lo), op[:, 1:]])
        cp = np.column_stack([(cp[:, 0] - lo) / (hi - lo), cp[:, 1:]]) if len(cp) else cp
        op, cp = _clip_unit(op), _clip_unit(cp)
    else:  # all points at one position: a constant TF
        op = np.concatenate([[0.0], op[-1, 1:]])[None]
        cp = np.concatenate([[0.0], cp[-1, 1:]])[None] if len(cp) else cp
    try:
        return TransferFunction(op, cp, data_range=data_range, name=name, meta=meta)
    except DvaoError as exc:
        raise DvaoError(f"{source}: {exc}") from None


# ---------------------------------------------------------------- Inviwo


def _read_itf(text: str, source: str) -> TransferFunction:
    # Format of Inviwo's TransferFunction::serialize (inviwo/inviwo,
    # src/core/datastructures/transferfunction.cpp and tfprimitive.cpp): <InviwoWorkspace>
    # with <maskMin content=…/>, <maskMax content=…/>, <type content="0|1"/> (relative,
    # absolute) and <Points><Point><pos content=…/><rgba x= y= z= w=/></Point>…</Points>
    # (newer versions name them TFPrimitives/TFPrimitive).
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise DvaoError(f"{source}: XML with a DOCTYPE or entities is refused")
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, ValueError) as exc:
        raise DvaoError(f"{source}: malformed XML ({exc})") from None
    try:
        # Older Inviwo (<InviwoTreeData>) used <dataPoints><point><pos x=… y=…/>.
        container = next(
            (
                c
                for c in (root.find(t) for t in ("Points", "TFPrimitives", "dataPoints"))
                if c is not None
            ),
            None,
        )
        if container is None:
            raise DvaoError(f"{source}: no <Points> element (not an Inviwo transfer function)")
        rows = []
        for point in container:
            pos, rgba = point.find("pos"), point.find("rgba")
            if pos is None or rgba is None:
                raise DvaoError(f"{source}: a <{point.tag}> lacks <pos> or <rgba>")
            key = "content" if pos.get("content") is not None or pos.get("x") is None else "x"
            rows.append(
                [_xml_float(pos, key, source)]
                + [_xml_float(rgba, k, source) for k in ("x", "y", "z", "w")]
            )
        if not rows:
            raise DvaoError(f"{source}: the transfer function has no points")
        kind = _xml_setting(root, "type", 0.0, source)
        # Missing mask elements mean no mask (in either type's units).
        mask = (
            _xml_setting(root, "maskMin", -math.inf, source),
            _xml_setting(root, "maskMax", math.inf, source),
        )
    except DvaoError:
        raise
    except (TypeError, ValueError, AttributeError) as exc:
        raise DvaoError(f"{source}: malformed Inviwo transfer function ({exc})") from None
    arr = np.array(rows, dtype=np.float64)
    x = arr[:, 0]
    op = _piecewise(x, arr[:, 4:5], None, None, source, "opacity")
    cp = _piecewise(x, arr[:, 1:4], None, None, source, "colour")
    meta: dict[str, Any] = {}
    if kind == 1.0:  # absolute: data values, own range
        lo, hi = _own_range(x)
        data_range = (lo, hi) if hi > lo else None
    elif kind == 0.0:
        lo, hi, data_range = 0.0, 1.0, None
        _check_unit_x(op, cp, source)
    else:
        raise DvaoError(f"{source}: <type> must be 0 (relative) or 1 (absolute), got {kind:g}")
    tf = _make_tf(op, cp, lo, hi, data_range, "", meta, source)
    if hi > lo:
        mask = tuple(float(np.clip((m - lo) / (hi - lo), -1.0, 2.0)) for m in mask)
    if mask[0] > 0.0 or mask[1] < 1.0:  # Inviwo zeroes the opacity outside the mask
        tf = _apply_mask(tf, *mask, source)
    return tf


def _xml_float(el: ET.Element, key: str, source: str) -> float:
    raw = el.get(key)
    if raw is None:
        raise DvaoError(f"{source}: <{el.tag}> lacks the attribute {key!r}")
    try:
        v = float(raw)
    except ValueError:
        raise DvaoError(f"{source}: <{el.tag} {key}={raw!r}> is not a number") from None
    if not math.isfinite(v):
        raise DvaoError(f"{source}: <{el.tag} {key}={raw!r}> is not finite")
    return v


def _xml_setting(root: ET.Element, tag: str, default: float, source: str) -> float:
    el = root.find(tag)
    return default if el is None else _xml_float(el, "content", source)


def _apply_mask(tf: TransferFunction, lo: float, hi: float, source: str) -> TransferFunction:
    """Zero the opacity outside ``[lo, hi]`` (Inviwo's mask), with steps at its ends."""
    lo, hi = max(lo, 0.0), min(hi, 1.0)
    if not lo < hi:
        raise DvaoError(f"{source}: the mask [{lo:g}, {hi:g}] is empty")
    op = tf.opacity_points
    inner = op[(op[:, 0] > lo) & (op[:, 0] < hi)]
    rows = []
    if lo > 0:
        rows += [[lo, 0.0], [lo, float(_limits(op, lo)[1][0])]]
    else:
        rows += [[0.0, float(_limits(op, 0.0)[1][0])]]
    rows += inner.tolist()
    if hi < 1:
        rows += [[hi, float(_limits(op, hi)[0][0])], [hi, 0.0]]
    else:
        rows += [[1.0, float(_limits(op, 1.0)[0][0])]]
    meta = {**tf.meta, "inviwo_mask": [lo, hi]}
    return TransferFunction(np.array(rows), tf.color_points, tf.data_range, tf.name, meta)


def _write_itf(tf: TransferFunction) -> str:
    op = _pad_ends(tf.opacity_points)
    cp = (
        _pad_ends(tf.color_points)
        if len(tf.color_points)
        else np.array([[0.0, 1, 1, 1], [1.0, 1, 1, 1]])
    )
    lines = [
        '<?xml version="1.0" ?>',
        '<InviwoWorkspace version="2">',
        '    <maskMin content="0" />',
        '    <maskMax content="1" />',
        '    <type content="0" />',
        "    <Points>",
    ]
    for x in np.unique(np.concatenate([op[:, 0], cp[:, 0]])):
        (ol, orr), (cl, cr) = _limits(op, x), _limits(cp, x)
        values = (
            [(cl, ol)]
            if np.array_equal(ol, orr) and np.array_equal(cl, cr)
            else [(cl, ol), (cr, orr)]
        )
        for rgb, o in values:
            lines += [
                "        <Point>",
                f'            <pos content="{float(x)!r}" />',
                '            <rgba x="{!r}" y="{!r}" z="{!r}" w="{!r}" />'.format(
                    *(float(v) for v in rgb), float(o[0])
                ),
                "        </Point>",
            ]
    lines += ["    </Points>", "</InviwoWorkspace>", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- 3D Slicer


def _read_vp(text: str, source: str) -> TransferFunction:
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
    return _absolute_tf(opacity[:, 0], opacity[:, 1:2], None, None, color, None, None, source, {})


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


def _read_slicer_json(doc: dict, source: str) -> TransferFunction:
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
        rows.append(_numbers(row, f"{source}: '{what}' point"))
    return np.array(rows) if rows else np.zeros((0, width + 3))


def _absolute_tf(ox, ov, om, osh, color, cm, csh, source, meta) -> TransferFunction:
    """A TF from absolute data-value points: own range → ``[0, 1]``, kept as ``data_range``."""
    op = _piecewise(ox, ov, om, osh, source, "opacity")
    cp = (
        _piecewise(color[:, 0], color[:, 1:4], cm, csh, source, "colour")
        if len(color)
        else np.zeros((0, 4))
    )
    lo, hi = _own_range(ox, color[:, 0])
    return _make_tf(op, cp, lo, hi, (lo, hi) if hi > lo else None, "", meta, source)
