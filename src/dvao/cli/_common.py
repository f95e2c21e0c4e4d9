"""Helpers shared by the sub-commands: JSON output."""

from __future__ import annotations

import json
import sys
from typing import Any

from dvao.serialize import json_default


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    json.dump(obj, sys.stdout, indent=2, default=json_default)
    sys.stdout.write("\n")


def write_ao_output(volume, ao, path, record: dict[str, Any]) -> None:
    """Write an AO volume on ``volume``'s grid and its record as a sidecar ``PATH.json``.

    The sidecar holds the method, settings, seeds and timings that made the volume, for every
    output format (``.npy`` has no room for them inside).
    """
    from dvao.atomic import atomic_write_text
    from dvao.volume.io import write_volume

    write_volume(volume.with_data(ao, ao=record), path)
    atomic_write_text(
        str(path) + ".json", json.dumps(record, indent=2, default=json_default) + "\n"
    )
