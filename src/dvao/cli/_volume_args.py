"""Volume options shared by the commands that read a volume (``info``, ``ao``, ``render``, ...).

Usage in a command module::

    def register(subparsers):
        p = subparsers.add_parser("ao", ...)
        p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
        add_volume_arguments(p)

    def run(args):
        volume = volume_from_args(args, args.volume)   # normalised to [0, 1]
"""

from __future__ import annotations

import argparse

VOLUME_HELP = (
    "volume file or folder: .nii/.nii.gz, .nrrd/.nhdr, .mha/.mhd, .tif stack, .vti, "
    ".dat + raw, .npy/.npz (file.npz:KEY), a DICOM series folder or a folder of TIFF "
    "slices"
)


def add_volume_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--window LOW HIGH`` and ``--npz-key KEY`` to ``parser``."""
    parser.add_argument(
        "--window",
        nargs=2,
        type=float,
        metavar=("LOW", "HIGH"),
        default=None,
        help="intensity window in data units mapped to [0, 1] (e.g. -1024 3071 for CT in HU); "
        "default: the volume's min and max",
    )
    parser.add_argument(
        "--npz-key",
        metavar="KEY",
        default=None,
        help="array to read from an .npz file (default: 'data' or its only array)",
    )


def volume_from_args(args: argparse.Namespace, path: str):
    """Read ``path`` and normalise it with the options of :func:`add_volume_arguments`.

    Returns a :class:`dvao.volume.Volume` with values in ``[0, 1]``; ``meta["normalization"]``
    records the rule and ``meta["value_range"]`` the stored range.
    """
    from dvao.volume.io import load_volume

    window = getattr(args, "window", None)
    key = getattr(args, "npz_key", None)
    options = {"key": key} if key else {}
    return load_volume(path, window=tuple(window) if window else None, **options)
