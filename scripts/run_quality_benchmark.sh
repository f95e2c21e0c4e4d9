#!/usr/bin/env bash
# The quality-against-time benchmark on the pinned validation set (BENCHMARKS.md, "Quality
# against time"): grids 64 and 128 for every volume and TF, and the set's largest volume at its
# native grid (two TFs: its ground truth alone takes about a minute). Run with nothing else on
# the machine. Ground truths are cached in data-build/gt-cache (safe to delete).
#   scripts/run_quality_benchmark.sh [DATA]
set -euo pipefail
D=${1:-../shared/data}
B=docs/benchmarks
PY=${PY:-.venv/bin/python}
CACHE=data-build/gt-cache
"$PY" -m dvao.bench.quality --data "$D" --grid 64 --grid 128 --repeats 5 --cache "$CACHE" \
  --json $B/quality.json --plot $B/quality.png --front src/dvao/models/front.json
"$PY" -m dvao.bench.quality --data "$D" --only mni152-t1 --grid native --max-tfs 2 --repeats 5 \
  --cache "$CACHE" --json $B/quality-native.json --plot $B/quality-native.png
