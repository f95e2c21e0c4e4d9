"""Inviwo ``.itf`` transfer functions (:mod:`dvao.tf.formats`): read (relative or absolute
positions, the mask) and write."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.formats.common import (
    check_unit_x,
    limits_at,
    make_tf,
    own_range,
    pad_ends,
    parse_xml,
    piecewise,
)
from dvao.tf.transfer_function import TransferFunction


def read_itf(text: str, source: str) -> TransferFunction:
    # Format of Inviwo's TransferFunction::serialize (inviwo/inviwo,
    # src/core/datastructures/transferfunction.cpp and tfprimitive.cpp): <InviwoWorkspace>
    # with <maskMin content=…/>, <maskMax content=…/>, <type content="0|1"/> (relative,
    # absolute) and <Points><Point><pos content=…/><rgba x= y= z= w=/></Point>…</Points>
    # (newer versions name them TFPrimitives/TFPrimitive).
    root = parse_xml(text, source)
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
    op = piecewise(x, arr[:, 4:5], None, None, source, "opacity")
    cp = piecewise(x, arr[:, 1:4], None, None, source, "colour")
    meta: dict[str, Any] = {}
    if kind == 1.0:  # absolute: data values, own range
        lo, hi = own_range(source, x)
        data_range = (lo, hi) if hi > lo else None
    elif kind == 0.0:
        lo, hi, data_range = 0.0, 1.0, None
        check_unit_x(op, cp, source)
    else:
        raise DvaoError(f"{source}: <type> must be 0 (relative) or 1 (absolute), got {kind:g}")
    tf = make_tf(op, cp, (lo, hi), (lo, hi), data_range, "", meta, source)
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
        rows += [[lo, 0.0], [lo, float(limits_at(op, lo)[1][0])]]
    else:
        rows += [[0.0, float(limits_at(op, 0.0)[1][0])]]
    rows += inner.tolist()
    if hi < 1:
        rows += [[hi, float(limits_at(op, hi)[0][0])], [hi, 0.0]]
    else:
        rows += [[1.0, float(limits_at(op, 1.0)[0][0])]]
    meta = {**tf.meta, "inviwo_mask": [lo, hi]}
    return TransferFunction(np.array(rows), tf.color_points, tf.data_range, tf.name, meta)


def write_itf(tf: TransferFunction) -> str:
    """Inviwo XML: relative positions (``type`` 0) for a TF without a data range; absolute data
    values (``type`` 1, mask = the data range) for one with a data range, so that a TF made in HU
    stays anchored to HU."""
    op = pad_ends(tf.opacity_points)
    cp = (
        pad_ends(tf.color_points)
        if len(tf.color_points)
        else np.array([[0.0, 1, 1, 1], [1.0, 1, 1, 1]])
    )
    absolute = tf.data_range is not None
    lo, hi = tf.data_range if absolute else (0.0, 1.0)
    lines = [
        '<?xml version="1.0" ?>',
        '<InviwoWorkspace version="2">',
        f'    <maskMin content="{lo!r}" />' if absolute else '    <maskMin content="0" />',
        f'    <maskMax content="{hi!r}" />' if absolute else '    <maskMax content="1" />',
        f'    <type content="{1 if absolute else 0}" />',
        "    <Points>",
    ]
    for x in np.unique(np.concatenate([op[:, 0], cp[:, 0]])):
        (ol, orr), (cl, cr) = limits_at(op, x), limits_at(cp, x)
        values = (
            [(cl, ol)]
            if np.array_equal(ol, orr) and np.array_equal(cl, cr)
            else [(cl, ol), (cr, orr)]
        )
        for rgb, o in values:
            lines += [
                "        <Point>",
                f'            <pos content="{float(lo + x * (hi - lo) if absolute else x)!r}" />',
                '            <rgba x="{!r}" y="{!r}" z="{!r}" w="{!r}" />'.format(
                    *(float(v) for v in rgb), float(o[0])
                ),
                "        </Point>",
            ]
    lines += ["    </Points>", "</InviwoWorkspace>", ""]
    return "\n".join(lines)
