#!/usr/bin/env bash
# The exact commands behind the shipped `paper` model (src/dvao/models/paper/MODEL_CARD.md): the
# paper's DVAO network (Preclassified, F = 16, cap 128, 64³) on the reproduction dataset built in
# the paper's way from the training volumes of dvao.train.reproduce.TRAIN_VOLUMES (the pinned
# validation set and its same-subject files are refused), then exported and scored.
#     scripts/train_paper_model.sh dataset            # 64³ items, 12 TFs per volume (~15 min, 1 core)
#     MINUTES=100 scripts/train_paper_model.sh train  # one stretch; RESUME=1 continues the run,
#                                                     # INIT=paper starts a new run from the model
#     scripts/train_paper_model.sh export [OUT]       # float16 weights, config, curves, evaluation
# WORK (default runs/paper64) holds the dataset and the run (ignored by git). One torch/numba
# thread, low priority: the other core stays free for other work.
set -euo pipefail
WORK=${WORK:-runs/paper64}
RUN=${RUN:-$WORK/run}
DATA=$WORK/dataset/train
DVAO=${DVAO:-.venv/bin/dvao}
PY=${PY:-.venv/bin/python}
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MKL_NUM_THREADS=1
case "${1:-}" in
dataset)
  exec nice -n 10 "$DVAO" reproduce dataset --work "$WORK" --size 64 --tfs-per-volume 12 \
    --test-tfs 5 --workers 1 --threads 1
  ;;
train)
  exec nice -n 5 "$DVAO" train --data "$DATA" --out "$RUN" ${RESUME:+--resume} ${INIT:+--init "$INIT"} \
    --injection preclassified --loss dssim2d+mse --filters 16 --max-filters 128 --epochs 100 \
    --val-items 24 --threads 1 --amp bf16 --seed 0 --checkpoint-every 100 \
    --max-minutes "${MINUTES:-100}" --no-progress --json
  ;;
export)
  OUT=${2:-src/dvao/models/paper}
  "$PY" - "$RUN" "$OUT" <<'PYEOF'
import sys
from dvao.train.export import export_model
print(export_model(sys.argv[1], sys.argv[2]))
PYEOF
  "$DVAO" evaluate --data "$DATA" --model "$OUT" --threads 1 --json > "$RUN/evaluation.json"
  "$PY" - "$RUN/evaluation.json" "$OUT" "$RUN" <<'PYEOF'
import json, sys
from dvao.train.evaluate import format_table
from dvao.train.export import add_evaluation, write_curves
result = json.load(open(sys.argv[1]))
add_evaluation(sys.argv[2], result)
refs = {m.upper(): s["ssim2d"] for m, s in result["summary"].items() if m != "model"}
write_curves(sys.argv[3], sys.argv[2], references=refs)
print(format_table(result))
PYEOF
  ;;
*)
  echo "usage: $0 dataset|train|export [OUT]" >&2
  exit 2
  ;;
esac
