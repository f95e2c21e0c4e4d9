"""The world-box rule, once: dvao.volume.world and its callers against the cases the viewer's
front-end unit test (test/volume.test.ts, ``worldBox``) also reads."""

import json
from pathlib import Path

import pytest

from dvao.ao import AOSettings, ray_geometry
from dvao.errors import DvaoError
from dvao.render.textures import world_box
from dvao.volume.world import world_frame

CASES = json.loads(
    (Path(__file__).parents[2] / "src/dvao/viewer/frontend/test/world_box_cases.json").read_text(
        encoding="utf-8"
    )
)["cases"]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c['shape']}@{c['spacing']}")
def test_world_box_matches_the_shared_cases(case):
    shape, spacing, bx_by_bz = tuple(case["shape"]), tuple(case["spacing"]), case["box"]
    zyx = bx_by_bz[::-1]
    s, box = world_frame(shape, spacing)
    assert box == pytest.approx(zyx, rel=1e-12)
    assert s == pytest.approx([sp / min(spacing) for sp in spacing], rel=1e-12)
    assert world_box(shape, spacing) == pytest.approx(bx_by_bz, rel=1e-12)
    assert ray_geometry(shape, spacing, AOSettings()).box == pytest.approx(zyx, rel=1e-12)


def test_world_frame_unit_and_refusals():
    s, box = world_frame((4, 4, 4), (1.0, 2.0, 4.0), unit=2.0)
    assert s == (0.5, 1.0, 2.0) and box == (2.0, 4.0, 8.0)
    for bad in [(1, 1), (1, 0, 1), (1, float("nan"), 1)]:
        with pytest.raises(DvaoError, match="spacing must be three positive numbers"):
            world_frame((4, 4, 4), bad)
    with pytest.raises(DvaoError, match="unit must be a positive length"):
        world_frame((4, 4, 4), (1, 1, 1), unit=0)
