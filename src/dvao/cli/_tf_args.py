"""Reading a TF file for a particular volume (shared by ``ao``, ``render``, ``predict``, ``compare``).

The rule, and what the TF becomes: :mod:`dvao.tf.space`.
"""

from __future__ import annotations


def tf_for_volume(path: str, volume):
    """Read the TF at ``path`` (any format :mod:`dvao.tf.formats` reads) for a normalised ``volume``.

    A name from :data:`dvao.tf.presets.PRESETS` is accepted in place of a path.
    """

    from dvao.tf.formats import read_tf_or_preset
    from dvao.tf.space import tf_on_volume

    tf = read_tf_or_preset(path)
    return tf_on_volume(tf, volume, path, hint="give --window LOW HIGH in data units")
