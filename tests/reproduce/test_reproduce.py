"""`dvao reproduce` at a tiny scale: 16³ items of synthetic volumes, a few steps, two strategies.

One work folder is built once for the module (the dataset, Table 1's cells); each test then runs
one study on it, as the commands do in order.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from dvao.data.item import read_item
from dvao.errors import DvaoError
from dvao.nn.config import INJECTIONS
from dvao.paper import PAPER_TABLE1
from dvao.train import reproduce as r

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def blob(n: int, seed: int, radius: float = 6.0) -> np.ndarray:
    """A noisy ball off-centre in a noisy background: histogram peaks at ~0.2 and ~0.8."""
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[:n, :n, :n]
    c = n / 2 + rng.uniform(-2, 2, size=3)
    ball = (x - c[2]) ** 2 + (y - c[1]) ** 2 + (z - c[0]) ** 2 < radius**2
    return (np.where(ball, 200.0, 50.0) + rng.normal(0, 8, (n, n, n))).astype(np.float32)


def write_volumes(root, names):
    root.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(names):
        np.save(root / f"{name}.npy", blob(20 + 2 * i, seed=i, radius=5.0 + i))


def tiny_study(tmp, **changes) -> r.Study:
    root = tmp / "data"
    write_volumes(root, ["ct-a", "ct-b", "mr-a", "test-ct", "test-mr", "pinned-extra"])
    validation = tmp / "validation.json"
    from dvao.data.build_item import source_sha256

    validation.write_text(
        json.dumps(
            {
                "volumes": [
                    {"name": "test-ct", "path": "test-ct.npy", "kind": "CT (HU)"}
                    | {"sha256": source_sha256(root / "test-ct.npy")},
                    {"name": "test-mr", "path": "test-mr.npy", "kind": "MR"}
                    | {"sha256": source_sha256(root / "test-mr.npy")},
                ],
                "excluded": ["test-ct.npy", "test-mr.npy", "pinned-extra.npy"],
            }
        )
    )
    settings = dict(
        work=str(tmp / "work"),
        data_root=str(root),
        size=16,
        rays=512,
        tfs_per_volume=2,
        test_tfs=2,
        steps=4,
        seeds=(0, 1),
        filters=2,
        max_filters=8,
        strategies=("preclassified", "global-concat"),
        losses=("dssim2d+mse", "mse"),
        threads=1,
        val_items=2,
        train_volumes=(
            r.VolumeSpec("ct-a.npy", "CT", None, "ct-a"),
            r.VolumeSpec("ct-b.npy", "CT", None, "ct-b"),
            r.VolumeSpec("mr-a.npy", "MR", None, "mr-a"),
        ),
        validation_file=str(validation),
    )
    return r.Study(**(settings | changes))


def snapshot(folder):
    """Every file under ``folder``: its content hash and modification time."""
    return {
        str(p.relative_to(folder)): (
            hashlib.sha256(p.read_bytes()).hexdigest(),
            p.stat().st_mtime_ns,
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A work folder on which Table 1 ran once."""
    tmp = tmp_path_factory.mktemp("reproduce")
    study = tiny_study(tmp)
    result = r.table1(study)
    return study, result


def test_kendall_tau_of_identical_and_reversed_rankings():
    assert r.kendall_tau([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert r.kendall_tau([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    paper = [PAPER_TABLE1["dssim2d+mse"][s][0] for s in INJECTIONS]
    assert r.kendall_tau(paper, paper) == pytest.approx(1.0)
    with pytest.raises(DvaoError):
        r.kendall_tau([1], [1])


def test_rank_agreement_per_seed_against_the_paper():
    loss = "dssim2d"
    paper = {s: v[0] for s, v in PAPER_TABLE1[loss].items()}
    ordered = sorted(paper, key=paper.get)
    cells = {
        loss: {
            s: {
                "ssim2d": {"mean": paper[s]},
                # seed 0 agrees with the paper, seed 1 is its reverse
                "per_seed_ssim2d": [paper[s], 1 - paper[s]],
            }
            for s in ordered
        }
    }
    a = r.rank_agreement(cells, (0, 1))[loss]
    assert a["tau_of_means"] == pytest.approx(1.0)
    assert a["tau_per_seed"] == pytest.approx([1.0, -1.0])
    assert a["tau_spread"]["min"] == pytest.approx(-1.0)


@pytest.mark.isa
def test_table1_cells_hold_their_settings_and_seeds(done):
    study, result = done
    assert set(result["cells"]) == {"dssim2d+mse", "mse"}
    for loss, by in result["cells"].items():
        assert set(by) == {"preclassified", "global-concat"}
        for strategy, cell in by.items():
            assert cell["seeds"] == [0, 1] and len(cell["per_seed_ssim2d"]) == 2
            assert cell["ssim2d"]["min"] <= cell["ssim2d"]["mean"] <= cell["ssim2d"]["max"]
            for seed, folder in zip((0, 1), cell["cells"], strict=True):
                doc = json.loads((study.work_dir / "cells" / folder / "cell.json").read_text())
                s = doc["settings"]
                assert (s["strategy"], s["loss"], s["seed"], s["filters"]) == (
                    strategy,
                    loss,
                    seed,
                    2,
                )
                assert s["steps"] == 4 and s["size"] == 16 and s["early_stopping"] == "off"
                assert doc["train"]["steps"] == 4  # the equal budget was spent in full
                assert doc["seeds"]["weights_data_order_augmentation"] == seed
                assert doc["test"]["items"] == 4  # 2 test volumes × 2 TFs
    assert set(result["rank_agreement"]) == {"dssim2d+mse", "mse"}
    assert -1 <= result["rank_agreement"]["mse"]["tau_of_means"] <= 1
    assert result["best_strategy"] in ("preclassified", "global-concat")
    text = (study.work_dir / "table1.md").read_text()
    assert "Kendall" in text and "(0.875)" in text
    assert "Per strategy, the dssim2d+mse cells:" in text  # the rows of one loss say which
    assert "Best strategy (mean SSIM-2D, dssim2d+mse):" in text
    # the test items are the pinned volumes only; training never saw them
    record = json.loads((study.work_dir / "dataset.json").read_text())
    roles = {v["name"]: v["role"] for v in record["volumes"]}
    assert roles == {"ct-a": "train", "ct-b": "train", "mr-a": "train"} | {
        "test-ct": "test",
        "test-mr": "test",
    }


def test_a_rerun_writes_nothing_new(done):
    study, result = done
    before = snapshot(study.work_dir)
    again = r.table1(study)
    assert snapshot(study.work_dir) == before
    assert json.loads(json.dumps(again)) == json.loads((study.work_dir / "table1.json").read_text())


@pytest.mark.isa
def test_cli_rerun_of_table1_is_a_resume(done, capsys):
    from dvao.cli.main import main

    study, _ = done
    before = snapshot(study.work_dir)
    volumes = [a for v in study.train_volumes for a in ("--train-volume", v.path, v.modality)]
    rc = main(
        ["reproduce", "table1", "--work", study.work, "--data-root", study.data_root]
        + ["--size", "16", "--tfs-per-volume", "2", "--test-tfs", "2", "--steps", "4"]
        + ["--filters", "2", "--max-filters", "8", "--threads", "1", "--val-items", "2"]
        + ["--strategies", "preclassified", "global-concat", "--losses", "dssim2d+mse", "mse"]
        + ["--validation-file", study.validation_file, *volumes]
    )
    assert rc == 0
    assert "Kendall" in capsys.readouterr().out
    assert snapshot(study.work_dir) == before
    rc = main(
        ["reproduce", "dataset", "--work", study.work, "--data-root", study.data_root]
        + ["--size", "16", "--tfs-per-volume", "2", "--test-tfs", "2", "--threads", "1"]
        + ["--validation-file", study.validation_file, *volumes]
    )
    assert rc == 0 and "test:None: 4 items" in capsys.readouterr().out
    assert snapshot(study.work_dir) == before  # the dataset was complete: nothing rebuilt


def test_table2_reuses_table1s_cells(done):
    study, t1 = done
    cell_f2 = study.work_dir / "cells" / t1["cells"]["dssim2d+mse"][t1["best_strategy"]]["cells"][0]
    mtime = (cell_f2 / "cell.json").stat().st_mtime_ns
    result = r.table2(study, filters=(2, 3))
    assert result["settings"]["strategy"] == t1["best_strategy"]  # Table 1's best by default
    assert set(result["rows"]) == {"2", "3"}
    assert result["rows"]["3"]["parameters"] > result["rows"]["2"]["parameters"]
    assert (cell_f2 / "cell.json").stat().st_mtime_ns == mtime  # F = 2 was not trained again
    assert "| 3 |" in (study.work_dir / "table2.md").read_text()


def test_table3_monte_carlo_with_the_ground_truths_rays_is_the_ground_truth(done):
    study, _ = done
    result = r.table3(study, lao_rays=(16,), mc_rays=(16, 512))
    s = result["summary"]
    assert s["mc-512"]["mse"] == 0.0 and s["mc-512"]["max_abs"] == 0.0
    assert s["mc-512"]["ssim2d"] == pytest.approx(1.0, abs=1e-12)
    assert s["mc-16"]["mse"] > 0 and s["lao-16"]["mse"] > 0
    assert result["rebuilt_vs_stored_max_abs"] < 1e-3  # the stored GT is this one, in float16
    assert set(s["dvao"]) == {"ssim2d", "ssim3d", "mse", "ms_median"}
    assert s["dvao"]["ssim2d"]["n"] == 2  # both seeds
    # The floor: the training items' mean AO everywhere (an independent mean of the stored AO).
    train = sorted((study.work_dir / "dataset" / "train").glob("[!.]*.safetensors"))
    mean = np.mean([read_item(f).ao.astype(np.float64).mean() for f in train])
    assert result["constant_ao"] == pytest.approx(mean, rel=1e-6)
    assert s["constant"]["mse"] > s["mc-16"]["mse"]
    assert "constant" in (study.work_dir / "table3.md").read_text()
    before = snapshot(study.work_dir)
    again = r.table3(study, lao_rays=(16,), mc_rays=(16, 512))
    assert json.loads(json.dumps(again)) == json.loads(json.dumps(result))
    assert snapshot(study.work_dir) == before  # measured once


def test_generalization_trains_on_ct_only(done):
    study, _ = done
    result = r.generalization(study)
    assert result["ct_training_volumes"] == ["ct-a", "ct-b"]
    ct, every = result["models"]["ct"], result["models"]["all"]
    assert set(ct["per_volume"]) == {"test-ct", "test-mr"}
    assert ct["per_volume"]["test-mr"]["modality"] == "MR"
    assert ct["train_items"] == 2  # one CT volume trains, the other validates
    assert every["train_items"] > ct["train_items"]
    items = json.loads((study.work_dir / "dataset" / "train-ct" / "manifest.json").read_text())
    assert {it["source_path"].rsplit("/", 1)[-1] for it in items["items"]} == {
        "ct-a.npy",
        "ct-b.npy",
    }
    assert "CT-only" in (study.work_dir / "generalization.md").read_text()


def test_a_pinned_or_excluded_volume_is_refused_for_training(tmp_path):
    for name in ("test-ct.npy", "pinned-extra.npy"):
        study = tiny_study(
            tmp_path, train_volumes=(r.VolumeSpec(name, "CT"), r.VolumeSpec("ct-a.npy", "CT"))
        )
        with pytest.raises(DvaoError, match="pinned validation set"):
            r.prepare_data(study)
        assert not study.train_dir.exists()
    # a copy under another name is the same file
    (tmp_path / "data" / "copy.npy").write_bytes((tmp_path / "data" / "test-mr.npy").read_bytes())
    study = tiny_study(tmp_path, train_volumes=(r.VolumeSpec("copy.npy", "MR"),))
    with pytest.raises(DvaoError, match="pinned validation set"):
        r.prepare_data(study)


def test_cells_recorded_with_the_former_amp_key_are_reused(done):
    study, _ = done
    cells = sorted((study.work_dir / "cells").rglob("cell.json"))
    for path in cells:  # what a work folder from before the precision vocabulary holds
        doc = json.loads(path.read_text())
        precision = doc["settings"].pop("precision")
        doc["settings"]["amp"] = {"float32": "off"}.get(precision, precision)
        path.write_text(json.dumps(doc))
    before = snapshot(study.work_dir / "cells")
    result = r.table1(study)
    assert snapshot(study.work_dir / "cells") == before  # no cell trained or written again
    assert result["settings"]["precision"] == study.resolved_precision()


def test_early_stopping_trains_each_cell_until_it_converges(tmp_path):
    """--early-stop K: a cell stops K validations after its best one, well before the step cap,
    and the table says how many steps each got and which seeds converged."""
    study = tiny_study(
        tmp_path,
        steps=300,
        early_stop=2,
        val_every=1,
        seeds=(0,),
        strategies=("preclassified",),
        losses=("mse",),
    )
    result = r.table1(study)
    cell = result["cells"]["mse"]["preclassified"]
    doc = json.loads((study.work_dir / "cells" / cell["cells"][0] / "cell.json").read_text())
    assert doc["settings"]["early_stopping"] == 2
    assert doc["train"]["stopped"] == "early-stop"
    best = doc["train"]["best_validation"]["step"]
    assert doc["train"]["steps"] == best + 2 < 300  # two validations (one step each) after the best
    assert cell["converged"] == 1 and cell["steps"]["mean"] == doc["train"]["steps"]
    text = (study.work_dir / "table1.md").read_text()
    assert "early stopping after 2 validations without improvement (at most 300 steps)" in text
    assert "| seeds stopped by early stopping | 1/1 |" in text
    assert "Best strategy (mean SSIM-2D, mse): preclassified" in text  # the loss it ran
    assert "Per strategy" not in text  # one loss: the rows need no label
    with pytest.raises(DvaoError, match="early-stop"):
        tiny_study(tmp_path, early_stop=0)
