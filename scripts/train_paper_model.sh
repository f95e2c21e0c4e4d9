#!/usr/bin/env bash
# The exact commands behind the shipped `paper` model (src/dvao/models/paper/MODEL_CARD.md): the
# paper's DVAO network (Preclassified, F = 16, cap 128, 64³) on the reproduction dataset built in
# the paper's way from the training volumes of dvao.train.reproduce.TRAIN_VOLUMES (the pinned
# validation set and its same-subject files are refused), then exported and scored.
#     scripts/train_paper_model.sh dataset            # 64³ items, 12 TFs per volume (~15 min, 1 core)
#     MINUTES=100 scripts/train_paper_model.sh train  # one stretch; RESUME=1 continues the run,
#                                                     # INIT=paper starts a new run from the model,
#                                                     # LR sets its learning rate (default 1e-3)
#     scripts/train_paper_model.sh export [OUT]       # float16 weights, config, curves, evaluation
# WORK (default runs/paper64) holds the dataset and the run (ignored by git). One torch/numba
# thread, low priority: the other core stays free for other work. PRECISION (default bf16, the
# arithmetic the shipped model trained in, on a CPU with AMX) sets --precision: on a CPU without
# AMX bf16 is not bit-reproducible (dvao train warns; docs/precision.md), and PRECISION=auto trains
# in float32 there. A run resumes only in the precision it started in.
set -euo pipefail
WORK=${WORK:-runs/paper64}
RUN=${RUN:-$WORK/run}
DATA=$WORK/dataset/train
DVAO=${DVAO:-.venv/bin/dvao}
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MKL_NUM_THREADS=1
case "${1:-}" in
dataset)
  exec nice -n 10 "$DVAO" reproduce dataset --work "$WORK" --size 64 --tfs-per-volume 12 \
    --test-tfs 5 --workers 1 --threads 1
  ;;
train)
  exec nice -n 5 "$DVAO" train --data "$DATA" --out "$RUN" ${RESUME:+--resume} ${INIT:+--init "$INIT"} ${LR:+--lr "$LR"} \
    --injection preclassified --loss dssim2d+mse --filters 16 --max-filters 128 --epochs 100 \
    --val-items 24 --threads 1 --precision "${PRECISION:-bf16}" --seed 0 --checkpoint-every 100 \
    --max-minutes "${MINUTES:-100}" --no-progress --json
  ;;
export)
  # The same export and scoring as every paper-network model so far (scripts/export_paper_model.sh).
  OUT=${2:-src/dvao/models/paper} exec scripts/export_paper_model.sh "$DATA" "$RUN"
  ;;
*)
  echo "usage: $0 dataset|train|export [OUT]" >&2
  exit 2
  ;;
esac
