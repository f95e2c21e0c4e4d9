"""The paper's experiments, one resumable function per study.

In parts: :mod:`~dvao.train.reproduce.study` (settings), :mod:`~dvao.train.reproduce.data` (the
dataset), :mod:`~dvao.train.reproduce.cells` (one trained model each), :mod:`~dvao.train.reproduce.tables`
(the studies), :mod:`~dvao.train.reproduce.report` (Markdown tables), :mod:`~dvao.train.reproduce.files`
(the work folder's files).

- :func:`table1`: the six injection strategies × losses, equal step budgets, several seeds per cell;
- :func:`table2`: the number of filters F of the first ConvBlock, for one strategy;
- :func:`table3`: DVAO against LAO (Hernell's spread light) and Monte Carlo with few rays
  (the project's "boundary LAO"), SSIM, MSE and time;
- :func:`generalization`: Sect. 4.4, a model trained on CT volumes only, tested per modality.

**One dataset, built once, in the paper's way** (:func:`prepare_data`): per volume K random TFs of
the paper's generator, the crop to the TF's box resized to N³, and the 512-ray ground truth on that
grid (:func:`dvao.data.build.build_dataset`, ``gt_resolution = N``). Two folders of it: ``train``
(the training volumes; the run's own validation items, for the learning-rate schedule and the
choice of the best weights, are a split *by volume* of it) and ``test`` (the volumes of the pinned
validation set ``docs/benchmarks/validation.json``, K' TFs each): every score of these tables is
measured on ``test`` only, and no training or tuning decision reads it. :func:`check_training_sources`
refuses a training volume that is a pinned volume or one of its ``excluded`` same-subject files (by
file checksum, so a copy under another name is refused too).

**Resumable.** Every trained model is a *cell* (strategy, loss, F, seed, training subset) in its own
run folder under ``WORK/cells``; its result (settings, seeds, training summary, test scores) is
written atomically to ``cell.json`` beside it once it is scored. A rerun returns finished cells from
their ``cell.json`` (when the recorded settings equal the requested ones) without touching any
file; a cell killed mid-training continues from its last checkpoint (:func:`dvao.train.paper.train`
``resume=True``). Cells are shared between studies: Table 2's F of Table 1 and Sect. 4.4's all-data
model are Table 1's cells. Each study writes ``WORK/<study>.json`` and ``WORK/<study>.md``.

**Equal step budgets, or trained until converged.** By default every cell trains for exactly
``steps`` optimiser steps (early stopping off; ReduceLROnPlateau on the validation loss stays on, as
in the authors' code). With ``early_stop`` (``--early-stop K``) a cell stops after K validations in a
row without a lower validation loss, the authors' early stopping, and ``steps`` is only a cap; each
cell records how many steps it trained and why it stopped. Either way the weights scored are those
with the best validation loss.
"""

from __future__ import annotations

from dvao.train.reproduce.cells import (
    Cell,
    cell_settings,
    kendall_tau,
    run_cell,
    score_model,
    spread,
)
from dvao.train.reproduce.data import ct_folder, prepare_data, set_threads, subset_folder
from dvao.train.reproduce.report import (
    format_generalization,
    format_table1,
    format_table2,
    format_table3,
)
from dvao.train.reproduce.study import (
    BEST_LOSS,
    DEFAULT_LOSSES,
    HU_WINDOW,
    TRAIN_VOLUMES,
    Study,
    VolumeSpec,
    pinned_test_volumes,
)
from dvao.train.reproduce.tables import (
    best_strategy,
    generalization,
    rank_agreement,
    table1,
    table2,
    table3,
    training_mean_ao,
)

__all__ = [
    "BEST_LOSS",
    "Cell",
    "DEFAULT_LOSSES",
    "HU_WINDOW",
    "Study",
    "TRAIN_VOLUMES",
    "VolumeSpec",
    "best_strategy",
    "cell_settings",
    "ct_folder",
    "format_generalization",
    "format_table1",
    "format_table2",
    "format_table3",
    "generalization",
    "kendall_tau",
    "pinned_test_volumes",
    "prepare_data",
    "rank_agreement",
    "run_cell",
    "score_model",
    "set_threads",
    "spread",
    "subset_folder",
    "table1",
    "table2",
    "table3",
    "training_mean_ao",
]
