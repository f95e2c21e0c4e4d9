#!/usr/bin/env bash
# Build the AO denoiser's training and tune items from ../shared/data (never the validation set,
# docs/benchmarks/validation.json). Resumable: rerun the same command to finish a build.
#   scripts/build_denoiser_dataset.sh OUT [SHARDS]
set -euo pipefail
OUT=${1:-data-build/denoise}
SHARDS=${2:-2}
D=${DATA:-../shared/data}
TRAIN=(
  "$D/qim3d-examples/bone_128x128x128.tif" "$D/qim3d-examples/fibers_150x150x150.tif"
  "$D/qim3d-examples/fly_150x256x256.tif" "$D/qim3d-examples/shell_225x128x128.tif"
  "$D/lidc2-chest-ct/LIDC2.mha" "$D/bonelab-leg-ct" "$D/imageio-stent-ct/stent.npz"
  "$D/scivis-bonsai/bonsai.vti" "$D/seg3d-chest-mr" "$D/totalsegmentator-example/example_mr_sm.nii.gz"
  "$D/vrd-stroke-mri/T1.nii.gz" "$D/vrd-stroke-mri/T2.nii.gz" "$D/vrd-stroke-mri/FLAIR.nii.gz"
  "$D/opensci-vis-sims/heptane.nii.gz" "$D/opensci-vis-sims/fuel.nii.gz"
  "$D/vtk-examples/HeadMRVolume.mhd" "$D/vtk-examples/ironProt.vtk" "$D/vtk-examples/carotid.vtk"
)
TUNE=("$D/qim3d-examples/NT_128x128x128.tif" "$D/vtk-examples/vase.vti")
PY=${PY:-.venv/bin/python}
for i in $(seq 0 $((SHARDS - 1))); do
  nice -n 5 "$PY" -m dvao.cli denoiser items "$OUT/train" --shard "$i" "$SHARDS" -- "${TRAIN[@]}" &
done
wait
"$PY" -m dvao.cli denoiser items "$OUT/tune" --shard 0 1 --items 4 2 1 -- "${TUNE[@]}"
