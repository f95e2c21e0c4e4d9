"""``dvao info VOLUME [--json]``: shape, spacing, stored type and range, geometry, histogram peaks."""

from __future__ import annotations

import argparse
from typing import Any

from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info",
        help="describe a volume: shape, spacing, type, value range, geometry, histogram peaks",
        description="Print a volume's shape [z, y, x], spacing (dz, dy, dx) in mm, stored type "
        "and value range, origin and direction (LPS), modality, and the peaks of its "
        "intensity histogram (in normalised and in data units).",
    )
    p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--bins", type=int, default=1000, help="histogram bins for the peaks (1000)")
    p.add_argument(
        "--peaks",
        type=int,
        default=8,
        metavar="N",
        help="show the N most persistent histogram peaks (default 8; 0: all)",
    )
    add_volume_arguments(p)
    p.set_defaults(func=run)


def _peaks(normalised, bins: int, max_peaks: int | None) -> list[dict[str, Any]] | None:
    """Histogram peaks of the normalised intensities (positions in data values too)."""
    from dvao.tf.peaks import histogram_peaks

    norm = normalised.meta["normalization"]
    low, high = float(norm["low"]), float(norm["high"])
    peaks = []
    for peak in histogram_peaks(normalised.data, bins=bins, max_peaks=max_peaks):
        item = {k: (v.item() if hasattr(v, "item") else v) for k, v in dict(peak).items()}
        item["value"] = low + float(item["position"]) * (high - low)
        peaks.append(item)
    return peaks


def volume_info(volume, normalised, peaks) -> dict[str, Any]:
    """The facts ``dvao info`` reports, as a JSON-ready dict."""
    lo, hi = volume.meta["value_range"]
    return {
        "source": volume.meta.get("source"),
        "format": volume.meta.get("format"),
        "shape": list(volume.shape),
        "spacing": list(volume.spacing),
        "dtype": volume.meta.get("dtype"),
        "min": lo,
        "max": hi,
        "origin": list(volume.origin),
        "direction": list(volume.direction),
        "modality": volume.meta.get("modality"),
        "extent_mm": list(volume.extent_mm),
        "normalization": dict(normalised.meta["normalization"]),
        "peaks": peaks,
    }


def _g(x: float) -> str:
    return f"{(x if abs(x) > 1e-9 else 0.0) + 0.0:.6g}"  # no "-0" nor round-off like 7e-16


def format_info(info: dict[str, Any]) -> str:
    """A few aligned lines for people."""
    d = info["direction"]
    rows = [
        ("file", str(info["source"])),
        ("format", str(info["format"])),
        ("shape", "[z, y, x] = [" + ", ".join(str(s) for s in info["shape"]) + "]"),
        ("spacing", "(dz, dy, dx) = (" + ", ".join(_g(s) for s in info["spacing"]) + ") mm"),
        ("extent", " x ".join(_g(s) for s in info["extent_mm"]) + " mm"),
        ("dtype", str(info["dtype"])),
        ("range", f"{_g(info['min'])} .. {_g(info['max'])}"),
        ("origin", "(x, y, z) = (" + ", ".join(_g(o) for o in info["origin"]) + ") mm, LPS"),
        (
            "direction",
            "rows "
            + " ".join("[" + " ".join(_g(v) for v in d[i : i + 3]) + "]" for i in (0, 3, 6))
            + " (columns = axes i, j, k)",
        ),
        ("modality", info["modality"] or "unknown"),
    ]
    norm = info["normalization"]
    rows.append(("normalised", f"{norm['rule']} {_g(norm['low'])} .. {_g(norm['high'])} -> 0 .. 1"))
    peaks = info["peaks"]
    if peaks is None:
        rows.append(("peaks", "unavailable (dvao.tf.peaks is not installed)"))
    elif not peaks:
        rows.append(("peaks", "none"))
    else:
        for i, p in enumerate(peaks):
            rows.append(
                (
                    "peaks" if i == 0 else "",
                    f"{float(p['position']):.4f} (data {_g(p['value'])}), "
                    f"persistence {float(p['persistence']):.4g}",
                )
            )
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def run(args: argparse.Namespace) -> int:
    from dvao.cli._common import print_json
    from dvao.volume import normalize
    from dvao.volume.io import read_volume

    options = {"key": args.npz_key} if args.npz_key else {}
    volume = read_volume(args.volume, **options)
    normalised = normalize(volume, tuple(args.window) if args.window else None)
    if args.bins < 2 or args.peaks < 0:
        from dvao.errors import DvaoError

        raise DvaoError(
            f"--bins must be at least 2 and --peaks at least 0, got {args.bins} and {args.peaks}"
        )
    peaks = _peaks(normalised, args.bins, args.peaks or None)
    info = volume_info(volume, normalised, peaks)
    if args.json:
        print_json(info)
    else:
        print(format_info(info))
    return 0
