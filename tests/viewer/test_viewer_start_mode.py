"""The AO mode a page starts in: ``--ao-mode``, default auto, in /api/info,
falling back to auto where the asked mode cannot run."""

from __future__ import annotations

import pytest

from dvao.cli.main import main
from dvao.viewer import session
from dvao.viewer.protocol import AO_MODES, schema


@pytest.mark.parametrize(
    ("asked", "model", "starts"),
    [
        (None, "default", "auto"),
        ("none", "default", "none"),
        ("lao", "default", "lao"),
        ("dvao", "default", "dvao"),
        ("dvao", "/no/such/model", "auto"),  # DVAO cannot run: the page starts in auto
    ],
)
def test_the_start_mode_is_in_the_info(asked, model, starts):
    changes = {"start_mode": asked} if asked else {}
    config = session.SessionConfig(max_ao=16, preview_ao=0, model=model, **changes)
    info = session.Session.open(None, config).info()
    assert info["start_mode"] == starts


def test_the_start_modes_are_the_menus_and_an_unknown_one_is_refused(capsys):
    assert AO_MODES == ("none", "auto", "lao", "dvao", "mc")
    assert schema()["$defs"]["Info"]["properties"]["start_mode"]["enum"] == list(AO_MODES)
    assert set(session.available_methods()) == set(AO_MODES)
    with pytest.raises(SystemExit) as exited:
        main(["view", "--ao-mode", "fast", "--no-browser"])
    assert exited.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--ao-mode" in err[0], err
