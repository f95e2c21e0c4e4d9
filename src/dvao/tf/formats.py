"""Transfer-function files: dvao's native JSON (ParaView-compatible), ParaView and VolView presets,
Inviwo ``.itf`` and 3D Slicer ``.vp`` / ``.vp.json`` / ``presets.xml``.

Formats (chosen by file name, or ``format=``)

======================  ==========  =================  ===================================
format                  extension   read / write       x values in the file
======================  ==========  =================  ===================================
``dvao`` (native)       ``.json``   read, write        ``space`` says (below)
``paraview``            ``.json``   read, write        data values; own range ↦ [0, 1]
``itf`` (Inviwo)        ``.itf``    read, write        relative [0, 1] (or absolute data)
``slicer-vp``           ``.vp``     read               data values (e.g. HU)
``slicer-vp-json``      ``.vp.json``  read             data values (e.g. HU)
``slicer-xml``          ``.xml``    read               data values (Slicer's presets.xml)
======================  ==========  =================  ===================================

Preset lists (a ParaView ``ColorMaps.json``, VolView's ``MedicalColorPresets.json``, Slicer's
``presets.xml``): ``FILE:NAME`` picks the preset ``NAME``; where a name repeats the first wins,
with a warning; without a name the first preset is used, with a warning when there are more.
ParaView's trailing commas (``[1, 2,]``) are accepted, as ParaView's reader accepts them.

Colour-only presets (``RGBPoints`` or ``IndexedColors`` without opacity) are not TFs:
:func:`read_tf` refuses them saying so, and :func:`read_colors` reads them as a
:class:`ColorMap` to combine with an opacity (:func:`apply_colors`, ``dvao tf convert TF OUT
--colors FILE:NAME``). ``IndexedColors`` (``N`` categorical colours) become ``N`` equal steps over
the range. Colour spaces: ``RGB`` is exact; ``Step`` is exact (VTK: between two points the later
point's colour holds); ``Lab``, ``Diverging``, ``HSV`` and the rest are interpolated in RGB
between the preset's points, which a one-line warning says.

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
ParaView, ``Points`` and ``RGBPoints`` each map their own ``x`` range onto the volume's
normalised range ``[0, 1]`` (what ParaView does when it applies a preset to data: it rescales
the opacity and the colour function separately), so the TF has no ``data_range``; a preset
marked ``"AbsoluteRange": true`` (vtk.js / VolView medical presets, whose opacity is
``OpacityPoints`` = (x, opacity) pairs; ``EffectiveRange`` is kept in ``meta``) holds absolute
data values and is treated like Slicer's. Slicer TFs
are absolute data values (HU for CT presets): their own range becomes ``data_range``, so
consumers re-express them on the volume's normalisation. Inviwo ``type`` 0 (relative) positions are normalised already;
``type`` 1 (absolute) positions are data values, treated like Slicer's. Inviwo's
``maskMin``/``maskMax`` zero the opacity outside the mask on import.

Non-linear segments. ParaView and Slicer points carry VTK's ``midpoint`` and ``sharpness``
(``vtkPiecewiseFunction``). ``(0.5, 0)`` is linear. A segment with sharpness < 0.01 is linear
with a kink at its midpoint: imported exactly as one extra point. Any other segment is sampled
with VTK's formula (midpoint shift, power squeeze ``1 + 10·sharpness``, Hermite with tangent
``(1 − sharpness)·slope``, clamped to the segment's end values) at
:data:`SEGMENT_SAMPLES` = 256 evenly spaced points per segment. The expanded size is computed
before expanding and refused beyond :data:`MAX_POINTS`. Export always writes ``(0.5, 0)``: dvao
TFs are piecewise linear. Three or more points at one position keep their first and last (VTK
never interpolates between the middle ones). Slicer's gradient opacity is not used; when it is
not constant, a warning line says so.

Exports to ParaView and Inviwo also write points at ``x = 0`` and ``x = 1`` (with the end
values) so that the preset's own range is the full range and re-import is exact. Inviwo stores
one RGBA list: the writer emits the union of the opacity and colour positions (twice at a step).
A TF with a ``data_range`` is written to ``.itf`` as Inviwo's absolute type (``type`` 1, positions
in data values) so that it stays anchored to its data values; otherwise relative (``type`` 0).

Bad input (malformed JSON or XML, missing keys, wrong types, NaN, unsorted points, values
outside ``[0, 1]``, positions whose span overflows float64 such as ±1e308, files over
:data:`MAX_BYTES`) raises :class:`DvaoError` with one line; warnings are one line each
(``dvao: warning: ...`` on stderr).
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao.atomic import atomic_write_text
from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction

READ_FORMATS = ("dvao", "paraview", "itf", "slicer-vp", "slicer-vp-json", "slicer-xml")
WRITE_FORMATS = ("dvao", "paraview", "itf")
SEGMENT_SAMPLES = 256
"""Samples per non-linear (midpoint/sharpness) segment on import."""
MAX_BYTES = 64 * 1024 * 1024
"""Larger TF files are refused."""
MAX_POINTS = 1 << 18
"""Most points one imported function (opacity or colour) may have once its non-linear segments
are expanded; checked before expanding. Its JSON export stays well under :data:`MAX_BYTES`."""


def warn(message: str) -> None:
    """One warning line on stderr (``dvao: warning: ...``)."""
    print(f"dvao: warning: {' '.join(str(message).split())}", file=sys.stderr)


@dataclass
class ColorMap:
    """Colours alone (a ParaView colour-only preset, or the colours of a TF file).

    ``points`` are rows ``(x, r, g, b)`` with ``x`` in ``[0, 1]``; ``data_range`` says which data
    values ``x = 0`` and ``x = 1`` stand for (absolute presets), else the map stretches over
    whatever range it is applied to. Combine it with an opacity by :func:`apply_colors`.
    """

    points: np.ndarray
    data_range: tuple[float, float] | None = None
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # TransferFunction validates colour rows the same way.
        check = TransferFunction([[0.0, 1.0]], self.points, data_range=self.data_range)
        if len(check.color_points) == 0:
            raise DvaoError("a colour map needs at least one colour point")
        self.points, self.data_range = check.color_points, check.data_range

    def color(self, v: np.ndarray | float) -> np.ndarray:
        """RGB at normalised position ``v`` (shape ``v.shape + (3,)``)."""
        return TransferFunction([[0.0, 1.0]], self.points).color(v)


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
    elif name.endswith(".xml"):
        fmt = "slicer-xml"
    else:
        raise DvaoError(
            f"cannot tell the transfer-function format of {Path(path).name!r}: use .json (dvao / "
            "ParaView), .itf (Inviwo), or .vp / .vp.json / presets .xml (3D Slicer, import only)"
        )
    if writing and fmt not in WRITE_FORMATS:
        raise DvaoError(
            f"{Path(path).name}: 3D Slicer volume properties can only be imported; "
            "write .json (dvao / ParaView) or .itf (Inviwo)"
        )
    return fmt


def split_tf_spec(spec: str | os.PathLike) -> tuple[Path, str | None]:
    """``"ColorMaps.json:Viridis (matplotlib)"`` → ``(Path("ColorMaps.json"), "Viridis ...")``.

    A name that exists as a file is a plain path; otherwise the text is cut at the first ``:``
    whose left part is an existing file (so preset names may hold ``:``).
    """
    text = os.fspath(spec)
    if Path(text).exists() or ":" not in text:
        return Path(text), None
    i = text.find(":")
    while i >= 0:
        base = text[:i]
        if base and Path(base).is_file():
            return Path(base), (text[i + 1 :] or None)
        i = text.find(":", i + 1)
    return Path(text), None


def tf_spec_exists(spec: str | os.PathLike) -> bool:
    """Whether ``spec`` names an existing TF file, alone or as ``FILE:NAME``."""
    return split_tf_spec(spec)[0].exists()


def read_tf(
    path: str | os.PathLike, format: str | None = None, name: str | None = None
) -> TransferFunction:
    """Read a TF file (format by extension unless given; see the module docstring).

    ``path`` may be ``FILE:NAME`` to pick the preset ``NAME`` of a preset list (ParaView or VolView
    JSON, Slicer ``presets.xml``); ``name=`` does the same.
    """
    path, spec_name = split_tf_spec(path)
    fmt = format or format_for_path(path)
    return loads_tf(_read_bytes(path, fmt), fmt, source=path.name, name=name or spec_name)


def read_colors(
    path: str | os.PathLike, format: str | None = None, name: str | None = None
) -> ColorMap:
    """The colours of a TF file or of a colour-only preset (``FILE:NAME`` as in :func:`read_tf`).

    ParaView ``RGBPoints`` presets and ``IndexedColors`` presets (``N`` colours as ``N`` equal
    steps over the range) are read without any opacity.
    """
    path, spec_name = split_tf_spec(path)
    fmt = format or format_for_path(path)
    data = _read_bytes(path, fmt)
    name = name or spec_name
    if fmt in ("dvao", "paraview", "slicer-vp-json"):
        doc = _parse_json(_decode(data, path.name), path.name)
        if not (isinstance(doc, dict) and "volumeProperties" in doc):
            return colors_from_document(doc, path.name, name)
    tf = loads_tf(data, fmt, source=path.name, name=name)
    if len(tf.color_points) == 0:
        raise DvaoError(f"{path.name}: holds no colours")
    return ColorMap(tf.color_points, tf.data_range, tf.name, dict(tf.meta))


def apply_colors(tf: TransferFunction, colors: ColorMap) -> TransferFunction:
    """``tf`` with its colours replaced by ``colors``.

    A colour map with a ``data_range`` is placed by data value on a TF that has one too; a
    relative map stretches over the TF's range.
    """
    cp = colors.points
    if colors.data_range is not None:
        if tf.data_range is not None:
            cp = (
                TransferFunction([[0.0, 1.0]], cp, data_range=colors.data_range)
                .to_normalized(*tf.data_range)
                .color_points
            )
        else:
            lo, hi = colors.data_range
            warn(
                f"the colours{f' of {colors.name!r}' if colors.name else ''} are given for data "
                f"values {lo:g} .. {hi:g} but the transfer function has no data range: they are "
                "stretched over its range"
            )
    meta = {**tf.meta, "colors": colors.name} if colors.name else dict(tf.meta)
    return TransferFunction(tf.opacity_points, cp, tf.data_range, tf.name, meta)


def _read_bytes(path: Path, fmt: str) -> bytes:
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
        return path.read_bytes()
    except OSError as exc:
        raise DvaoError(f"cannot read {path}: {exc.strerror or exc}") from None


def _decode(data: bytes | str, source: str) -> str:
    if len(data) > MAX_BYTES:
        raise DvaoError(f"{source}: over {MAX_BYTES} bytes; refused")
    if isinstance(data, str):
        return data
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise DvaoError(f"{source}: not UTF-8 text") from None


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
    data: bytes | str,
    format: str = "dvao",
    source: str = "transfer function",
    name: str | None = None,
) -> TransferFunction:
    """Parse a TF document held in memory (``format`` as in :func:`read_tf`; ``dvao`` and
    ``paraview`` both accept any ``.json`` document; ``name`` picks a preset of a list)."""
    text = _decode(data, source)
    try:
        if format in ("dvao", "paraview", "slicer-vp-json"):
            return tf_from_document(_parse_json(text, source), source, name)
        if format == "slicer-xml":
            return _read_slicer_xml(text, source, name)
        if format in ("itf", "slicer-vp"):
            if name is not None:
                raise DvaoError(
                    f"{source}: holds one transfer function; there is no preset {name!r} to pick"
                )
            return _read_itf(text, source) if format == "itf" else _read_vp(text, source)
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
    if format in ("slicer-vp", "slicer-vp-json", "slicer-xml"):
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
        return _read_slicer_json(doc, source)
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
    tf = _make_tf(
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
    tf = _make_tf(
        op, p["cp"], (0.0, 1.0), p["crange"], p["data_range"], p["name"], p["meta"], source
    )
    for note in notes + p["notes"]:
        warn(note)
    return ColorMap(tf.color_points, tf.data_range, tf.name, dict(tf.meta))


# ---------------------------------------------------------------- presets


def _preset_names(items: list, names: list) -> str:
    shown = [n for n in names if n is not None][:8]
    more = f", … ({len(items)} in all)" if len(items) > len(shown) else ""
    return ", ".join(repr(n) for n in shown) + more


def _pick(items: list, names: list, name: str | None, source: str) -> tuple[Any, list[str]]:
    """The item called ``name`` (the first of that name, with a warning if it repeats); without
    a name the first item, with a warning when there are several. Returns the item and the
    warnings to print once it has been read."""
    if not items:
        raise DvaoError(f"{source}: empty preset list")
    if name is None:
        notes = []
        if len(items) > 1:
            first = f" {names[0]!r}" if names[0] is not None else ""
            notes.append(
                f"{source} holds {len(items)} presets; using the first{first} "
                f"(pick one with {source}:NAME)"
            )
        return items[0], notes
    hits = [i for i, n in enumerate(names) if n == name]
    if not hits:
        raise DvaoError(
            f"{source}: no preset named {name!r}; it holds {_preset_names(items, names)}"
        )
    notes = []
    if len(hits) > 1:
        notes.append(f"{source}: {len(hits)} presets are named {name!r}; using the first")
    return items[hits[0]], notes


def _select_preset(doc: Any, name: str | None, source: str) -> tuple[dict, list[str]]:
    notes: list[str] = []
    if isinstance(doc, list):
        names = [p.get("Name") if isinstance(p, dict) else None for p in doc]
        doc, notes = _pick(doc, names, name, source)
    elif isinstance(doc, dict) and name is not None and doc.get("Name") != name:
        raise DvaoError(
            f"{source}: no preset named {name!r}; it holds {_preset_names([doc], [doc.get('Name')])}"
        )
    if not isinstance(doc, dict):
        raise DvaoError(f"{source}: expected a preset object, got {type(doc).__name__}")
    return doc, notes


def _groups(doc: dict, key: str, width: int, what: str, source: str) -> np.ndarray:
    arr = _numbers(doc[key], f"{source}: '{key}'")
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
            orange = crange = _own_range(source, ox, rgb[:, 0])
            data_range = orange if orange[1] > orange[0] else None
            meta["paraview_range"] = list(orange)
            if "EffectiveRange" in doc:
                meta["effective_range"] = list(_range(doc["EffectiveRange"], source))
        else:
            orange = _own_range(source, ox) if len(ox) else (0.0, 1.0)
            crange = _own_range(source, rgb[:, 0]) if len(rgb) else (0.0, 1.0)
            if len(ox):
                meta["paraview_range"] = list(orange)
            if len(rgb):
                meta["paraview_color_range"] = list(crange)
    elif space == "normalized":
        if doc.get("range") is not None:
            meta["range"] = list(_range(doc["range"], source))
        orange = crange = (0.0, 1.0)
    elif space == "data":
        if doc.get("range") is None:
            raise DvaoError(f"{source}: 'space': 'data' needs 'range': [low, high]")
        orange = crange = data_range = _range(doc["range"], source)
    else:
        raise DvaoError(f"{source}: 'space' must be 'normalized' or 'data', got {space!r}")
    op = (
        _piecewise(ox, pts[:, 1:2], pts[:, 2], pts[:, 3], source, "opacity")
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
        cp = _piecewise(rgb[:, 0], rgb[:, 1:4], None, None, source, "colour")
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
        _check_unit_x(op if op is not None else np.zeros((0, 2)), cp, source)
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


# ---------------------------------------------------------------- piecewise helpers


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple | set):
        return list(o)
    return str(o)


# A string literal (kept) or a comma before a closing bracket (dropped).
_TRAILING_COMMA = re.compile(r'("(?:[^"\\]|\\.)*")|,(\s*[\]}])')


def _parse_json(text: str, source: str) -> Any:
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
    lo, hi = float(arr[0]), float(arr[1])
    if not math.isfinite(hi - lo):
        raise DvaoError(f"{source}: 'range' [{lo:g}, {hi:g}] is too wide for float64 arithmetic")
    return lo, hi


def _own_range(source: str, *xs: np.ndarray) -> tuple[float, float]:
    """Min and max over ``xs`` (``(0, 1)`` when empty); a span that overflows is refused."""
    if not any(len(x) for x in xs):
        return 0.0, 1.0
    allx = np.concatenate([x for x in xs if len(x)])
    lo, hi = float(allx.min()), float(allx.max())
    if not math.isfinite(hi - lo):
        raise DvaoError(
            f"{source}: positions run from {lo:g} to {hi:g}, a span too wide for float64 "
            "arithmetic; refused"
        )
    return lo, hi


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
    """Validated ``(n, 1 + c)`` points, non-linear VTK segments expanded into linear pieces.

    The expanded size is computed first and refused beyond :data:`MAX_POINTS`.
    """
    n = len(x)
    if n > MAX_POINTS:
        raise DvaoError(f"{source}: {n} {what} points, over the limit of {MAX_POINTS}")
    if np.any(np.diff(x) < 0):
        raise DvaoError(f"{source}: {what} point positions are not sorted in increasing order")
    if np.any(x[2:] == x[:-2]):
        raise DvaoError(f"{source}: {what} points repeat one position more than twice")
    if n and (vals.min() < 0 or vals.max() > 1):
        raise DvaoError(
            f"{source}: {what} values must lie in [0, 1], got {vals.min():.6g} … {vals.max():.6g}"
        )
    if mid is not None and (mid.min() < 0 or mid.max() > 1 or sharp.min() < 0 or sharp.max() > 1):
        raise DvaoError(f"{source}: {what} midpoint and sharpness must lie in [0, 1]")
    if n > 1:
        _own_range(source, x)  # refuses a span that overflows (e.g. x = ±1e308)
    base = np.column_stack([x, vals])
    if mid is None or n < 2:
        return base
    m, s = mid[:-1], sharp[:-1]
    nonlinear = (
        (np.diff(x) > 0) & ~((m == 0.5) & (s == 0.0)) & np.any(vals[1:] != vals[:-1], axis=1)
    )
    kink = nonlinear & (s < 0.01)  # linear with a kink at the midpoint: one exact point
    curve = nonlinear & ~kink  # sampled at SEGMENT_SAMPLES - 1 inner points
    total = n + int(kink.sum()) + int(curve.sum()) * (SEGMENT_SAMPLES - 1)
    if total > MAX_POINTS:
        raise DvaoError(
            f"{source}: the {what} function's {int(nonlinear.sum())} non-linear (midpoint/"
            f"sharpness) segments would expand to {total} points, over the limit of "
            f"{MAX_POINTS}; use fewer non-linear segments"
        )
    if not nonlinear.any():
        return base
    rows, seg, order = [base], [np.arange(n)], [np.zeros(n, dtype=np.int64)]
    ki = np.flatnonzero(kink)
    if len(ki):
        t = np.clip(m[ki], 1e-5, 1 - 1e-5)
        rows.append(
            np.column_stack(
                [x[ki] + t * (x[ki + 1] - x[ki]), vals[ki] + 0.5 * (vals[ki + 1] - vals[ki])]
            )
        )
        seg.append(ki)
        order.append(np.ones(len(ki), dtype=np.int64))
    ci = np.flatnonzero(curve)
    if len(ci):
        t = np.linspace(0.0, 1.0, SEGMENT_SAMPLES + 1)[1:-1]
        w = np.stack([_vtk_weight(t, float(m[i]), float(s[i])) for i in ci])
        xs = x[ci, None] + t[None, :] * (x[ci + 1] - x[ci])[:, None]
        ys = vals[ci, None, :] + w[:, :, None] * (vals[ci + 1] - vals[ci])[:, None, :]
        rows.append(np.column_stack([xs.ravel(), ys.reshape(-1, vals.shape[1])]))
        seg.append(np.repeat(ci, len(t)))
        order.append(np.tile(np.arange(1, len(t) + 1), len(ci)))
    allrows = np.concatenate(rows)
    return allrows[np.lexsort((np.concatenate(order), np.concatenate(seg)))]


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


def _to_unit(points: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map ``x`` from ``[lo, hi]`` to ``[0, 1]`` and cut there (one position: a constant)."""
    if len(points) == 0:
        return points
    if hi > lo:
        return _clip_unit(np.column_stack([(points[:, 0] - lo) / (hi - lo), points[:, 1:]]))
    return np.concatenate([[0.0], points[-1, 1:]])[None]


def _make_tf(op, cp, orange, crange, data_range, name, meta, source) -> TransferFunction:
    """Map opacity ``x`` from ``orange`` and colour ``x`` from ``crange`` onto ``[0, 1]``, cut
    there, build the TF (errors → one line)."""
    op, cp = _to_unit(op, *orange), _to_unit(cp, *crange)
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
        lo, hi = _own_range(source, x)
        data_range = (lo, hi) if hi > lo else None
    elif kind == 0.0:
        lo, hi, data_range = 0.0, 1.0, None
        _check_unit_x(op, cp, source)
    else:
        raise DvaoError(f"{source}: <type> must be 0 (relative) or 1 (absolute), got {kind:g}")
    tf = _make_tf(op, cp, (lo, hi), (lo, hi), data_range, "", meta, source)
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
    """Inviwo XML: relative positions (``type`` 0) for a TF without a data range; absolute data
    values (``type`` 1, mask = the data range) for one with a data range, so that a TF made in HU
    stays anchored to HU."""
    op = _pad_ends(tf.opacity_points)
    cp = (
        _pad_ends(tf.color_points)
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
        (ol, orr), (cl, cr) = _limits(op, x), _limits(cp, x)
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


def _read_slicer_xml(text: str, source: str, name: str | None) -> TransferFunction:
    # Slicer's presets.xml (Slicer/Slicer, Modules/Loadable/VolumeRendering/Resources/
    # presets.xml): <MRML> with <VolumeProperty name=… scalarOpacity="2N x y …"
    # gradientOpacity="…" colorTransfer="4N x r g b …" effectiveRange="lo hi"/>, the
    # attributes in the .vp line encoding.
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise DvaoError(f"{source}: XML with a DOCTYPE or entities is refused")
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, ValueError) as exc:
        raise DvaoError(f"{source}: malformed XML ({exc})") from None
    nodes = list(root.iter("VolumeProperty"))
    if not nodes:
        raise DvaoError(f"{source}: no <VolumeProperty> element (not a Slicer presets file)")
    node, notes = _pick(nodes, [n.get("name") for n in nodes], name, source)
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
    lo, hi = _own_range(source, ox, color[:, 0])
    return _make_tf(op, cp, (lo, hi), (lo, hi), (lo, hi) if hi > lo else None, "", meta, source)
