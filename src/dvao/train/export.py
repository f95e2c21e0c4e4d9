"""Export a training run as a shippable model folder: a run of the paper's network
(:func:`export_model`: half-precision weights, config, curves) or of the AO denoiser
(:func:`export_denoiser_run`: its best weights, config, curves)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from dvao.atomic import atomic_path, atomic_write_text
from dvao.errors import DvaoError
from dvao.models import CONFIG_FILE, WEIGHTS_FILE
from dvao.models.folder import LAST_FILE, last_checkpoint, load_model, save_model_dir
from dvao.train.loop import LOG_FILE

if TYPE_CHECKING:
    from dvao.nn.denoiser import DenoiserConfig


def read_log(run: str | Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(training steps, validations)`` from a run's ``log.jsonl``."""
    path = Path(run) / LOG_FILE
    if not path.exists():
        raise DvaoError(f"{path}: no training log")
    steps, vals = [], []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            e = json.loads(line)
        except json.JSONDecodeError:
            continue
        (vals if "val" in e else steps).append(e)
    return steps, vals


def write_curves(
    run: str | Path,
    out_dir: str | Path,
    smooth: int = 50,
    references: dict[str, float] | None = None,
) -> None:
    """``curves.csv`` (step, train loss, running mean, validation metrics) and ``curves.png``.

    ``references`` (e.g. ``{"LAO-16": 0.65}``) are drawn as horizontal SSIM-2D lines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, vals = read_log(run)
    out_dir = Path(out_dir)
    val_at = {v["step"]: v for v in vals}
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        [
            "step",
            "seconds",
            "train_loss",
            "train_loss_mean",
            "val_loss",
            "val_ssim2d",
            "val_ssim3d",
            "val_mse",
            "lr",
        ]
    )
    losses = [s["loss"] for s in steps]
    means = []
    for i, s in enumerate(steps):
        window = losses[max(0, i + 1 - smooth) : i + 1]
        means.append(sum(window) / len(window))
        v = val_at.get(s["step"])
        val_cols = (
            [f"{v['val'][k]:.6f}" for k in ("loss", "ssim2d", "ssim3d", "mse")] + [f"{v['lr']:.2e}"]
            if v
            else [""] * 5
        )
        w.writerow(
            [s["step"], f"{s['seconds']:.1f}", f"{s['loss']:.6f}", f"{means[-1]:.6f}", *val_cols]
        )
    atomic_write_text(out_dir / "curves.csv", buf.getvalue())

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6), dpi=100)
    ax1.plot([s["step"] for s in steps], losses, color="0.8", lw=0.5, label="train (per step)")
    ax1.plot([s["step"] for s in steps], means, color="C0", label=f"train (mean of {smooth})")
    ax1.plot(
        [v["step"] for v in vals],
        [v["val"]["loss"] for v in vals],
        "o-",
        color="C3",
        label="validation",
    )
    ax1.set_xlabel("step")
    ax1.set_ylabel("loss (DSSIM-2D + 5·MSE)")
    ax1.legend(fontsize=8)
    ax2.plot([v["step"] for v in vals], [v["val"]["ssim2d"] for v in vals], "o-", label="SSIM-2D")
    ax2.plot([v["step"] for v in vals], [v["val"]["ssim3d"] for v in vals], "s-", label="SSIM-3D")
    for i, (name, value) in enumerate((references or {}).items()):
        ax2.axhline(value, color=f"C{i + 4}", ls="--", lw=1, label=f"{name} SSIM-2D")
    ax2.set_xlabel("step")
    ax2.set_ylabel("validation SSIM")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(out_dir / "curves.png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def run_precision(run_doc: dict[str, Any]) -> str:
    """The concrete arithmetic a run trained in: its recorded ``precision_resolved``, or for a
    run written before that record, its configured precision (the former ``amp``)."""
    from dvao.train.config import TrainConfig

    if run_doc.get("precision_resolved"):
        return str(run_doc["precision_resolved"])
    return TrainConfig.from_dict(run_doc["train"]).precision


def export_model(
    run: str | Path,
    out_dir: str | Path,
    extra_meta: dict[str, Any] | None = None,
    max_mb: float = 20.0,
) -> Path:
    """Write the run's best weights as float16 to ``out_dir`` with config, curves and ``extra_meta``."""
    run = Path(run)
    model, config, meta = load_model(run)
    run_doc = json.loads((run / CONFIG_FILE).read_text(encoding="utf-8"))
    steps, vals = read_log(run)
    training = {
        "steps": steps[-1]["step"] if steps else 0,
        "minutes": (steps[-1]["seconds"] / 60) if steps else 0.0,
        "best_step": meta.get("step"),
        "loss": run_doc["train"]["loss"],
        "train_items": len(run_doc["split"]["train"]),
        "val_items": len(run_doc["split"]["val"]),
        "validations": len(vals),
        "precision": run_precision(run_doc),
    }
    doc_meta = {
        "training": training,
        "validation": meta.get("validation"),
        "dataset": {
            "manifest_hash": run_doc["manifest_hash"],
            "build": run_doc.get("build"),
            "split": run_doc["split"],
        },
        "train_config": run_doc["train"],
        "run": {"split": run_doc["split"], "manifest_hash": run_doc["manifest_hash"]},
        **(extra_meta or {}),
    }
    out = save_model_dir(out_dir, model, config, meta=doc_meta, dtype=torch.float16)
    size_mb = (out / WEIGHTS_FILE).stat().st_size / 1e6
    if size_mb > max_mb:
        raise DvaoError(f"exported weights are {size_mb:.1f} MB, above the {max_mb} MB limit")
    write_curves(run, out)
    return out


def add_evaluation(model_dir: str | Path, evaluation: dict[str, Any]) -> None:
    """Record ``dvao evaluate`` means (model, LAO-16, LAO-32) in the model's ``config.json``."""
    path = Path(model_dir) / CONFIG_FILE
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc.setdefault("meta", {})["evaluation"] = evaluation["summary"]
    doc["meta"]["evaluation_items"] = {
        "count": evaluation["items"],
        "from": evaluation["items_from"],
        "threads": evaluation["threads"],
    }
    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")


CURVE_KEYS = ("step", "minutes", "loss", "lr", "ssim2d", "ssim3d", "mse", "hint_ssim2d", "hint_mse")
"""The columns of an exported model's ``curves.csv`` (one row per tune-split evaluation)."""


def export_denoiser_run(run: str | Path, out: str | Path) -> Path:
    """Write a denoiser run's best weights as a model folder ``out``: ``model.safetensors`` and
    ``config.json`` of ``RUN/best``, ``curves.csv`` and ``curves.png`` from the scores its last
    checkpoint holds, and the ``MODEL_CARD.md`` an existing ``out`` holds (it is written by hand; a
    ``model.onnx`` of older weights is not kept). The folder is made beside ``out``, checked
    (it loads, and its weights are the run's bit for bit), then renamed into place: a failure
    leaves ``out`` as it was."""
    import csv
    import json
    import shutil

    from dvao.atomic import atomic_folder, file_sha256
    from dvao.models import CONFIG_FILE, WEIGHTS_FILE, load_denoiser

    run, out = Path(run), Path(out)
    r, o = run.resolve(), out.resolve()
    if r == o or o in r.parents or r in o.parents:
        raise DvaoError(
            f"{out}: the model folder would replace or join the run {run}; pick another"
        )
    best = run / "best"
    if not (best / WEIGHTS_FILE).is_file() or not (run / LAST_FILE).is_file():
        raise DvaoError(f"{run}: not a denoiser run with a best model (no best/ or {LAST_FILE})")
    config = load_denoiser(best)[0].config  # refuses a broken or foreign folder first
    state = last_checkpoint(run) / "state.json"
    try:
        history = json.loads(state.read_text(encoding="utf-8"))["loop"]["history"]
        if not isinstance(history, list):
            raise TypeError("history is not a list")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DvaoError(f"{state}: not a readable training record ({exc})") from None
    card = out / "MODEL_CARD.md"
    card_text = card.read_text(encoding="utf-8") if card.is_file() else None
    sha = file_sha256(best / WEIGHTS_FILE)

    def verify(tmp: Path) -> None:
        load_denoiser(tmp)
        if file_sha256(tmp / WEIGHTS_FILE) != sha:
            raise DvaoError(f"{out}: the copied weights differ from {best / WEIGHTS_FILE}")

    with atomic_folder(out, verify) as tmp:
        for name in (WEIGHTS_FILE, CONFIG_FILE):
            shutil.copyfile(best / name, tmp / name)
        with open(tmp / "curves.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(CURVE_KEYS)
            for h in history:
                w.writerow([h.get(k, "") for k in CURVE_KEYS])
        _plot_denoiser_curves(history, config, tmp / "curves.png")
        if card_text is not None:
            (tmp / "MODEL_CARD.md").write_text(card_text, encoding="utf-8")
    return out


def _plot_denoiser_curves(history: list[dict], config: DenoiserConfig, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hint = f"MC-{config.hint_rays}" + (f"@{config.hint_step:g}" if config.hint_step != 0.5 else "")
    if config.hint_coarsen > 1:
        hint += f", {config.hint_coarsen}× coarser"
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    steps = [h["step"] for h in history]
    a.plot(steps, [h["loss"] for h in history])
    a.set_xlabel("step")
    a.set_ylabel("training loss (DSSIM-2D + 10·MSE)")
    b.plot(steps, [h["ssim2d"] for h in history], label="model")
    b.plot(steps, [h["hint_ssim2d"] for h in history], "--", label=f"its {hint} hint")
    b.set_xlabel("step")
    b.set_ylabel("tune-split SSIM-2D")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
