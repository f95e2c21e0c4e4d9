import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from data_volumes import blob_volume

from dvao.ao import AOSettings, monte_carlo_ao
from dvao.data.build import build_dataset
from dvao.data.build_item import BuildConfig, VolumeSource, build_item, item_seed, source_sha256
from dvao.data.item import item_files, read_item
from dvao.data.manifest import rebuild_manifest
from dvao.errors import DvaoError
from dvao.tf import classify, opacity_bounding_box
from dvao.tf.random import random_transfer_function
from dvao.volume import Volume, box_spacing, crop, normalize, resize_trilinear

TINY = BuildConfig(size=12, rays=16, seed=5)


def items_of(folder):
    return {p.name: read_item(p) for p in sorted(folder.glob("*.safetensors"))}


def test_item_seed_is_deterministic_and_distinct():
    assert item_seed(0, "ab", 1) == item_seed(0, "ab", 1)
    seeds = {item_seed(s, h, k) for s in (0, 1) for h in ("ab", "cd") for k in range(5)}
    assert len(seeds) == 20 and all(0 <= s < 2**63 for s in seeds)


def test_build_item_follows_the_world_space_rules():
    vol = normalize(Volume(blob_volume(24, seed=1), spacing=(2.0, 1.0, 1.5)))
    src = VolumeSource("/x/blob.npy", "f" * 64)
    config = BuildConfig(size=12, gt_resolution=16, rays=16, seed=5, step=0.5, step_voxels=0.5)
    res = build_item(vol, src, 0, config)
    assert res.skip_reason is None
    item, meta = res.item, res.item.meta
    # Independent recomputation from the recorded seed.
    tf = random_transfer_function(vol.data, item_seed(5, "f" * 64, 0), variant="paper")
    box = opacity_bounding_box(classify(vol.data, tf))
    assert meta["crop_box"] == [list(b) for b in box]
    cropped = crop(vol.data, box)
    intensity = np.clip(resize_trilinear(cropped, (12, 12, 12)), 0, 1)
    assert np.allclose(item.intensity, intensity, atol=3e-4)
    assert np.allclose(item.opacity, classify(intensity, tf), atol=3e-4)
    assert meta["spacing"] == pytest.approx(box_spacing(box, vol.spacing, (12, 12, 12)))
    gt_spacing = box_spacing(box, vol.spacing, (16, 16, 16))
    unit, diagonal = 1.0, float(np.linalg.norm(np.multiply((24, 24, 24), (2.0, 1.0, 1.5))))
    assert meta["gt"]["unit_mm"] == unit and meta["gt"]["diagonal_mm"] == pytest.approx(diagonal)
    step = max(0.5, 0.5 * min(gt_spacing) / unit)
    assert meta["gt"]["settings"]["step"] == pytest.approx(step)
    ao16 = monte_carlo_ao(
        np.clip(resize_trilinear(cropped, (16,) * 3), 0, 1),
        tf.lookup_table(),
        gt_spacing,
        AOSettings(rays=16, step=step),
        unit=unit,
        diagonal=diagonal,
    )
    d = np.abs(item.ao - np.clip(resize_trilinear(ao16, (12,) * 3), 0, 1))
    assert d.max() <= 1e-3
    assert 0 <= item.ao.min() and item.ao.max() <= 1
    assert (
        meta["source"]["sha256"] == "f" * 64
        and meta["tf"]["opacity_points"] == tf.opacity_points.tolist()
    )


def test_degenerate_crop_is_skipped_with_a_reason(tmp_path):
    data = np.zeros((16, 16, 16), np.float32)
    # a one-voxel-thick noisy plate (normalised ≈ 0.5 ± 0.03), the only non-zero structure
    data[8, 2:14, 2:14] = 100.0 + np.random.default_rng(0).normal(0, 5, (12, 12))
    data[8, 7, 7] = 200.0
    np.save(tmp_path / "plate.npy", data)
    out = tmp_path / "ds"
    s = build_dataset([tmp_path / "plate.npy"], out, TINY, 2, progress=False)
    assert s["items"] == 0 and s["skipped"] == 2
    skips = rebuild_manifest(out)["skipped"]
    assert len(skips) == 2 and all("degenerate crop box" in r["reason"] for r in skips)
    again = build_dataset([tmp_path / "plate.npy"], out, TINY, 2, progress=False)
    assert again["pending_before"] == 0  # skipped TFs are not retried


def test_build_is_deterministic_idempotent_and_manifest_matches_files(tmp_path, volume_files):
    a = build_dataset(volume_files[:2], tmp_path / "a", TINY, 2, workers=2, progress=False)
    assert a["built"] == 4 and a["items"] == 4
    again = build_dataset(volume_files[:2], tmp_path / "a", TINY, 2, progress=False)
    assert again["pending_before"] == 0 and again["manifest_hash"] == a["manifest_hash"]
    b = build_dataset(volume_files[:2], tmp_path / "b", TINY, 2, workers=1, progress=False)
    assert b["manifest_hash"] == a["manifest_hash"]
    ia, ib = items_of(tmp_path / "a"), items_of(tmp_path / "b")
    assert ia.keys() == ib.keys()
    for k in ia:
        for f in ("intensity", "opacity", "ao", "tf_texture", "tf_points"):
            assert np.array_equal(getattr(ia[k], f), getattr(ib[k], f)), (k, f)
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert sorted(it["file"] for it in manifest["items"]) == sorted(ia)
    sha = source_sha256(volume_files[0])
    assert {it["source_sha256"] for it in manifest["items"]} == {
        sha,
        source_sha256(volume_files[1]),
    }
    with pytest.raises(DvaoError, match="other settings"):
        build_dataset(
            volume_files[:1], tmp_path / "a", BuildConfig(size=16, rays=16), 1, progress=False
        )


def test_unreadable_volume_is_reported_in_one_line(tmp_path, volume_files, capsys):
    bad = tmp_path / "broken.npy"
    bad.write_bytes(b"not numpy")
    s = build_dataset(
        [volume_files[0], tmp_path / "missing.npy", bad], tmp_path / "ds", TINY, 1, progress=False
    )
    assert s["items"] == 1 and s["failed_volumes"] == 1
    err = capsys.readouterr().err
    assert err.count("dvao: skipping volume") == 2 and "Traceback" not in err


def test_sigkill_mid_build_loses_nothing_finished_and_resumes(tmp_path, volume_files):
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "dvao.cli.main",
        "dataset",
        "build",
        str(volume_files[0]),
        "--out",
        str(out),
        "--tfs-per-volume",
        "10",
        "--size",
        "12",
        "--rays",
        "16",
        "--seed",
        "5",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(item_files(out)) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done = item_files(out)  # a writer's hidden temporary keeps the suffix: not a finished item
    assert 2 <= len(done) < 10
    for p in done:
        read_item(p)  # every finished file is whole
    s = build_dataset([volume_files[0]], out, TINY, 10, progress=False)
    assert s["pending_before"] == 10 - len(done) - len(list(out.glob("*.skip.json")))
    assert not list(out.glob(".*part*"))
    ref = build_dataset([volume_files[0]], tmp_path / "ref", TINY, 10, progress=False)
    assert s["manifest_hash"] == ref["manifest_hash"]
    for name, item in items_of(out).items():
        assert np.array_equal(item.ao, read_item(tmp_path / "ref" / name).ao)


def test_dask_local_cluster_gives_the_same_items(tmp_path, volume_files):
    pytest.importorskip("distributed")
    d = build_dataset(
        volume_files[:2], tmp_path / "dask", TINY, 2, engine="dask", workers=2, progress=False
    )
    lo = build_dataset(volume_files[:2], tmp_path / "local", TINY, 2, progress=False)
    assert d["built"] == 4 and d["manifest_hash"] == lo["manifest_hash"]


def test_cli_build_errors_exit_2(tmp_path, volume_files):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "dvao.cli.main",
            "dataset",
            "build",
            str(volume_files[0]),
            "--out",
            str(tmp_path / "x"),
            "--size",
            "4096",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.startswith("dvao: error:") and "Traceback" not in r.stderr


def test_one_real_volume(shared_data, tmp_path):
    path = shared_data / "qim3d-examples" / "bone_128x128x128.tif"
    s = build_dataset(
        [path], tmp_path / "real", BuildConfig(size=16, rays=8, step_voxels=1.0), 1, progress=False
    )
    assert s["items"] + s["skipped"] == 1
    if s["items"]:
        item = next(iter(items_of(tmp_path / "real").values()))
        assert item.ao.shape == (16, 16, 16) and 0 <= item.ao.min() <= item.ao.max() <= 1
        assert item.meta["source"]["sha256"] == source_sha256(path)


def _state(pid: int) -> str | None:
    """The process's state letter (``Z`` = zombie), None when it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            kids.append(int(stat.parent.name))
    return kids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_a_killed_build_leaves_no_pool_workers_behind(tmp_path, volume_files):
    cmd = [sys.executable, "-m", "dvao.cli.main", "dataset", "build", str(volume_files[0])]
    cmd += ["--out", str(tmp_path / "w"), "--tfs-per-volume", "40", "--size", "12"]
    cmd += ["--rays", "16", "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(item_files(tmp_path / "w")) < 1:
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.02)
        workers = _children(proc.pid)
        assert len(workers) >= 2  # the pool (and multiprocessing's resource tracker)
    finally:
        proc.kill()  # the parent alone, as the OOM killer or `kill -9 PID` would
        proc.wait()

    def running() -> list[int]:
        return [w for w in workers if _state(w) not in (None, "Z")]

    deadline = time.time() + 20
    while time.time() < deadline and running():
        time.sleep(0.1)
    assert not running(), f"processes {running()} outlived their killed parent"
