"""The TF data-space rule, once (dvao.tf.space), as every reader of a TF for a volume applies it."""

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.tf.presets import preset
from dvao.tf.space import is_data_space, tf_on_volume
from dvao.tf.transfer_function import TransferFunction
from dvao.volume import Volume, normalize


def _volume(data):
    return normalize(Volume(np.asarray(data, dtype=np.float32), (1.0, 1.0, 1.0)))


def test_normalised_tf_applies_as_it_is_and_data_tf_is_re_expressed():
    vol = _volume(np.linspace(-1000, 2000, 64).reshape(4, 4, 4))
    plain = TransferFunction([[0.0, 0.0], [1.0, 1.0]])
    assert not is_data_space(plain) and tf_on_volume(plain, vol) is plain
    ct = preset("ct-bone")
    assert is_data_space(ct)
    norm = vol.meta["normalization"]
    got = tf_on_volume(ct, vol)
    want = ct.to_normalized(norm["low"], norm["high"])
    assert np.array_equal(got.opacity_points, want.opacity_points)
    assert got.data_range == (norm["low"], norm["high"])


def test_data_tf_on_a_constant_volume_is_refused_with_the_callers_hint():
    vol = _volume(np.full((4, 4, 4), 7.0))
    with pytest.raises(DvaoError, match=r"data-unit TF bone.json has no .*; give --window"):
        tf_on_volume(preset("ct-bone"), vol, "bone.json", hint="give --window LOW HIGH")
    with pytest.raises(
        DvaoError, match=r"so a data-unit TF has no intensity range to be placed on$"
    ):
        tf_on_volume(preset("ct-bone"), vol)


def test_a_tf_spec_is_a_file_else_a_preset_else_one_error(tmp_path, monkeypatch):
    from dvao.tf.formats import read_tf_or_preset, write_tf

    np.testing.assert_array_equal(
        read_tf_or_preset("ct-bone").lookup_table(), preset("ct-bone").lookup_table()
    )
    mine = preset("ramp")
    write_tf(mine, tmp_path / "ct-bone.json")
    monkeypatch.chdir(tmp_path)
    np.testing.assert_array_equal(
        read_tf_or_preset("ct-bone.json").lookup_table(), mine.lookup_table()
    )
    with pytest.raises(DvaoError, match="no such TF file \\(nor a preset name"):
        read_tf_or_preset(tmp_path / "missing.json")
