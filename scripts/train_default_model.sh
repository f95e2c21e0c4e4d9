#!/usr/bin/env bash
# The exact command that trained the previous `paper` model (shipped until 2026-12-16; see
# scripts/build_default_dataset.sh; the current one: scripts/train_paper_model.sh).
# Run from the repository root after scripts/build_default_dataset.sh:
#     DEADLINE=02:03 scripts/train_default_model.sh [DATA] [RUN]
# Training runs in the background at low priority with one torch thread (measured faster than two
# on this shared two-core machine); it stops cleanly at DEADLINE (UTC, validating and
# checkpointing), at early stopping, or after 100 epochs. Resume a killed run with RESUME=1.
set -euo pipefail
DATA=${1:-data-build/default-64}
RUN=${2:-runs/default-64}
DVAO=${DVAO:-.venv/bin/dvao}
DEADLINE=${DEADLINE:-02:03}
minutes=$(( ($(date -u -d "$DEADLINE" +%s) - $(date -u +%s)) / 60 ))
if (( minutes < 1 )); then echo "deadline $DEADLINE has passed" >&2; exit 2; fi
echo "training for at most $minutes minutes (until $DEADLINE UTC)" >&2
exec nice -n 5 "$DVAO" train --data "$DATA" --out "$RUN" ${RESUME:+--resume} \
  --injection preclassified --loss dssim2d+mse --filters 16 --max-filters 128 \
  --epochs 100 --threads 1 --precision bf16 --seed 0 --checkpoint-every 100 \
  --max-minutes "$minutes" --no-progress --json
