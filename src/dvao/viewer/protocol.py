"""The viewer's wire format: the one JSON schema (``protocol.schema.json``), TF messages, binary volumes.

JSON requests are validated against ``$defs/<Name>`` of the schema that the browser client also
bundles, so server and client agree on one definition. Volumes travel as raw little-endian float16
(the client uploads them as ``R16F`` 3D textures, which WebGL2 filters linearly), with their shape in
the ``X-Dvao-Shape`` header (``"Z,Y,X"``) and their type in ``X-Dvao-Dtype``.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction

SCHEMA_PATH = Path(__file__).with_name("protocol.schema.json")
AO_MODES = ("none", "auto", "lao", "dvao", "mc")
"""The viewer's AO modes (the page's menu, the schema's ``start_mode``): off, the quality
benchmark's pick, LAO, the learned AO, the ground truth."""
REFINABLE_MODES = ("auto", "dvao", "lao")
"""Modes whose answer a job may refine with the ground truth (``mc``) after it."""
REFINED_BY_DEFAULT = ("auto", "dvao")
"""Modes that an ``AORequest`` without ``refine`` refines (the learned AO and what ``auto`` picks,
whose error is the one the ground truth then removes)."""
HISTOGRAM_BINS = 256
"""Bins of the intensity histogram drawn under the TF editor (normalised intensity [0, 1])."""


class ProtocolError(Exception):
    """A request the server refuses: HTTP ``status`` and a one-line ``message``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@cache
def schema() -> dict[str, Any]:
    """The parsed protocol schema."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


@cache
def _validator(name: str):
    import jsonschema

    root = schema()
    if name not in root["$defs"]:
        raise KeyError(f"no message {name!r} in the protocol schema")
    return jsonschema.Draft202012Validator({**root, "$ref": f"#/$defs/{name}"})


MAX_SHOWN = 80
"""Longest value an error message quotes; longer ones are described ("an array of 4097 items")."""


def _describe(value: Any) -> str:
    if isinstance(value, list):
        return f"an array of {len(value)} items"
    if isinstance(value, dict):
        return f"an object with {len(value)} properties"
    if isinstance(value, str):
        return f"a string of {len(value)} characters"
    return f"a {type(value).__name__}"


def _short_message(error) -> str:
    """jsonschema's message without a long value quoted whole (4,097 TF points, say)."""
    message = error.message
    for value in (error.instance, error.validator_value):
        text = repr(value)
        if len(text) > MAX_SHOWN and text in message:
            message = message.replace(text, _describe(value))
    if len(message) > 200:
        message = message[:199] + "…"
    return message


def validate(name: str, message: Any) -> Any:
    """Check ``message`` against ``$defs/name``; raise ``ProtocolError(400, ...)`` naming the first fault."""
    try:
        error = next(iter(_validator(name).iter_errors(message)), None)
    except RecursionError:
        raise ProtocolError(400, f"invalid {name}: nested too deeply") from None
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path)[:100] or "(top level)"
        raise ProtocolError(400, f"invalid {name} at {where}: {_short_message(error)}")
    return message


def parse_json(body: bytes, name: str) -> Any:
    """Decode a JSON request body and validate it as ``name``."""
    try:
        message = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(400, f"request body is not JSON: {str(exc)[:200]}") from None
    except RecursionError:
        raise ProtocolError(400, "request body is JSON nested too deeply") from None
    return validate(name, message)


def tf_from_message(message: dict[str, Any]) -> TransferFunction:
    """A validated TransferFunction message → :class:`TransferFunction` (ordering faults → 400)."""
    validate("TransferFunction", message)
    try:
        return TransferFunction(
            np.asarray(message["opacity"], dtype=np.float64),
            np.asarray(message["color"], dtype=np.float64).reshape(-1, 4),
            name=message.get("name", ""),
        )
    except DvaoError as exc:
        raise ProtocolError(400, f"invalid transfer function: {exc}") from None


def tf_to_message(tf: TransferFunction) -> dict[str, Any]:
    """A normalised-space :class:`TransferFunction` → TransferFunction message."""
    return validate(
        "TransferFunction",
        {
            "name": str(tf.name)[:200],
            "opacity": [[float(x), float(a)] for x, a in tf.opacity_points],
            "color": [[float(v) for v in row] for row in tf.color_points],
        },
    )


def volume_payload(data: np.ndarray) -> tuple[bytes, dict[str, str]]:
    """A ``[z, y, x]`` float array → (little-endian float16 bytes, headers)."""
    arr = np.ascontiguousarray(data, dtype="<f2")
    headers = {
        "X-Dvao-Shape": ",".join(str(n) for n in arr.shape),
        "X-Dvao-Dtype": "float16",
    }
    return arr.tobytes(), headers


def histogram(intensity: np.ndarray, bins: int = HISTOGRAM_BINS) -> dict[str, Any]:
    """Counts of normalised intensities in ``bins`` equal bins over [0, 1] (the editor log-scales them)."""
    counts, _ = np.histogram(intensity, bins=bins, range=(0.0, 1.0))
    return {"bins": bins, "counts": counts.astype(np.int64).tolist()}
