#!/usr/bin/env bash
# Table 1 at 32³ for more losses at the 1000-step budget of docs/reproduction.md ("Table 1 (1000
# steps)"): the dataset, then every strategy × seed for each loss in LOSSES (default "mse
# dssim2d", the two the 1000-step run had not trained); one niced thread. Resumable: a rerun
# skips scored cells and continues the others from their checkpoints. WORK picks the folder.
#     scripts/reproduce_losses.sh
set -euo pipefail
WORK=${WORK:-runs/reproduce-32}
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MKL_NUM_THREADS=1
C="--work $WORK --size 32 --tfs-per-volume 8 --test-tfs 5 --threads 1 --workers 1 \
   --steps 1000 --val-every 100 --val-items 16 --seeds 0 1 --filters 8"
D="${DVAO:-.venv/bin/dvao}"
nice -n 10 "$D" reproduce dataset $C
# shellcheck disable=SC2086
nice -n 10 "$D" reproduce table1 $C --losses ${LOSSES:-mse dssim2d}
