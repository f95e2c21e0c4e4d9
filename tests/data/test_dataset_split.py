import numpy as np

from dvao.data.dataset import Augmentation, augment, sample_augmentation, split_by_volume


def manifest(volumes=10, tfs=3):
    return {
        "items": [
            {"name": f"v{v}-tf{k}", "source_sha256": f"{v:064x}", "source_path": f"/v{v}"}
            for v in range(volumes)
            for k in range(tfs)
        ]
    }


def test_split_is_by_volume_deterministic_and_about_80_20():
    m = manifest()
    s = split_by_volume(m, seed=3)
    assert s == split_by_volume(m, seed=3)
    assert len(s.val_volumes) == 2 and len(s.train_volumes) == 8
    assert set(s.train_volumes).isdisjoint(s.val_volumes)
    vol = {it["name"]: it["source_path"] for it in m["items"]}
    assert {vol[n] for n in s.val} == set(s.val_volumes)
    assert {vol[n] for n in s.train} == set(s.train_volumes)
    assert len(s.train) + len(s.val) == 30
    # the seed decides: over a few seeds the validation volumes change, and each seed repeats
    others = {tuple(sorted(split_by_volume(m, seed=k).val_volumes)) for k in range(1, 6)}
    assert len(others | {tuple(sorted(s.val_volumes))}) > 1
    assert split_by_volume(m, seed=4).val_volumes == split_by_volume(m, seed=4).val_volumes
    # two volumes: one each way
    s2 = split_by_volume(manifest(volumes=2), seed=0)
    assert len(s2.val_volumes) == 1 and len(s2.train_volumes) == 1


def test_augmentation_is_replayable_and_matches_numpy(rng):
    a = sample_augmentation(7, 2, 5)
    assert a == sample_augmentation(7, 2, 5)
    draws = {sample_augmentation(7, e, i) for e in range(4) for i in range(20)}
    assert len(draws) > 20  # 48 possible: permutations × flips are really drawn
    v = rng.random((3, 4, 5))
    out = augment(v, Augmentation((2, 0, 1), (True, False, True)))
    assert out.shape == (5, 3, 4)
    assert np.array_equal(out, np.transpose(v, (2, 0, 1))[::-1, :, ::-1])
    # same parameters on input and target keep voxel correspondence
    w = v * 2 + 1
    assert np.array_equal(augment(w, a), augment(v, a) * 2 + 1)
