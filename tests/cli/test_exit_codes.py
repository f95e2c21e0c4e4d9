"""Environment errors and warnings end in one line and exit 2.

Run as a real ``dvao`` process where the failure is in the process's own output streams.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_cases import assert_one_line_error

DVAO = [sys.executable, "-m", "dvao.cli.main"]


def _run(args, **kw):
    return subprocess.run(
        [*DVAO, *map(str, args)], capture_output=True, text=True, timeout=120, **kw
    )


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("json", [False, True])
def test_a_full_standard_output_is_one_line_and_exit_2(tmp_path, json):
    np.save(tmp_path / "v.npy", np.arange(64, dtype=np.float32).reshape(4, 4, 4))
    with open("/dev/full", "w") as full:
        p = subprocess.run(
            [*DVAO, "info", str(tmp_path / "v.npy"), *(["--json"] if json else [])],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    assert_one_line_error(p.returncode, p.stderr, "cannot write the standard output")


def test_a_closed_pipe_ends_quietly(tmp_path):
    np.save(tmp_path / "v.npy", np.arange(64, dtype=np.float32).reshape(4, 4, 4))
    # the reader is gone before dvao writes a byte: the write fails every time, not by chance
    p = subprocess.Popen(
        [*DVAO, "info", str(tmp_path / "v.npy")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.close()
    err = p.stderr.read().decode()
    rc = p.wait(timeout=120)
    assert rc == 141 and err == ""


def test_a_constant_volume_with_a_data_unit_tf_is_one_line_without_a_warning(tmp_path):
    np.save(tmp_path / "const7.npy", np.full((8, 8, 8), 7, np.int16))
    p = _run(["ao", tmp_path / "const7.npy", "--tf", "ct-bone", "-o", tmp_path / "a.nrrd"])
    assert_one_line_error(p.returncode, p.stderr, "const7.npy", "--window")
    assert "RuntimeWarning" not in p.stderr and not (tmp_path / "a.nrrd").exists()


def test_python_warnings_are_shown_as_one_line_without_a_source_path(capsys):
    import warnings

    from dvao.cli import main as cli_main

    with cli_main._one_line_warnings():
        warnings.warn("something odd\nin two lines", RuntimeWarning, stacklevel=1)
    err = capsys.readouterr().err
    assert err == "dvao: warning: something odd in two lines\n"


def test_an_os_error_of_an_output_is_one_line_and_exit_2(tmp_path):
    # a PermissionError / IsADirectoryError raised while writing: no "internal error"
    from dvao.cli import main as cli_main

    assert cli_main._os_error(PermissionError(13, "Permission denied", "/x/y.png")) == (
        "/x/y.png: Permission denied"
    )
    env = {**os.environ, "DVAO_DEBUG": ""}
    (tmp_path / "out.json").mkdir()
    p = _run(["tf", "convert", "ct-bone", tmp_path / "out.json"], env=env)
    assert_one_line_error(p.returncode, p.stderr, "is a folder")
