"""Reading a TF file for a particular volume (shared by ``ao``, ``render``, ``predict``, ``compare``).

The rule, and what the TF becomes: :mod:`dvao.tf.space`.
"""

from __future__ import annotations

from dvao.errors import DvaoError


def tf_for_volume(path: str, volume):
    """Read the TF at ``path`` (any format :mod:`dvao.tf.formats` reads) for a normalised ``volume``.

    A name from :data:`dvao.tf.presets.PRESETS` is accepted in place of a path.
    """

    from dvao.tf.formats import read_tf, tf_spec_exists
    from dvao.tf.space import tf_on_volume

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
    return tf_on_volume(tf, volume, path, hint="give --window LOW HIGH in data units")
