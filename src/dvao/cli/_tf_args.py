"""Reading a TF file for a particular volume (shared by ``ao``, ``render``, ``predict``, ``compare``).

The rule: a TF stored in normalised space applies to the normalised volume as it is; a TF
stored in data space (native JSON with ``"space": "data"``, Slicer files, Inviwo absolute positions)
is re-expressed on the volume's normalisation, so that a data value keeps its opacity.
"""

from __future__ import annotations

from dvao.errors import DvaoError


def is_data_space(tf) -> bool:
    """True when ``tf``'s positions stand for data values of some range (see module docstring)."""
    return tf.data_range is not None


def tf_for_volume(path: str, volume):
    """Read the TF at ``path`` (any format :mod:`dvao.tf.formats` reads) for a normalised ``volume``.

    A name from :data:`dvao.tf.presets.PRESETS` is accepted in place of a path.
    """

    from dvao.tf.formats import read_tf, tf_spec_exists
    from dvao.volume import normalization_of

    if not tf_spec_exists(path):
        from dvao.tf import presets

        if path in presets.PRESETS:
            tf = presets.preset(path)
        else:
            raise DvaoError(
                f"{path}: no such TF file (nor a preset name: {', '.join(presets.PRESETS)})"
            )
    else:
        tf = read_tf(path)
    if is_data_space(tf):
        norm = normalization_of(volume)
        if not norm["high"] > norm["low"]:  # a constant volume: min-max has no range to map
            source = volume.meta.get("source") or "the volume"
            raise DvaoError(
                f"{source}: every voxel holds {norm['low']:g}, so the data-unit TF {path} has no "
                "intensity range to be placed on; give --window LOW HIGH in data units"
            )
        tf = tf.to_normalized(norm["low"], norm["high"])
    return tf
