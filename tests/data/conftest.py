"""Small synthetic volumes on disk (.npy) for dataset-building tests."""

from __future__ import annotations

import numpy as np
import pytest
from data_volumes import blob_volume


@pytest.fixture
def volume_files(tmp_path):
    paths = []
    for i in range(3):
        p = tmp_path / f"blob{i}.npy"
        np.save(p, blob_volume(seed=i, radius=5.0 + i))
        paths.append(p)
    return paths
