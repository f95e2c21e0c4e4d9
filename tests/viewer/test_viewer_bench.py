"""The viewer benchmark times real edits through a real server, its preview stage included."""

from __future__ import annotations

import numpy as np

from dvao.bench.viewer import run


def test_an_edit_is_timed_to_its_preview_and_to_its_final_ao(tmp_path):
    path = tmp_path / "blob.npy"
    z, y, x = np.mgrid[:80, :72, :64].astype(np.float32)
    np.save(path, np.exp(-((z - 40) ** 2 + (y - 36) ** 2 + (x - 32) ** 2) / 400.0))
    results = run(1, False, [80, 48], only=["lao"], volume=str(path))
    fine, coarse = results["grids"]["80"], results["grids"]["48"]
    assert fine["ao_shape"] == [80, 72, 64] and max(fine["preview_shape"]) == 64
    lao = fine["methods"]["lao"]
    assert 0 < lao["server_preview_s"]["median"] < lao["server_total_s"]["median"]
    assert lao["bytes"] == 80 * 72 * 64 * 2  # the final AO (float16), not the preview's
    # A grid no finer than the preview grid has no preview stage.
    assert coarse["preview_shape"] is None and "server_preview_s" not in coarse["methods"]["lao"]
    assert results["volume"] == str(path)
