"""The loop's stop paths (time budget, early stopping, never validated) and its checkpointed state."""

import json

from dvao.nn import ModelConfig
from dvao.train.config import TrainConfig
from dvao.train.paper import train

TINY = ModelConfig(filters=4, max_filters=8, size=16)


def cfg(data, **kw):
    base = dict(data=str(data), steps=8, val_every=4, checkpoint_every=4, threads=1, val_items=2)
    return TrainConfig(**{**base, **kw})


def logs(run):
    return [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]


def last_state(run):
    last = json.loads((run / "last.json").read_text())
    return json.loads((run / last["checkpoint"] / "state.json").read_text())


def test_a_checkpoint_holds_the_loops_and_the_tasks_counters(synthetic_data, tmp_path):
    run = tmp_path / "run"
    train(TINY, cfg(synthetic_data, steps=4), run, progress=False)
    state = last_state(run)
    assert state["step"] == 4
    loop = state["loop"]
    assert sorted(loop) == sorted(
        ["best", "stopped", "seconds", "epoch", "pos", "bad", "scheduler", "scaler"]
    )
    assert loop["best"]["step"] == 4 and loop["stopped"] is None and loop["seconds"] > 0
    assert "slow" in state["optimizer"]  # the Lookahead's slow weights beside RAdam's state


def test_time_budget_validates_checkpoints_and_resumes(synthetic_data, tmp_path):
    run = tmp_path / "run"
    s = train(TINY, cfg(synthetic_data, steps=20, max_minutes=0.0), run, progress=False)
    assert s["stopped"] == "time-budget" and s["steps"] == 1 and s["best"]["step"] == 1
    assert [e["step"] for e in logs(run) if "val" in e] == [1]
    state = last_state(run)
    assert state["step"] == 1 and state["loop"]["stopped"] is None  # resumable
    s = train(TINY, cfg(synthetic_data, steps=3), run, resume=True, progress=False)
    assert s["stopped"] == "steps" and s["steps"] == 3


def test_early_stop_is_checkpointed_and_a_resume_returns_at_once(synthetic_data, tmp_path):
    run = tmp_path / "run"
    kw = dict(val_every=1, early_stop_patience=1, plateau_patience=1, lr=5e-2, checkpoint_every=3)
    s = train(TINY, cfg(synthetic_data, steps=40, **kw), run, progress=False)
    assert s["stopped"] == "early-stop" and s["steps"] < 40
    assert last_state(run)["loop"]["stopped"] == "early-stop"
    before = (run / "log.jsonl").read_text()
    again = train(TINY, cfg(synthetic_data, steps=60, **kw), run, resume=True, progress=False)
    assert (again["steps"], again["stopped"], again["best"]) == (
        s["steps"],
        "early-stop",
        s["best"],
    )
    assert (run / "log.jsonl").read_text() == before


def test_a_run_never_due_for_validation_validates_once_at_the_end(synthetic_data, tmp_path):
    run = tmp_path / "run"
    s = train(
        TINY, cfg(synthetic_data, steps=3, val_every=10, checkpoint_every=2), run, progress=False
    )
    assert s["stopped"] == "steps" and s["best"]["step"] == 3
    assert [e["step"] for e in logs(run) if "val" in e] == [3]
    assert [e["step"] for e in logs(run) if "loss" in e] == [1, 2, 3]
    assert last_state(run)["step"] == 3 and (run / "best" / "model.safetensors").is_file()
