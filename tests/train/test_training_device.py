"""A training run names its device as ``cpu`` or ``cuda`` (its processes take their GPU by rank):
the training config and the reproduction study refuse anything else in one line, through the one
function of :mod:`dvao.ao.devices` that says so."""

from __future__ import annotations

import pytest

from dvao.ao.devices import training_device
from dvao.errors import DvaoError
from dvao.train.config import TrainConfig
from dvao.train.reproduce import Study


@pytest.mark.parametrize("device", ["cuda:0", "torch-cpu", "tpu", "CPU", ""])
def test_a_run_names_cpu_or_cuda_only(device, tmp_path):
    with pytest.raises(DvaoError, match="training run's device must be 'cpu' or 'cuda'"):
        training_device(device)
    with pytest.raises(DvaoError, match="training run's device"):
        TrainConfig(device=device)
    with pytest.raises(DvaoError, match="training run's device"):
        Study(work=str(tmp_path), device=device)


def test_cpu_and_cuda_are_names_a_run_may_use():
    assert training_device("cpu") == "cpu" and training_device("cuda") == "cuda"
    assert TrainConfig(device="cpu").device == "cpu"
