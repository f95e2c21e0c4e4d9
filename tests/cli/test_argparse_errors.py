"""A bad command line is one line on stderr with exit 2, as every other dvao error (argparse
prints its whole usage block by default)."""

from __future__ import annotations

import pytest

from dvao.cli.main import main


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["ao"], "required"),
        (["ao", "v.nrrd", "--tf", "ramp", "-o", "x.nrrd", "--rays", "many"], "--rays"),
        (["ao", "v.nrrd", "--tf", "ramp", "-o", "x.nrrd", "--no-such-option"], "unrecognized"),
        (["ao", "v.nrrd", "--tf", "ramp", "-o", "x.nrrd", "--precision", "fp64"], "invalid choice"),
        (["denoiser", "train", "a", "b", "c", "--steps", "x"], "--steps"),
        (["no-such-command"], "invalid choice"),
        (["bench", "quality", "--grid"], "--grid"),
    ],
)
def test_a_bad_command_line_is_one_line(capsys, argv, words):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dvao: error: ") and words in err[0], err
    assert "--help" in err[0]
