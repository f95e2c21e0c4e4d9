#!/usr/bin/env bash
# The exact commands that built the training set of the previous `paper` model (shipped until
# 2026-12-16; its card is in git history, e.g. `git show 44235e5:src/dvao/models/paper/MODEL_CARD.md`).
# Its split trained on a volume that the pinned validation set now holds (TotalSegmentator CT);
# the current model: scripts/train_paper_model.sh. Run from the repository root:
#     scripts/build_default_dataset.sh [OUT]        (default OUT: data-build/default-64)
# Two passes: 6 TFs per volume for every volume first, then up to K (default 10), so that a build
# cut short still covers every volume. Each pass is one resumable call per window group, under the
# shared heavy-job lock (other heavy jobs run between calls).
set -euo pipefail
DATA=${DVAO_SHARED_DATA:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}
OUT=${1:-data-build/default-64}
K=${K:-10}
DVAO=${DVAO:-.venv/bin/dvao}

MINMAX=(
  "$DATA/qim3d-examples/bone_128x128x128.tif"
  "$DATA/qim3d-examples/cement_128x128x128.tif"
  "$DATA/qim3d-examples/NT_128x128x128.tif"
  "$DATA/qim3d-examples/fibers_150x150x150.tif"
  "$DATA/qim3d-examples/fly_150x256x256.tif"
  "$DATA/qim3d-examples/shell_225x128x128.tif"
  "$DATA/lidc2-chest-ct/LIDC2.mha"
  "$DATA/imageio-stent-ct/stent.npz"
  "$DATA/scivis-bonsai/bonsai.vti"
  "$DATA/nilearn-mni152/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz"
  "$DATA/vrd-stroke-mri/T1.nii.gz"
  "$DATA/seg3d-chest-mr"
  "$DATA/totalsegmentator-example/example_mr_sm.nii.gz"
)
HU=(
  "$DATA/totalsegmentator-example/example_ct.nii.gz"
  "$DATA/bonelab-leg-ct"
)

build() {  # build TFS VOLUME [options]
  local tfs=$1; shift
  flock /tmp/dvao-heavy.lock nice -n 5 "$DVAO" dataset build "$@" --out "$OUT" --tfs-per-volume "$tfs" \
    --size 64 --rays 512 --step-voxels 0.5 --seed 0 --workers 2 --no-progress
}

for tfs in 6 "$K"; do
  build "$tfs" "${MINMAX[@]}"
  build "$tfs" "${HU[@]}" --window -1024 3071
done
"$DVAO" dataset info "$OUT"
