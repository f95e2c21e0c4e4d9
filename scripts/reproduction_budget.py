"""The budget every cell of a ``dvao reproduce`` work folder got, from its ``cell.json`` files.

Prints a Markdown table (subset, strategy, loss, F, seed, steps, training seconds, seconds per
step, parameters, items, the step of the best validation) and the total training time, as in
``docs/reproduction.md`` ("The budget each run got").

    python scripts/reproduction_budget.py runs/reproduce-32
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not Path(args[0]).is_dir():
        print("usage: reproduction_budget.py WORK", file=sys.stderr)
        return 2
    work = Path(args[0])
    print(
        "| subset | strategy | loss | F | seed | steps | train s | s/step | parameters "
        "| train items | val items | best step |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    total, cells = 0.0, 0
    for path in sorted(work.glob("cells/**/cell.json")):
        doc = json.loads(path.read_text())
        s, t = doc["settings"], doc["train"]
        best = (t.get("best_validation") or {}).get("step", "—")
        total += t["seconds"]
        cells += 1
        print(
            f"| {s['subset']} | {s['strategy']} | {s['loss']} | {s['filters']} | {s['seed']} "
            f"| {t['steps']} | {t['seconds']:.0f} | {t['seconds_per_step']:.3f} "
            f"| {t['parameters']:,} | {t['train_items']} | {t['val_items']} | {best} |"
        )
    print(f"\n{cells} cells, {total / 60:.1f} min of training in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
