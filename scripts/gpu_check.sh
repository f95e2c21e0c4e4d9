#!/usr/bin/env bash
# The prepared GPU check for a session that is lent a CUDA machine (about 6–8 minutes on an H100).
# Run from the repository root there; results land in $OUT (or ./gpu-out):
#   pytest -m gpu      : the CUDA paths (Triton and PyTorch AO, network, renderer) against the CPU
#   bench ao --device  : ground truth 64³ and 128³ × 512 rays on the GPU (target: 128³ ≤ 0.3 s on an H100)
#   bench model        : the network at 128³ on the GPU (target: Preclassified F=16 ≤ 40 ms on an H100)
# The machine's image has PyTorch, Triton, numba, scipy, tifffile, safetensors; carry wheels for
# anything else a test needs (see the device tool's notes).
set -uo pipefail
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
OUT="${OUT:-gpu-out}"
mkdir -p "$OUT"
python3 - <<'PY' 2>&1 | tee "$OUT/versions.txt"
import torch, numba
print("torch", torch.__version__, "numba", numba.__version__, "cuda", torch.cuda.is_available(),
      torch.cuda.get_device_name() if torch.cuda.is_available() else "")
try:
    import triton; print("triton", triton.__version__)
except ImportError:
    print("triton missing: the PyTorch path runs")
PY
if [ -d .whl ]; then  # wheels carried for packages the image lacks (see the device tool's notes)
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl && export PYTHONPATH="/tmp/site:$PYTHONPATH"
fi
# Only the files with GPU tests: the others import readers (SimpleITK, nibabel, ...) the image may lack.
timeout 240 python3 -m pytest -q -m gpu -p no:cacheprovider tests/ao/test_torch_backend.py \
  tests/ao/test_triton_backend.py tests/nn/test_unet_cuda.py tests/render/test_render_gpu.py 2>&1 | tee "$OUT/pytest-gpu.log"
timeout 150 python3 -m dvao.bench.ao --only gt --device cuda --repeats 5 --json "$OUT/bench-ao-cuda.json" 2>&1 | tail -5
timeout 120 python3 -m dvao.bench.model --json "$OUT/bench-model-cuda.json" --sizes 128 --filters 16 \
  --injections preclassified --dtypes float32 bf16 --repeats-large 10 --skip size cache --device cuda 2>&1 | tail -5
ls -la "$OUT"
