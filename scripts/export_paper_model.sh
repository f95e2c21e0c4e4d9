#!/usr/bin/env bash
# Export a training run of the paper's network as a model folder and score it (the exact commands
# behind every shipped `paper` model; `scripts/train_paper_model.sh export` calls it with
# OUT=src/dvao/models/paper). OUT defaults to a folder of the run, so that a rerun does not
# replace the shipped model.
#     scripts/export_paper_model.sh [DATA] [RUN]
# 1. best validation weights → float16 OUT (+ config.json, curves.csv/png);
# 2. dvao evaluate on the recorded validation items: model, LAO-16 and LAO-32, each with spread and
#    with boundary light (one torch and one numba thread, so that the times compare);
# 3. the evaluation means are recorded in config.json (shown by `dvao model info`).
set -euo pipefail
DATA=${1:-data-build/default-64}
RUN=${2:-runs/default-64}
OUT=${OUT:-$RUN/export}
PY=${PY:-.venv/bin/python}
$PY - "$RUN" "$OUT" <<'PYEOF'
import sys
from dvao.train.export import export_model
print(export_model(sys.argv[1], sys.argv[2]))
PYEOF
NUMBA_NUM_THREADS=1 $PY -m dvao.cli.main evaluate --data "$DATA" --model "$OUT" --threads 1 --json > "$RUN/evaluation.json"
$PY - "$RUN/evaluation.json" "$OUT" "$RUN" <<'PYEOF'
import json, sys
from dvao.train.evaluate import format_table
from dvao.train.export import add_evaluation, write_curves
result = json.load(open(sys.argv[1]))
add_evaluation(sys.argv[2], result)
refs = {m.upper(): s["ssim2d"] for m, s in result["summary"].items() if m != "model"}
write_curves(sys.argv[3], sys.argv[2], references=refs)
print(format_table(result))
PYEOF
