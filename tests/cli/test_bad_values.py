"""Bad values are refused in one line with exit 2 before any work (issue 27, items 10 and 12)."""

from __future__ import annotations

import pytest

from dvao.cli.main import main
from dvao.samples import SAMPLE_VOLUME


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["denoiser", "items", "{tmp}/items", SAMPLE_VOLUME, "--shard", "0", "0"], "--shard"),
        (["denoiser", "items", "{tmp}/items", SAMPLE_VOLUME, "--shard", "2", "2"], "--shard"),
        (["bench", "quality", SAMPLE_VOLUME, "--only", "nope"], "--only"),
        (["bench", "quality", SAMPLE_VOLUME, "--plot", "{tmp}/b.txt"], "--plot"),
        (["bench", "quality", SAMPLE_VOLUME, "--max-tfs", "0"], "--max-tfs"),
    ],
)
def test_a_bad_value_is_one_line_before_any_work(tmp_path, capsys, argv, words):
    rc = main([str(a).replace("{tmp}", str(tmp_path)) for a in argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("dvao: error: "), err
    assert words in lines[0] and "SSIM" not in out  # no method was run
    assert not (tmp_path / "items").exists()
