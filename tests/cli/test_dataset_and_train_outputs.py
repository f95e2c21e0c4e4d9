"""``dataset build`` and ``train``: outputs never land on inputs, output and file errors are one
line and exit 2, nothing to build is an error, and a fresh run's log starts afresh."""

from __future__ import annotations

import json

import pytest
from cli_cases import TRAIN, assert_one_line_error, make_dataset, snapshot

pytestmark = pytest.mark.usefixtures("one_torch_thread")

BUILD = ["--size", "16", "--rays", "4", "--tfs-per-volume", "1", "--no-progress"]


@pytest.mark.parametrize("target", ["vol.nrrd", "tiff", "dicom", "tiff/sub"])
def test_dataset_build_never_writes_into_an_input(work, dvao, target):
    volume = work / ("tiff" if target.startswith("tiff") else target)
    before = snapshot(work)
    rc, _, err = dvao("dataset", "build", volume, "--out", work / target, *BUILD)
    assert_one_line_error(rc, err)
    assert snapshot(work) == before
    assert not (work / "tiff" / "sub").exists()


@pytest.mark.parametrize("inside", [False, True])
def test_train_never_writes_its_run_into_the_dataset(tmp_path, dvao, inside):
    data = make_dataset(tmp_path / "data")
    before = snapshot(tmp_path)
    out = data / "run" if inside else data
    rc, _, err = dvao("train", "--data", data, "--out", out, "--steps", "1", *TRAIN)
    assert_one_line_error(rc, err, "would overwrite or join the input")
    assert snapshot(tmp_path) == before


def test_dataset_build_of_nothing_is_refused_and_creates_no_folder(tmp_path, dvao):
    rc, _, err = dvao("dataset", "build", "/nonexistent.nii", "--out", tmp_path / "d", *BUILD)
    assert_one_line_error(rc, err, "/nonexistent.nii", "nothing was built")
    assert not (tmp_path / "d").exists()


def test_dataset_build_of_only_unreadable_volumes_is_refused(tmp_path, dvao):
    (tmp_path / "bad.npy").write_bytes(b"not numpy at all")
    rc, _, err = dvao("dataset", "build", tmp_path / "bad.npy", "--out", tmp_path / "d", *BUILD)
    assert rc == 2 and err.strip().splitlines()[-1].startswith("dvao: error: none of the 1")
    assert "Traceback" not in err


@pytest.mark.parametrize("content", ["[1]", '{"config": [1]}', "{"])
def test_a_corrupt_build_file_is_one_line(work, dvao, content):
    (work / "d").mkdir()
    (work / "d" / "build.json").write_text(content)
    rc, _, err = dvao("dataset", "build", work / "vol.nrrd", "--out", work / "d", *BUILD)
    assert_one_line_error(rc, err, "build.json")
    rc, _, err = dvao("dataset", "info", work / "d")
    assert_one_line_error(rc, err, "build.json")


@pytest.mark.parametrize("content", ["[1]", '{"items": 3}', '{"items": [1], "hash": "x"}'])
def test_a_corrupt_manifest_is_one_line_for_train(tmp_path, dvao, content):
    data = make_dataset(tmp_path / "data")
    (data / "manifest.json").write_text(content)
    rc, _, err = dvao("train", "--data", data, "--out", tmp_path / "run", "--steps", "1", *TRAIN)
    assert_one_line_error(rc, err, "manifest.json")


def test_output_folders_that_cannot_be_written_are_one_line(work, dvao, tmp_path):
    rc, _, err = dvao("dataset", "build", work / "vol.nrrd", "--out", work / "vol.npy", *BUILD)
    assert_one_line_error(rc, err, "is a file")
    rc, _, err = dvao("dataset", "build", work / "vol.nrrd", "--out", "/proc/dvao-d", *BUILD)
    assert_one_line_error(rc, err, "/proc")
    data = make_dataset(tmp_path / "data")
    rc, _, err = dvao("train", "--data", data, "--out", "/proc/dvao-run", "--steps", "1", *TRAIN)
    assert_one_line_error(rc, err, "/proc")
    rc, _, err = dvao("train", "--data", data, "--out", work / "vol.npy", "--steps", "1", *TRAIN)
    assert_one_line_error(rc, err, "is a file")


def test_a_network_too_large_to_train_is_refused_before_it_is_built(tmp_path, dvao):
    data = make_dataset(tmp_path / "data")
    args = ["--filters", "100000", "--max-filters", "100000", "--threads", "1", "--no-progress"]
    rc, _, err = dvao("train", "--data", data, "--out", tmp_path / "run", "--steps", "1", *args)
    assert_one_line_error(rc, err, "parameters", "GiB")
    assert not (tmp_path / "run").exists()


def test_a_fresh_run_does_not_continue_the_log_of_a_run_killed_before_its_checkpoint(
    tmp_path, dvao
):
    data = make_dataset(tmp_path / "data")
    run = tmp_path / "run"
    run.mkdir()
    # what a run killed after logging step 1 and before its first checkpoint leaves behind
    (run / "log.jsonl").write_text(json.dumps({"step": 1, "loss": 0.5}) + "\n" + '{"step": 2, "lo')
    rc, _, err = dvao("train", "--data", data, "--out", run, "--steps", "2", *TRAIN)
    assert rc == 0, err
    entries = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert {"step": 1, "loss": 0.5} not in entries
    train_steps = [e["step"] for e in entries if "val" not in e]
    assert train_steps == sorted(set(train_steps)) and train_steps, entries


def test_files_written_through_atomic_paths_honour_the_umask(tmp_path, dvao):
    import os

    data = make_dataset(tmp_path / "data")
    run = tmp_path / "run"
    old = os.umask(0o022)
    try:
        rc, _, err = dvao(
            "train", "--data", data, "--out", run, "--steps", "2", "--checkpoint-every", "1", *TRAIN
        )
    finally:
        os.umask(old)
    assert rc == 0, err
    files = [p for p in [*data.rglob("*"), *run.rglob("*")] if p.is_file()]
    assert any(p.suffix == ".safetensors" for p in files)
    modes = {str(p.relative_to(tmp_path)): oct(p.stat().st_mode & 0o777) for p in files}
    assert set(modes.values()) == {"0o644"}, modes
    assert not [p for p in run.rglob(".*")], "temporaries left behind"


def test_a_corrupt_manifest_is_one_line_for_evaluate(tmp_path, dvao, model_dir):
    data = make_dataset(tmp_path / "data")
    (data / "manifest.json").write_text("[1]")
    rc, _, err = dvao("evaluate", "--data", data, "--model", model_dir, "--no-lao")
    assert_one_line_error(rc, err, "manifest.json")
