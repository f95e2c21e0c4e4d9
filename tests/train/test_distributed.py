"""Data-parallel training with torchrun (gloo, two CPU processes)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from dvao.nn import ModelConfig
from dvao.train.config import TrainConfig
from dvao.train.paper import train


@pytest.mark.skipif(
    shutil.which("torchrun", path=str(Path(sys.executable).parent)) is None,
    reason="torchrun is not installed beside this Python",
)
def test_two_processes_equal_one_process_with_batch_two(synthetic_data, tmp_path):
    # Rank r takes items r, r+2, ... of each epoch's order; DDP averages the two gradients. That is
    # one process with batch 2 (mean loss over the pair), up to summation order.
    torchrun = str(Path(sys.executable).parent / "torchrun")
    run = tmp_path / "ddp"
    cmd = [
        torchrun,
        "--standalone",
        "--nproc-per-node",
        "2",
        "-m",
        "dvao.cli",
        "train",
        "--data",
        str(synthetic_data),
        "--out",
        str(run),
        "--filters",
        "4",
        "--max-filters",
        "8",
        "--steps",
        "4",
        "--val-every",
        "2",
        "--threads",
        "1",
        "--precision",
        "float32",
        "--no-progress",
        "--json",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads(r.stdout[r.stdout.index("{") :])
    assert summary["world_size"] == 2 and summary["steps"] == 4
    single = tmp_path / "single"
    train(
        ModelConfig(filters=4, max_filters=8, size=16),
        TrainConfig(
            data=str(synthetic_data),
            steps=4,
            val_every=2,
            threads=1,
            precision="float32",
            batch_size=2,
        ),
        single,
        progress=False,
    )
    a = load_file(
        str(run / json.loads((run / "last.json").read_text())["checkpoint"] / "model.safetensors")
    )
    b = load_file(
        str(
            single
            / json.loads((single / "last.json").read_text())["checkpoint"]
            / "model.safetensors"
        )
    )
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-5, rtol=1e-4), k
    assert not torch.equal(
        a["head.weight"],
        load_file(str(single / "checkpoints" / "step-00000002" / "model.safetensors"))[
            "head.weight"
        ],
    )
