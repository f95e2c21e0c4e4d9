"""Bad values are refused in one line with exit 2 before any work or any write."""

from __future__ import annotations

import pytest

from dvao.cli.main import main
from dvao.samples import SAMPLE_VOLUME


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["denoiser", "items", "{tmp}/items", SAMPLE_VOLUME, "--shard", "0", "0"], "--shard"),
        (["denoiser", "items", "{tmp}/items", SAMPLE_VOLUME, "--shard", "2", "2"], "--shard"),
        (["denoiser", "items", "{tmp}/items", SAMPLE_VOLUME, "--items", "1", "2"], "--items"),
        (
            ["denoiser", "items", "{tmp}/items", SAMPLE_VOLUME, "--items", "1", "0", "0", "-1"],
            "--items",
        ),
        (["bench", "quality", SAMPLE_VOLUME, "--only", "nope"], "--only"),
        (["bench", "quality", SAMPLE_VOLUME, "--plot", "{tmp}/b.txt"], "--plot"),
        (["bench", "quality", SAMPLE_VOLUME, "--max-tfs", "0"], "--max-tfs"),
        (
            ["reproduce", "table3", "--data-root", "{tmp}", "--work", "{tmp}/w", "--seeds", "-1"],
            "seeds",
        ),
        (
            [
                "reproduce",
                "table3",
                "--data-root",
                "{tmp}",
                "--work",
                "{tmp}/w",
                "--val-every",
                "0",
            ],
            "val-every",
        ),
        (
            ["reproduce", "table3", "--data-root", "{tmp}", "--work", "{tmp}/w", "--threads", "0"],
            "threads",
        ),
        (
            ["reproduce", "table3", "--data-root", "{tmp}", "--work", "{tmp}/w", "--lao-rays", "0"],
            "--lao-rays",
        ),
        (
            ["reproduce", "table3", "--data-root", "{tmp}", "--work", "{tmp}/w", "--mc-rays", "0"],
            "--mc-rays",
        ),
        (
            [
                "reproduce",
                "table3",
                "--data-root",
                "{tmp}",
                "--work",
                "{tmp}/w",
                "--strategy",
                "foo",
            ],
            "--strategy",
        ),
        (
            [
                "reproduce",
                "dataset",
                "--data-root",
                "{tmp}",
                "--work",
                "{tmp}/w",
                "--train-volume",
                "{tf}",
                "CT",
            ],
            "not a volume",
        ),
        (["bench", "quality", "--set", "{tf}"], "not a pinned validation set"),
        (
            [
                "reproduce",
                "dataset",
                "--data-root",
                "{tmp}",
                "--work",
                "{tmp}/w",
                "--validation-file",
                "{tf}",
            ],
            "not a pinned",
        ),
        (
            [
                "reproduce",
                "dataset",
                "--data-root",
                "{tmp}",
                "--work",
                "{tmp}/dcm/w",
                "--train-volume",
                "{tmp}/dcm",
                "CT",
            ],
            "join the input",
        ),
    ],
)
def test_a_bad_value_is_one_line_before_any_work(tmp_path, capsys, argv, words):
    (tmp_path / "dcm").mkdir()
    tf = SAMPLE_VOLUME.with_name("bone_tf.json")
    rc = main([str(a).replace("{tmp}", str(tmp_path)).replace("{tf}", str(tf)) for a in argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("dvao: error: "), err
    assert words in lines[0] and "SSIM" not in out  # no method was run
    assert not (tmp_path / "items").exists() and not (tmp_path / "w").exists()
    assert not (tmp_path / "dcm" / "w").exists()


def test_dataset_build_on_a_full_disk_fails_in_one_line_and_leaves_no_broken_item(
    full_disk, capsys
):
    """A dataset build on a full disk ends in one line and exit 2 (not a SafetensorError)."""
    out = full_disk.path / "ds"
    args = ["dataset", "build", str(SAMPLE_VOLUME), "--out", str(out), "--size", "32"]
    full_disk.fill(leave=30_000)  # an item of 32³ float16 volumes is ~200 KB
    rc = main([*args, "--rays", "8", "--tfs-per-volume", "2", "--no-progress"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and lines and lines[-1].startswith("dvao: error: "), lines
    assert "Traceback" not in "\n".join(lines)
    assert not list(out.glob("*.safetensors"))  # no broken item under a final name
