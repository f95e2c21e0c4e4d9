"""Transfer-function files (:mod:`dvao.tf.formats`): the format a file name implies, ``FILE:NAME``
preset picks, reading and writing, and the hand-over to one module per format."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from dvao.atomic import atomic_write_text
from dvao.errors import DvaoError
from dvao.serialize import json_default_or_str
from dvao.tf.formats.common import MAX_BYTES, READ_FORMATS, WRITE_FORMATS, ColorMap, parse_xml
from dvao.tf.formats.inviwo import read_itf, write_itf
from dvao.tf.formats.paraview import (
    colors_from_document,
    parse_json,
    tf_from_document,
    tf_to_document,
)
from dvao.tf.formats.slicer import read_slicer_xml, read_vp
from dvao.tf.transfer_function import TransferFunction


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
    return loads_colors(_read_bytes(path, fmt), fmt, source=path.name, name=name or spec_name)


def loads_colors(
    data: bytes | str, format: str = "dvao", source: str = "colour map", name: str | None = None
) -> ColorMap:
    """:func:`read_colors` of a document held in memory."""
    if format in ("dvao", "paraview", "slicer-vp-json"):
        doc = parse_json(_decode(data, source), source)
        if not (isinstance(doc, dict) and "volumeProperties" in doc):
            return colors_from_document(doc, source, name)
    tf = loads_tf(data, format, source=source, name=name)
    if len(tf.color_points) == 0:
        raise DvaoError(f"{source}: holds no colours")
    return ColorMap(tf.color_points, tf.data_range, tf.name, dict(tf.meta))


@dataclass(frozen=True)
class PresetEntry:
    """One preset of a preset list: its name, and whether it is a colour map only."""

    name: str
    colors_only: bool


def preset_entries(
    data: bytes | str, format: str, source: str = "preset list"
) -> list[PresetEntry]:
    """The named presets of a preset list (ParaView or VolView JSON, Slicer ``presets.xml``), in
    the file's order, each name once (the first of a repeated name is the one picked); ``[]``
    for a document that is not a list (one TF). A page offers these to pick from."""
    text = _decode(data, source)
    if format == "slicer-xml":
        nodes = list(parse_xml(text, source).iter("VolumeProperty"))
        named = [(n.get("name"), False) for n in nodes]
    elif format in ("dvao", "paraview", "slicer-vp-json"):
        doc = parse_json(text, source)
        if not isinstance(doc, list):
            return []
        named = [
            (p.get("Name"), "Points" not in p and "OpacityPoints" not in p)
            for p in doc
            if isinstance(p, dict)
        ]
    else:
        return []
    seen: dict[str, PresetEntry] = {}
    for n, colors_only in named:
        if isinstance(n, str) and n not in seen:
            seen[n] = PresetEntry(n, colors_only)
    return list(seen.values())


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
            return tf_from_document(parse_json(text, source), source, name)
        if format == "slicer-xml":
            return read_slicer_xml(text, source, name)
        if format in ("itf", "slicer-vp"):
            if name is not None:
                raise DvaoError(
                    f"{source}: holds one transfer function; there is no preset {name!r} to pick"
                )
            return read_itf(text, source) if format == "itf" else read_vp(text, source)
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
            f"  {json.dumps(k)}: {json.dumps(v, default=json_default_or_str)}"
            for k, v in doc.items()
        )
        return "[\n {\n" + ",\n".join(items) + "\n }\n]\n"
    if format == "itf":
        return write_itf(tf)
    if format in ("slicer-vp", "slicer-vp-json", "slicer-xml"):
        raise DvaoError("3D Slicer volume properties can only be imported; write dvao JSON or .itf")
    raise DvaoError(
        f"unknown transfer-function format {format!r}; one of {', '.join(WRITE_FORMATS)}"
    )


def read_tf_or_preset(spec: str | os.PathLike) -> TransferFunction:
    """A TF file (:func:`read_tf`), or the preset of that name when no such file exists: the one
    rule of the CLI's ``--tf``, ``dvao tf`` and ``dvao.read_tf``."""
    from dvao.tf import presets

    if tf_spec_exists(spec):
        return read_tf(spec)
    if str(spec) in presets.PRESETS:
        return presets.preset(str(spec))
    raise DvaoError(f"{spec}: no such TF file (nor a preset name: {', '.join(presets.PRESETS)})")
