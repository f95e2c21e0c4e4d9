"""Fixtures of the command-line tests: a folder of small inputs (16³ volume, TF, tiny untrained
model, TIFF and DICOM series) and ``dvao`` run in-process."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_cases import N, sphere, write_dicom_series

from dvao.cli.main import main


@pytest.fixture(scope="session")
def model_dir(tmp_path_factory) -> Path:
    import torch

    from dvao.models.folder import save_model_dir
    from dvao.nn import ModelConfig, build_model

    d = tmp_path_factory.mktemp("model") / "model"
    torch.manual_seed(0)
    config = ModelConfig(injection="preclassified", filters=4, max_filters=8, size=16)
    save_model_dir(d, build_model(config), config)
    return d


@pytest.fixture
def work(tmp_path, model_dir) -> Path:
    """A folder with ``vol.nrrd``, ``vol.npy``, ``tf.json``, ``ao.nrrd`` (an AO volume), ``model/``
    (a copy of the tiny model), ``tiff/`` (a TIFF series) and ``dicom/`` (a DICOM series)."""
    import shutil

    import tifffile

    from dvao.tf import TransferFunction
    from dvao.tf.formats import write_tf
    from dvao.volume import Volume
    from dvao.volume.io import write_volume

    data = sphere()
    write_volume(Volume(data, spacing=(1.5, 1.0, 1.0)), tmp_path / "vol.nrrd")
    np.save(tmp_path / "vol.npy", data)
    write_volume(Volume(np.full((N, N, N), 0.8, np.float32)), tmp_path / "ao.nrrd")
    write_tf(
        TransferFunction([[0.0, 0.0], [0.3, 0.0], [0.6, 0.9], [1.0, 0.9]]), tmp_path / "tf.json"
    )
    shutil.copytree(model_dir, tmp_path / "model")
    (tmp_path / "tiff").mkdir()
    for k in range(N):
        tifffile.imwrite(tmp_path / "tiff" / f"slice{k:02d}.tif", data[k])
    (tmp_path / "dicom").mkdir()
    write_dicom_series(tmp_path / "dicom", data[:4, :8, :8])
    return tmp_path


@pytest.fixture
def dvao(capsys):
    """Run ``dvao ARGS`` in-process; returns ``(exit status, stdout, stderr)``."""

    def run(*args) -> tuple[int, str, str]:
        rc = main([str(a) for a in args])
        captured = capsys.readouterr()
        return rc, captured.out, captured.err

    return run
