"""The learned AO's bricks on a real Dask cluster (a ``dask scheduler`` and two ``dask worker``
processes on localhost) give the local result bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion
from dvao.tf import TransferFunction
from dvao.volume import Volume, normalize

pytestmark = pytest.mark.usefixtures("one_torch_thread")

DASK = Path(sys.executable).with_name("dask")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``tcp://127.0.0.1:PORT`` of a scheduler with two single-threaded workers."""
    folder = tmp_path_factory.mktemp("dask")
    file = folder / "scheduler.json"
    common = ["--no-dashboard", "--host", "127.0.0.1"]
    procs = [
        subprocess.Popen(
            [str(DASK), "scheduler", "--scheduler-file", str(file), "--port", "0", *common],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.time() + 60
        while not file.exists() and time.time() < deadline:
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        for _ in range(2):
            worker = [str(DASK), "worker", address, "--nthreads", "1", *common]
            procs.append(
                subprocess.Popen(
                    worker + ["--local-directory", str(folder)],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        from dask.distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


def _scan():
    z, y, x = np.mgrid[:160, :64, :64].astype(np.float32)
    data = np.sin(z / 7.0) * np.cos(y / 5.0) * np.sin(x / 6.0) + 0.002 * z
    tf = TransferFunction([(0.0, 0.0), (0.55, 0.0), (0.75, 0.6), (1.0, 0.9)], [])
    return normalize(Volume(data, spacing=(1.0, 1.0, 1.0))), tf


def _dvao_ao(tmp_path, volume, out, *extra) -> np.ndarray:
    """``dvao ao --method dvao`` in a fresh one-thread process, as a Dask worker runs (torch's
    float32 convolutions can change their last bit after a process ran them on other thread
    counts, so the reference is not computed in this test process)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}  # what a Dask nanny sets for its worker
    cmd = [sys.executable, "-m", "dvao.cli.main", "ao", str(volume), "--tf", "ramp"]
    cmd += ["--method", "dvao", "--brick", "80", "-o", str(out), "--no-progress", *extra]
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    if out.suffix == ".zarr":
        from dvao.volume import read_volume

        return read_volume(out).data
    return np.load(out)


def test_bricks_on_real_dask_workers_equal_the_local_result_bit_for_bit(cluster, tmp_path):
    from dvao.volume.io import write_volume

    volume, _ = _scan()
    write_volume(volume, tmp_path / "scan.npz")
    local = _dvao_ao(tmp_path, tmp_path / "scan.npz", tmp_path / "local.npy")
    remote = _dvao_ao(
        tmp_path,
        tmp_path / "scan.npz",
        tmp_path / "remote.npy",
        "--engine",
        "dask",
        "--address",
        cluster,
    )
    assert local.min() < 0.9  # the TF occludes: the network's correction is at work
    assert np.array_equal(local, remote)


def test_coarse_bricks_into_zarr_on_real_dask_workers_equal_the_local_result(cluster, tmp_path):
    """``--coarsen 2`` from ``.zarr`` to ``.zarr``: the coarse grid's five bricks go to the
    workers, the read-back stays here; bit for bit the local run."""
    from dvao.volume.io import write_volume

    z, y, x = np.mgrid[:320, :40, :32].astype(np.float32)
    data = np.sin(z / 7.0) * np.cos(y / 5.0) * np.sin(x / 6.0) + 0.002 * z
    write_volume(Volume(data), tmp_path / "tall.zarr")
    args = ("--brick", "32", "--coarsen", "2")
    local = _dvao_ao(tmp_path, tmp_path / "tall.zarr", tmp_path / "local.zarr", *args)
    remote = _dvao_ao(tmp_path, tmp_path / "tall.zarr", tmp_path / "remote.zarr", *args,
                      "--engine", "dask", "--address", cluster)  # fmt: skip
    assert local.shape == (320, 40, 32) and local.min() < 0.9
    assert np.array_equal(local, remote)


def test_bricks_on_dask_report_each_brick(cluster):
    volume, tf = _scan()
    heard = []
    ambient_occlusion(
        volume,
        tf,
        "dvao",
        brick=80,
        engine="dask",
        address=cluster,
        progress=lambda d, t: heard.append((d, t)),
    )
    # the hint, then three bricks, each reported as it came back: four steps up to the total
    (total,) = {t for _, t in heard}
    steps = sorted({d for d, _ in heard})
    assert steps[-1] == total and len(steps) == 5, heard  # 0, the hint, three bricks


def test_the_dask_engine_is_for_the_learned_ao_and_needs_a_scheduler(monkeypatch):
    from dvao.data import distributed

    monkeypatch.setattr(distributed, "CONNECT_TIMEOUT", 2.0)
    volume, tf = _scan()
    with pytest.raises(DvaoError, match="dask engine"):
        ambient_occlusion(volume, tf, "mc-4", engine="dask")
    with pytest.raises(DvaoError, match="cannot reach the Dask scheduler"):
        ambient_occlusion(volume, tf, "dvao", brick=80, engine="dask", address="tcp://127.0.0.1:9")
