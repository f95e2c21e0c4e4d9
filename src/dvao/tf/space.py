"""The TF data-space rule, for every reader of a TF for a particular volume (the CLI's ``ao``,
``render``, ``predict``, ``compare`` and ``tf plot``, :func:`dvao.read_tf`, the viewer).

A TF stored in normalised space applies to the normalised volume as it is; a TF stored in data
space (native JSON with ``"space": "data"``, Slicer files, Inviwo absolute positions, the CT
presets; ``data_range`` set) is re-expressed on the volume's normalisation, so that a data value
keeps its opacity.
"""

from __future__ import annotations

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction


def is_data_space(tf: TransferFunction) -> bool:
    """True when ``tf``'s positions stand for data values of some range (see module docstring)."""
    return tf.data_range is not None


def tf_on_volume(tf: TransferFunction, volume, name: str = "", hint: str = "") -> TransferFunction:
    """``tf`` for the normalised ``volume`` (module docstring).

    A data-space TF on a constant volume (min-max has no range to map) is refused, naming the TF
    ``name`` and ending with ``hint`` (what the caller's user can do about it).
    """
    if not is_data_space(tf):
        return tf
    from dvao.volume import normalization_of

    norm = normalization_of(volume)
    if not norm["high"] > norm["low"]:
        source = volume.meta.get("source") or "the volume"
        what = f"the data-unit TF {name}" if name else "a data-unit TF"
        raise DvaoError(
            f"{source}: every voxel holds {norm['low']:g}, so {what} has no intensity range to be "
            f"placed on{'; ' + hint if hint else ''}"
        )
    return tf.to_normalized(norm["low"], norm["high"])
