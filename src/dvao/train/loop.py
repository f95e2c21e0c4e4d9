"""The training loop, one for both model kinds: the paper's network (:mod:`dvao.train.paper`) and
the AO denoiser (:mod:`dvao.train.denoiser`).

A :class:`Task` brings what differs between them: the batches (epochs of whole items, or random
patches), one optimisation step, the scoring (validation or tune split) and what counts as better,
what follows a scoring (a plateau scheduler and early stopping, or a printed line), and how its
weights are written as a model folder. :func:`fit` does the rest, the same way for both:

* ``log.jsonl`` in the run folder: one line per step (``step``, the task's fields, ``loss``,
  ``seconds``) and one per scoring (``step``, the task's fields, ``val``: the scores, ``lr``,
  ``seconds``);
* scoring every ``eval_every`` steps (and at the last step where the task asks for it); the best
  weights so far in ``RUN/best/``;
* a checkpoint (:mod:`dvao.train.checkpoint`) at every scoring, every ``checkpoint_every`` steps
  and at the last step; a resumed run continues from it bit for bit (same threads, same machine),
  its log cut back to the checkpoint's step;
* a time budget (``max_minutes``, training time over all sessions of the run): when it is spent
  the run scores, checkpoints and stops, and a resume continues it.

Everything random is drawn from the task's seeded generators, whose state the checkpoint holds.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import torch

from dvao.atomic import atomic_write_text
from dvao.train.checkpoint import has_checkpoint, load_checkpoint, save_checkpoint

LOG_FILE = "log.jsonl"


class Task:
    """What one kind of model brings to :func:`fit`; subclasses set :attr:`model` and
    :attr:`optimizer` and implement the methods that raise here."""

    model: torch.nn.Module
    optimizer: Any
    """A torch optimiser or a :class:`~dvao.train.optim.Lookahead` (``param_groups``,
    ``state_dict``, ``load_state_dict``)."""
    main: bool = True
    """Whether this process writes files (rank 0 of a data-parallel run)."""
    evaluate_last: bool = False
    """Score after the last step too, when it is not a multiple of ``eval_every``."""

    def batches(self) -> Iterator[Any]:
        """The training batches, from the state a restore left on."""
        raise NotImplementedError

    def step(self, batch: Any, step: int) -> float:
        """One optimisation step on ``batch`` (``step`` steps are done); returns its loss."""
        raise NotImplementedError

    def evaluate(self) -> dict[str, float]:
        """Scores of the current weights (validation or tune split)."""
        raise NotImplementedError

    def improved(self, scores: dict[str, float], best: dict[str, Any]) -> bool:
        """Whether ``scores`` beat the best so far."""
        raise NotImplementedError

    def save_model(self, folder: Path, meta: dict[str, Any] | None = None) -> None:
        """Write the current weights as a model folder of this kind."""
        raise NotImplementedError

    def record(self) -> dict[str, Any]:
        """Fields of every log line after ``step`` (e.g. the epoch)."""
        return {}

    def after_evaluation(
        self, progress: Progress, scores: dict[str, float], improved: bool
    ) -> str | None:
        """Called after each scoring, before the best weights are kept (e.g. a scheduler step);
        returns why training stops now, or None."""
        return None

    def best_meta(self, step: int, scores: dict[str, float]) -> dict[str, Any]:
        """What ``RUN/best/`` records beside the weights."""
        return {"step": step, "validation": scores}

    def resumed(self, step: int) -> None:
        """Called once a resume has restored the checkpoint of ``step``."""

    def anyone(self, flag: bool) -> bool:
        """``flag`` from any process (one process: ``flag``)."""
        return flag

    def state_dict(self) -> dict[str, Any]:
        """The task's JSON-able state for a checkpoint (counters, scheduler, numpy RNG)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the state a checkpoint holds (keys the task does not know are ignored)."""


@dataclass
class Progress:
    """The loop's own counters (a checkpoint's ``loop`` holds them beside the task's state)."""

    step: int = 0
    best: dict[str, Any] | None = None
    """Scores (with ``step`` and the task's fields) of the best weights so far."""
    stopped: str | None = None
    seconds: float = 0.0
    """Training time so far, over all sessions of the run."""


def _truncate_log(path: Path, step: int) -> None:
    """Drop log lines written after the checkpoint we resume from."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            if json.loads(line).get("step", 0) <= step:
                keep.append(line)
        except json.JSONDecodeError:
            break  # a torn last line of a killed run
    atomic_write_text(path, "".join(line + "\n" for line in keep))


class _Loop:
    def __init__(self, task: Task, out: Path, eval_every: int, checkpoint_every, max_minutes):
        self.task, self.out = task, out
        self.eval_every, self.checkpoint_every = eval_every, checkpoint_every
        self.max_minutes = max_minutes
        self.p = Progress()
        self.log_file: IO[str] | None = None
        self.t_start = 0.0

    def log(self, entry: dict[str, Any]) -> None:
        if self.log_file is not None:
            self.log_file.write(json.dumps(entry) + "\n")
            self.log_file.flush()

    def restore(self) -> None:
        restored = load_checkpoint(self.out, self.task.model, self.task.optimizer)
        self.p.step = restored.pop("step")
        for name in ("best", "stopped", "seconds"):
            if name in restored:
                setattr(self.p, name, restored.pop(name))
        self.task.load_state_dict(restored)
        self.task.resumed(self.p.step)
        if self.task.main:
            _truncate_log(self.out / LOG_FILE, self.p.step)

    def checkpoint(self) -> None:
        if self.task.main:
            state = {
                "best": self.p.best,
                "stopped": self.p.stopped,
                "seconds": self.p.seconds,
                **self.task.state_dict(),
            }
            save_checkpoint(self.out, self.p.step, self.task.save_model, self.task.optimizer, state)

    def evaluate(self) -> str | None:
        """Score, keep the best weights, log; returns why the task stops now, or None."""
        task, p = self.task, self.p
        scores = task.evaluate()
        improved = p.best is None or task.improved(scores, p.best)
        stop = task.after_evaluation(p, scores, improved)
        if improved:
            p.best = {**scores, "step": p.step, **task.record()}
            if task.main:
                task.save_model(self.out / "best", task.best_meta(p.step, scores))
        lr = task.optimizer.param_groups[0]["lr"]
        self.log({"step": p.step, **task.record(), "val": scores, "lr": lr, "seconds": p.seconds})
        return stop

    def after_step(self, total: int) -> str | None:
        """Score and checkpoint as due; returns why the run stops now, or None."""
        p = self.p
        over = self.max_minutes is not None and p.seconds > 60 * self.max_minutes
        over = self.task.anyone(over)
        due = p.step % self.eval_every == 0 or (self.task.evaluate_last and p.step == total)
        stop = None
        if due or over:
            stop = self.evaluate()
            if stop is not None:
                p.stopped = stop  # recorded: a resume of a stopped run does not continue
            self.checkpoint()
        elif (self.checkpoint_every and p.step % self.checkpoint_every == 0) or p.step == total:
            self.checkpoint()
        if over and stop is None:  # set after the checkpoint: a resume continues it
            stop = p.stopped = "time-budget"
        return stop


def fit(
    task: Task,
    out: str | Path,
    *,
    total: int,
    eval_every: int,
    checkpoint_every: int | None = None,
    max_minutes: float | None = None,
    resume: bool = False,
    progress: bool = False,
    desc: str = "train",
) -> tuple[Progress, str | None]:
    """Train ``task`` to ``total`` steps (or until it stops) in the run folder ``out``; returns
    the loop's counters and why it stopped (``"steps"``, ``"time-budget"``, the task's reason)."""
    from tqdm import tqdm

    out = Path(out)
    loop = _Loop(task, out, eval_every, checkpoint_every, max_minutes)
    resumed = resume and has_checkpoint(out)
    if resumed:
        loop.restore()
        if loop.p.stopped not in (None, "time-budget"):
            return loop.p, loop.p.stopped
    # A fresh run starts its log afresh: lines of a run killed before its first checkpoint are
    # not continued (a resumed run's log was cut back to its checkpoint in restore).
    if task.main:
        loop.log_file = open(out / LOG_FILE, "a" if resumed else "w", encoding="utf-8")
    p = loop.p
    bar = tqdm(
        total=total,
        initial=p.step,
        disable=not (progress and task.main),
        desc=desc,
        unit="step",
        file=sys.stderr,
        dynamic_ncols=True,
    )
    loop.t_start = time.perf_counter() - p.seconds
    stop = None
    task.model.train()
    batches = task.batches()
    try:
        while p.step < total and stop is None:
            loss = task.step(next(batches), p.step)
            p.step += 1
            p.seconds = time.perf_counter() - loop.t_start
            loop.log({"step": p.step, **task.record(), "loss": loss, "seconds": p.seconds})
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.4f}", lr=f"{task.optimizer.param_groups[0]['lr']:.1e}")
            stop = loop.after_step(total)
        if p.step >= total and stop is None:
            stop = "steps"
        if p.best is None:  # never scored: do it once so the run has a best model
            loop.evaluate()
            loop.checkpoint()
    finally:
        bar.close()
        if loop.log_file is not None:
            loop.log_file.close()
    return p, stop
