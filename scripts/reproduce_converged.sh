#!/usr/bin/env bash
# Table 1 at 32³ trained to convergence: every cell until five validations in a row (one every
# 100 steps, about an epoch of the 96 training items) bring no lower validation loss, at most
# 6,000 steps; one niced thread. Resumable: a rerun skips scored cells and continues the others
# from their checkpoints. STUDIES (default "dataset table1") picks the studies, WORK the folder.
#     scripts/reproduce_converged.sh
set -euo pipefail
WORK=${WORK:-runs/reproduce-32es}
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MKL_NUM_THREADS=1
C="--work $WORK --size 32 --tfs-per-volume 8 --test-tfs 5 --threads 1 --workers 1 \
   --steps 6000 --early-stop 5 --val-every 100 --val-items 16 --seeds 0 1 --filters 8 --losses dssim2d+mse"
for s in ${STUDIES:-dataset table1}; do nice -n 10 "${DVAO:-.venv/bin/dvao}" reproduce $s $C; done
