"""Denoiser items, training (resume bit for bit), model folders and the learned front door."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dvao.ao import GROUND_TRUTH, monte_carlo_ao
from dvao.data.denoise import GridPlan, build_items, read_item
from dvao.errors import DvaoError
from dvao.infer import Method, ambient_occlusion
from dvao.models import load_denoiser, model_kind, save_denoiser
from dvao.nn.denoiser import AODenoiser, DenoiserConfig
from dvao.tf import TransferFunction
from dvao.tf.formats import tf_from_document
from dvao.train.denoiser import DenoiserTraining, train_denoiser
from dvao.volume import Volume, load_volume, normalize
from dvao.volume.grid import resample_to_grid

pytestmark = pytest.mark.usefixtures("one_torch_thread")

PLAN = (GridPlan(16, 20, 2), GridPlan(20, 24, 1))


@pytest.fixture(scope="module")
def volumes(tmp_path_factory):
    d = tmp_path_factory.mktemp("vols")
    rng = np.random.default_rng(0)
    paths = []
    for i in range(2):
        z, y, x = np.mgrid[:24, :28, :20].astype(np.float32)
        blob = np.exp(-((z - 12) ** 2 + (y - 14 + i) ** 2 + (x - 10) ** 2) / (20 + 10 * i))
        p = d / f"blob{i}.npy"
        np.save(p, (blob + 0.2 * rng.random(blob.shape)).astype(np.float32))
        paths.append(p)
    return paths


@pytest.fixture(scope="module")
def items(volumes, tmp_path_factory):
    out = tmp_path_factory.mktemp("items")
    assert build_items(volumes, out / "train", PLAN, log=lambda *a: None) == 6
    assert build_items(volumes[:1], out / "tune", PLAN, seed=5, log=lambda *a: None) == 3
    return out


def test_an_item_is_the_volume_on_its_grid_with_its_hints_and_ground_truth(volumes, items):
    f = sorted((items / "train").glob("blob0-*.safetensors"))[0]
    it = read_item(f)
    meta, a = it["meta"], it["arrays"]
    v = resample_to_grid(load_volume(volumes[0]), meta["grid"])
    assert list(v.shape) == meta["shape"] == list(a["ao"].shape)
    tf = tf_from_document(meta["tf"])
    lut = tf.lookup_table()
    gt = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH)
    np.testing.assert_allclose(a["ao"], gt, atol=5e-4)  # float16 storage
    hint = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=8))
    np.testing.assert_allclose(a["hint_8"], hint, atol=5e-4)


def test_a_second_build_writes_nothing_and_items_are_deterministic(volumes, items, tmp_path):
    assert build_items(volumes, items / "train", PLAN, log=lambda *a: None) == 0
    build_items(volumes[:1], tmp_path, PLAN, log=lambda *a: None)
    for f in tmp_path.glob("*.safetensors"):
        a, b = read_item(f)["arrays"], read_item(items / "train" / f.name)["arrays"]
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])


def _settings(**kw):
    base = dict(steps=6, batch=2, patch=16, eval_every=3, threads=1, warmup=2)
    base["model"] = DenoiserConfig(filters=(4, 8)).to_dict()
    return DenoiserTraining(**{**base, **kw})


@pytest.mark.isa
def test_training_resumes_bit_for_bit(items, tmp_path):
    from dvao.nn.precision import resolve_precision

    full = train_denoiser(items / "train", items / "tune", tmp_path / "a", _settings(), log=print)
    assert full["precision"] == resolve_precision("auto", "cpu")  # the default, made concrete
    assert load_denoiser(tmp_path / "a" / "best")[1]["precision_resolved"] == full["precision"]
    part = _settings(steps=3)
    train_denoiser(items / "train", items / "tune", tmp_path / "b", part, log=print)
    rest = train_denoiser(
        items / "train", items / "tune", tmp_path / "b", _settings(), resume=True, log=print
    )
    assert [h["loss"] for h in full["history"]] == [h["loss"] for h in rest["history"]]
    wa = load_denoiser(tmp_path / "a" / "best")[0].state_dict()
    wb = load_denoiser(tmp_path / "b" / "best")[0].state_dict()
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0)


def test_a_kill_between_a_checkpoint_and_last_json_resumes_from_the_one_before(
    items, tmp_path, monkeypatch
):
    """The checkpoint of step 6 is written, the process dies before last.json names it; the
    resume starts from the complete step-3 checkpoint and ends where a straight run does."""
    from dvao.train import checkpoint

    settings = _settings(steps=9)
    full = train_denoiser(items / "train", items / "tune", tmp_path / "a", settings, log=print)
    real, calls = checkpoint.atomic_write_text, []

    def dies_at_the_second_last_json(path, text):
        if Path(path).name == "last.json":
            calls.append(path)
            if len(calls) == 2:
                raise KeyboardInterrupt("killed between the checkpoint and last.json")
        return real(path, text)

    monkeypatch.setattr(checkpoint, "atomic_write_text", dies_at_the_second_last_json)
    with pytest.raises(KeyboardInterrupt):
        train_denoiser(items / "train", items / "tune", tmp_path / "b", settings, log=print)
    monkeypatch.setattr(checkpoint, "atomic_write_text", real)
    run = tmp_path / "b"
    assert json.loads((run / "last.json").read_text())["step"] == 3
    assert (run / "checkpoints" / "step-00000006" / "state.json").is_file()  # complete, unnamed
    rest = train_denoiser(items / "train", items / "tune", run, settings, resume=True, log=print)
    assert [h["loss"] for h in full["history"]] == [h["loss"] for h in rest["history"]]
    assert full["best"] == rest["best"]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "step-00000006",
        "step-00000009",
    ]
    a = (tmp_path / "a" / "best" / "model.safetensors").read_bytes()
    assert (run / "best" / "model.safetensors").read_bytes() == a


def test_a_run_checkpoints_like_the_papers_network(items, tmp_path):
    """One format for both kinds: checkpoints/step-N holds a denoiser model folder, Adam's moments
    and the loop state; log.jsonl a line per step and per scoring; the run loads as a model."""
    from dvao.models import DENOISER, load, model_kind

    run = tmp_path / "run"
    train_denoiser(items / "train", items / "tune", run, _settings(), log=print)
    last = json.loads((run / "last.json").read_text())
    assert last == {"checkpoint": "checkpoints/step-00000006", "step": 6}
    ckpt = run / last["checkpoint"]
    assert model_kind(ckpt) == DENOISER and load(run).kind == DENOISER
    state = json.loads((ckpt / "state.json").read_text())
    assert "slow" not in state["optimizer"] and set(state["optimizer"]["state"]) == {
        str(i) for i in range(len(list(load(run).network.parameters())))
    }
    assert [h["step"] for h in state["loop"]["history"]] == [3, 6]
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [e["step"] for e in log if "loss" in e] == [1, 2, 3, 4, 5, 6]
    assert [e["step"] for e in log if "val" in e] == [3, 6]


def test_a_run_in_the_former_checkpoint_format_is_refused_in_one_line(items, tmp_path):
    (tmp_path / "last.json").write_text('{"weights": "last-00000003.safetensors", "step": 3}')
    (tmp_path / "settings.json").write_text(json.dumps({}))
    with pytest.raises(DvaoError, match="cannot continue"):
        train_denoiser(
            items / "train", items / "tune", tmp_path, _settings(), resume=True, log=print
        )


@pytest.mark.parametrize(
    ("change", "named"),
    [({"lr": 0.5}, "lr"), ({"model": DenoiserConfig(filters=(4, 16)).to_dict()}, "model")],
)
def test_a_resume_with_other_settings_is_refused_in_one_line(items, tmp_path, change, named):
    train_denoiser(items / "train", items / "tune", tmp_path, _settings(steps=3), log=print)
    before = (tmp_path / "settings.json").read_text()
    with pytest.raises(DvaoError, match=f"these differ: {named}"):
        train_denoiser(
            items / "train", items / "tune", tmp_path, _settings(**change), resume=True, log=print
        )
    assert (tmp_path / "settings.json").read_text() == before
    # steps (how far), threads and eval_every may change
    train_denoiser(
        items / "train", items / "tune", tmp_path, _settings(steps=4), resume=True, log=print
    )


def test_a_second_run_into_the_same_folder_is_refused(items, tmp_path):
    train_denoiser(items / "train", items / "tune", tmp_path, _settings(steps=3), log=print)
    with pytest.raises(DvaoError, match="resume"):
        train_denoiser(items / "train", items / "tune", tmp_path, _settings(steps=3), log=print)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    torch.manual_seed(0)
    model = AODenoiser(DenoiserConfig(hint_rays=4, filters=(4, 8)))
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return save_denoiser(tmp_path_factory.mktemp("model") / "m", model, {"about": "test"})


def test_model_folder_round_trip(model_dir):
    assert model_kind(model_dir) == "denoiser"
    model, doc = load_denoiser(model_dir)
    assert doc["kind"] == "denoiser" and doc["model"]["hint_rays"] == 4


def test_nan_weights_are_refused(model_dir, tmp_path):
    from safetensors.torch import load_file, save_file

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.json").write_text((model_dir / "config.json").read_text())
    w = load_file(str(model_dir / "model.safetensors"))
    next(iter(w.values()))[...] = float("nan")
    save_file(w, str(bad / "model.safetensors"))
    with pytest.raises(DvaoError, match="NaN"):
        load_denoiser(bad)


@pytest.mark.parametrize("hint_step", [None, 1.0])
def test_learned_method_is_hint_plus_network(model_dir, hint_step, tmp_path):
    if hint_step is not None:  # the same weights, told to take a hint at another step
        model, doc = load_denoiser(model_dir)
        config = DenoiserConfig.from_dict({**doc["model"], "hint_step": hint_step})
        moved = AODenoiser(config)
        moved.load_state_dict(model.state_dict())
        model_dir = save_denoiser(tmp_path / "m", moved, {"about": "test"})
    rng = np.random.default_rng(1)
    v = normalize(Volume(rng.random((14, 18, 16), np.float32)))
    tf = TransferFunction([(0.0, 0.0), (0.5, 0.0), (0.7, 0.8), (1.0, 0.8)], [])
    r = ambient_occlusion(v, tf, Method("dvao", model=str(model_dir)), precision="float32")
    model, _ = load_denoiser(model_dir)
    lut = tf.lookup_table()
    hint = monte_carlo_ao(
        v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=4, step=hint_step or 0.5)
    )
    from dvao.tf import lookup

    with torch.no_grad():
        want = model(
            torch.from_numpy(lookup(lut, v.data))[None, None], torch.from_numpy(hint)[None, None]
        )[0, 0].numpy()
    np.testing.assert_allclose(r.ao, want, atol=1e-6)
    assert r.record["kind"] == "denoiser" and r.record["rays"] == 4
    assert np.abs(r.ao - hint).max() > 1e-4  # the network does change the estimate


def test_dvao_ao_and_predict_give_the_same_volume(model_dir, tmp_path):
    from dvao.cli.main import main

    rng = np.random.default_rng(2)
    np.save(tmp_path / "v.npy", rng.random((12, 16, 14), np.float32))
    (tmp_path / "tf.json").write_text(
        json.dumps({"Points": [0, 0, 0.5, 0, 0.5, 0, 0.5, 0, 0.7, 0.8, 0.5, 0, 1, 0.8, 0.5, 0]})
    )
    v, tf = str(tmp_path / "v.npy"), str(tmp_path / "tf.json")
    common = ["--tf", tf, "--json"]
    assert (
        main(
            [
                "ao",
                v,
                *common,
                "--method",
                "dvao",
                "--model",
                str(model_dir),
                "-o",
                str(tmp_path / "a.npy"),
            ]
        )
        == 0
    )
    assert (
        main(["predict", v, *common, "--model", str(model_dir), "-o", str(tmp_path / "b.npy")]) == 0
    )
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))


def test_the_large_grid_range_numbers_its_items_apart_from_the_others():
    from dvao.data.denoise import DEFAULT_PLAN, plan_items

    sha = "ab" * 32
    three = plan_items(DEFAULT_PLAN[:3], 0, sha)
    large = DEFAULT_PLAN[3]
    four = plan_items(DEFAULT_PLAN[:3] + (GridPlan(large.low, large.high, 2, large.first),), 0, sha)
    assert four[: len(three)] == three and len(four) == len(three) + 2
    assert [k for k, _ in four[len(three) :]] == [1000, 1001]
    assert all(large.low <= g <= large.high for _, g in four[len(three) :])
    assert plan_items(DEFAULT_PLAN, 0, sha) == three  # the default asks for none of the large
    # Asked alone (the other counts 0), the large items keep their numbers: they can be added to
    # a folder of the default items without colliding with item 0.
    zero = tuple(GridPlan(g.low, g.high, 0) for g in DEFAULT_PLAN[:3])
    alone = zero + (GridPlan(large.low, large.high, 2, large.first),)
    assert plan_items(alone, 0, sha) == four[len(three) :]


def test_a_run_inside_the_item_folder_is_refused(items):
    with pytest.raises(DvaoError, match="item folder"):
        train_denoiser(items / "train", items / "tune", items / "train" / "run", _settings())


def test_items_into_an_input_folder_are_refused(tmp_path, capsys):
    from dvao.cli.main import main

    series = tmp_path / "series"
    series.mkdir()
    np.save(series / "a.npy", np.zeros((4, 4, 4), np.float32))
    assert main(["denoiser", "items", str(series / "sub"), str(series)]) == 2
    assert "join the input" in capsys.readouterr().err and not (series / "sub").exists()


def test_a_run_can_start_from_an_exported_model(items, tmp_path):
    torch.manual_seed(3)
    start = AODenoiser(DenoiserConfig(filters=(4, 8)))
    with torch.no_grad():
        for p in start.parameters():
            p.add_(0.05 * torch.randn_like(p))
    folder = save_denoiser(tmp_path / "start", start, {})
    frozen = _settings(steps=3, lr=0.0, lr_final=0.0)
    train_denoiser(
        items / "train", items / "tune", tmp_path / "run", frozen, init=folder, log=print
    )
    got = load_denoiser(tmp_path / "run" / "best")[0].state_dict()
    for k, v in start.state_dict().items():
        torch.testing.assert_close(got[k], v, rtol=0, atol=0)
    # the same weights may start a run on another hint (16 rays at step 1)
    moved = DenoiserConfig(filters=(4, 8), hint_rays=16, hint_step=1.0).to_dict()
    train_denoiser(
        items / "train",
        items / "tune",
        tmp_path / "run16",
        _settings(steps=3, lr=0.0, lr_final=0.0, model=moved),
        init=folder,
        log=print,
    )
    model16 = load_denoiser(tmp_path / "run16" / "best")[0]
    assert (model16.config.hint_rays, model16.config.hint_step) == (16, 1.0)
    for k, v in start.state_dict().items():
        torch.testing.assert_close(model16.state_dict()[k], v, rtol=0, atol=0)
    other = _settings(model=DenoiserConfig(filters=(4, 8, 8)).to_dict())
    with pytest.raises(DvaoError, match="architecture"):
        train_denoiser(items / "train", items / "tune", tmp_path / "r2", other, init=folder)


def test_written_files_honour_the_umask(items, model_dir):
    import os
    import stat

    mask = os.umask(0o022)
    os.umask(mask)
    for f in [*(items / "train").glob("*.safetensors"), model_dir / "model.safetensors"]:
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask, f


def test_a_writers_hidden_temporary_is_not_read_as_an_item(items, tmp_path):
    import shutil

    from dvao.train.denoiser import load_items

    folder = tmp_path / "train"
    shutil.copytree(items / "train", folder)
    # what a build killed mid-write leaves: atomic_path's temporary keeps the ".safetensors" suffix
    (folder / ".blob0-x.safetensors.part-99999-abc.safetensors").write_bytes(b"\x00" * 8)
    assert len(load_items(folder, 8)) == 6


def test_items_built_before_a_hint_was_added_get_it(volumes, items, tmp_path):
    import shutil

    from dvao.data.denoise import HINTS, write_item
    from dvao.nn.denoiser import hint_key

    folder = tmp_path / "old"
    shutil.copytree(items / "train", folder)
    f = sorted(folder.glob("blob1-*.safetensors"))[0]
    it = read_item(f)
    want = it["arrays"].pop("hint_16_step1")
    old_ao = it["arrays"]["ao"].copy()
    write_item(f, it)
    assert build_items(volumes, folder, PLAN, log=lambda *a: None) == 1  # that file only
    back = read_item(f)["arrays"]
    np.testing.assert_array_equal(back["hint_16_step1"], want)
    np.testing.assert_array_equal(back["ao"], old_ao)
    assert {hint_key(*h) for h in HINTS} <= set(back)
    meta = read_item(f)["meta"]
    v = resample_to_grid(load_volume(volumes[1]), meta["grid"])
    lut = tf_from_document(meta["tf"]).lookup_table()
    fresh = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=16, step=1.0))
    np.testing.assert_allclose(back["hint_16_step1"], fresh, atol=5e-4)  # float16 storage


def test_a_run_exports_as_a_model_folder_that_keeps_its_card(items, tmp_path, capsys):
    from dvao.cli.main import main
    from dvao.models import resolve_model

    run = tmp_path / "run"
    train_denoiser(items / "train", items / "tune", run, _settings(), log=print)
    out = tmp_path / "models" / "mine"
    out.mkdir(parents=True)
    (out / "MODEL_CARD.md").write_text("# hand-written\n")
    (out / "model.onnx").write_bytes(b"stale")
    assert main(["denoiser", "export", str(run), str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "MODEL_CARD.md",
        "config.json",
        "curves.csv",
        "curves.png",
        "model.safetensors",
    ]
    assert (out / "MODEL_CARD.md").read_text() == "# hand-written\n"
    got, want = (
        load_denoiser(out)[0].state_dict(),
        load_denoiser(resolve_model(run))[0].state_dict(),
    )
    for k, v in want.items():
        torch.testing.assert_close(got[k], v, rtol=0, atol=0)
    rows = (out / "curves.csv").read_text().splitlines()
    assert rows[0].startswith("step,minutes,loss") and len(rows) == 1 + 2  # evaluations at 3, 6
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temporaries
    capsys.readouterr()
    for bad, match in ((run, "join the input"), (tmp_path, "replace or join the run")):
        assert main(["denoiser", "export", str(run), str(bad)]) == 2
        assert match in capsys.readouterr().err
    assert main(["denoiser", "export", str(items), str(tmp_path / "x")]) == 2
    assert "not a denoiser run" in capsys.readouterr().err
    assert run.is_dir() and (run / "best" / "model.safetensors").is_file()


def test_a_resume_in_another_arithmetic_is_refused_in_one_line(items, tmp_path):
    train_denoiser(
        items / "train", items / "tune", tmp_path, _settings(steps=3, precision="float32")
    )
    with pytest.raises(DvaoError, match="trained in float32.*--precision float32"):
        train_denoiser(
            items / "train",
            items / "tune",
            tmp_path,
            _settings(steps=6, precision="bf16"),
            resume=True,
            log=print,
        )
