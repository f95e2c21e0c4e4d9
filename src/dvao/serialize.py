"""JSON for results: numpy scalars and arrays, paths and tuples become plain JSON values."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def json_default(o: Any) -> Any:
    """``default=`` for :func:`json.dumps`; raises ``TypeError`` for anything else."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, tuple | set):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def json_default_or_str(o: Any) -> Any:
    """:func:`json_default`, with ``str(o)`` for anything else (TF files: ``meta`` may hold any
    value, written as its text rather than refused)."""
    try:
        return json_default(o)
    except TypeError:
        return str(o)
