"""The viewer's AO grid follows the scan's physical extent: near-cubic AO voxels on a thick-slice
scan, never finer than the scan, on the same world box."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.viewer.session import Session, SessionConfig
from dvao.volume import Volume


def test_a_thick_slice_scan_gets_near_cubic_ao_voxels():
    data = np.random.default_rng(0).random((46, 128, 128), np.float32)
    volume = Volume(data, spacing=(3.0, 0.84, 0.84))  # bonelab's leg CT, in plane 4× coarser
    session = Session(volume, "leg", SessionConfig(max_ao=32))
    try:
        ao = session.ao_volume
        # 138 × 107.5 × 107.5 mm: 4.3 mm AO voxels on every axis (by voxel counts alike it was
        # 12 × 32 × 32: 11.5 mm along z against 3.4 mm in plane)
        assert ao.shape == (32, 25, 25)
        assert max(ao.spacing) / min(ao.spacing) == pytest.approx(1.0, abs=0.02)
        extent = [n * s for n, s in zip(ao.shape, ao.spacing)]
        assert extent == pytest.approx([46 * 3.0, 128 * 0.84, 128 * 0.84])
        assert session.reduced
    finally:
        session.close()


def test_the_ao_grid_never_refines_an_axis():
    volume = Volume(np.zeros((10, 200, 200), np.float32) + np.arange(200) / 200, spacing=(5, 1, 1))
    session = Session(volume, "thin", SessionConfig(max_ao=128))
    try:
        assert session.ao_volume.shape == (10, 128, 128)  # 50 mm of z would hold 32 voxels
    finally:
        session.close()


def test_stages_with_a_preview_grid():
    from dvao.viewer.jobs import stage_mode, stages_for

    assert stages_for("dvao", True, preview=True) == ["dvao/preview", "dvao", "mc"]
    assert stages_for("lao", False, preview=True) == ["lao/preview", "lao"]
    assert stages_for("none", True, preview=True) == []
    assert stage_mode("lao/preview") == ("lao", True) and stage_mode("mc") == ("mc", False)


def test_each_edit_shows_the_preview_grid_first_then_the_ao_grid():
    from dvao.tf import TransferFunction
    from dvao.viewer import protocol

    z, y, x = np.mgrid[:40, :80, :80].astype(np.float32)
    data = np.clip(1 - np.sqrt((x - 40) ** 2 + (y - 40) ** 2 + (z - 20) ** 2) / 30, 0, 1)
    session = Session(Volume(data, spacing=(2.0, 1.0, 1.0)), "ball", SessionConfig(preview_ao=20))
    try:
        assert session.info()["ao_shape"] == [40, 80, 80]  # within 256: the scan's own grid
        assert session.info()["preview_shape"] == [20, 20, 20]
        tf = TransferFunction([(0.0, 0.0), (0.3, 0.0), (0.6, 0.8), (1.0, 0.9)], [])
        job = session.jobs.submit(tf, "lao", refine=False)
        assert session.jobs.wait_idle(120)
        done = [e for e in session.jobs.events(0)[0] if e["job"] == job and e["state"] == "done"]
        for e in done:
            protocol.validate("AOEvent", e)
        assert [(e["preview"], e["grid"], e["final"]) for e in done] == [
            (True, [20, 20, 20], False),
            (False, [40, 80, 80], True),
        ]
        assert session.jobs.result(done[-1]["seq"]).shape == (40, 80, 80)
    finally:
        session.close()
