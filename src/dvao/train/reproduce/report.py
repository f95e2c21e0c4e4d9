"""The studies' Markdown tables (``format_*``)."""

from __future__ import annotations

from typing import Any

from dvao.paper import (
    PAPER_TABLE1,
    PAPER_TABLE1_MS,
    PAPER_TABLE2,
    PAPER_TABLE3,
)
from dvao.train.reproduce.study import ranking_loss


def _pm(s: dict[str, float], fmt: str) -> str:
    if s["n"] == 1:
        return format(s["mean"], fmt)
    return f"{format(s['mean'], fmt)} [{format(s['min'], fmt)}–{format(s['max'], fmt)}]"


def _budget(settings: dict[str, Any]) -> str:
    k = settings.get("early_stop")
    if k is None:
        return f"{settings['steps']} steps"
    return f"early stopping after {k} validations without improvement (at most {settings['steps']} steps)"


def format_table1(r: dict[str, Any]) -> str:
    strategies = r["settings"]["strategies"]
    head = "| loss | " + " | ".join(strategies) + " |\n|---|" + "---|" * len(strategies)
    lines = [
        f"Table 1 at {r['settings']['size']}³, F = {r['settings']['filters']}, "
        f"{_budget(r['settings'])}, seeds {r['settings']['seeds']}: test SSIM-2D mean "
        "[min–max over seeds] (paper's SSIM in brackets)",
        "",
        head,
    ]
    for loss, by in r["cells"].items():
        cells = []
        for s in strategies:
            paper = PAPER_TABLE1.get(loss, {}).get(s)
            p = f" ({paper[0]:.3f})" if paper else ""
            cells.append(_pm(by[s]["ssim2d"], ".3f") + p)
        lines.append(f"| {loss} | " + " | ".join(cells) + " |")
    lines += ["", "Test MSE mean [min–max] (paper's MSE in brackets)", "", head]
    for loss, by in r["cells"].items():
        cells = []
        for s in strategies:
            paper = PAPER_TABLE1.get(loss, {}).get(s)
            p = f" ({paper[1]:.3f})" if paper else ""
            cells.append(_pm(by[s]["mse"], ".2e") + p)
        lines.append(f"| {loss} | " + " | ".join(cells) + " |")
    first_loss, first = next(iter(r["cells"].items()))
    ms = [f"{first[s]['ms']['mean']:.1f} ({PAPER_TABLE1_MS[s]})" for s in strategies]
    dec = [
        f"{first[s]['decode_ms']['mean']:.1f}" if first[s]["decode_ms"] else "—" for s in strategies
    ]
    step = [f"{first[s]['seconds_per_step']['mean']:.3f}" for s in strategies]
    trained = [_pm(first[s]["steps"], ".0f") if "steps" in first[s] else "—" for s in strategies]
    best = [
        _pm(first[s]["best_step"], ".0f") if "best_step" in first[s] else "—" for s in strategies
    ]
    n = len(r["settings"]["seeds"])
    converged = [f"{first[s].get('converged', 0)}/{n}" for s in strategies]
    if len(r["cells"]) > 1:
        lines += ["", f"Per strategy, the {first_loss} cells:"]
    lines += [
        "",
        "| | " + " | ".join(strategies) + " |",
        "|---|" + "---|" * len(strategies),
        "| inference ms, full pass (paper) | " + " | ".join(ms) + " |",
        "| ms, decoder only (TF edit) | " + " | ".join(dec) + " |",
        "| training s/step | " + " | ".join(step) + " |",
        "| steps trained | " + " | ".join(trained) + " |",
        "| step of the best validation loss | " + " | ".join(best) + " |",
        "| seeds stopped by early stopping | " + " | ".join(converged) + " |",
        "",
        "Kendall's τ of the strategies' SSIM order against the paper's, per loss:",
        "",
        "| loss | τ of seed means | τ per seed | mean [min–max] |",
        "|---|---|---|---|",
    ]
    for loss, a in r["rank_agreement"].items():
        per = ", ".join(f"{t:.2f}" for t in a["tau_per_seed"])
        lines.append(
            f"| {loss} | {a['tau_of_means']:.2f} | {per} | {_pm(a['tau_spread'], '.2f')} |"
        )
    lines += ["", f"Best strategy (mean SSIM-2D, {ranking_loss(r['cells'])}): {r['best_strategy']}"]
    return "\n".join(lines) + "\n"


def format_table2(r: dict[str, Any]) -> str:
    lines = [
        f"Table 2 ({r['settings']['strategy']}, {r['settings']['loss']}) at "
        f"{r['settings']['size']}³, {_budget(r['settings'])}, seeds {r['settings']['seeds']}",
        "",
        "| F | parameters | SSIM-2D | MSE | ms | s/step | paper SSIM | paper MSE | paper ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f, row in r["rows"].items():
        p = PAPER_TABLE2.get(int(f))
        ps = f"{p[0]:.3f} | {p[1]:.3f} | {p[2]}" if p else "— | — | —"
        lines.append(
            f"| {f} | {row['parameters']:,} | {_pm(row['ssim2d'], '.3f')} | {_pm(row['mse'], '.2e')} "
            f"| {row['ms']['mean']:.1f} | {row['seconds_per_step']['mean']:.3f} | {ps} |"
        )
    return "\n".join(lines) + "\n"


def format_table3(r: dict[str, Any]) -> str:
    s = r["summary"]
    lines = [
        f"Table 3 at {r['settings']['size']}³ on {r['items']} test items (DVAO: "
        f"{r['settings']['strategy']}, F = {r['settings']['filters']}, seeds "
        f"{r['settings']['seeds']}); ground truth {r['settings']['rays']} rays, median "
        f"{r['gt_seconds_median']:.3f} s",
        "",
        "| method | SSIM-2D | SSIM-3D | MSE | median ms | paper SSIM | paper MSE | paper ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    d = s["dvao"]
    p = PAPER_TABLE3["dvao"]
    lines.append(
        f"| DVAO | {_pm(d['ssim2d'], '.3f')} | {_pm(d['ssim3d'], '.3f')} | {_pm(d['mse'], '.2e')} | "
        f"{d['ms_median']['mean']:.1f} | {p[0]} | {p[1]:g} | {p[2]} |"
    )
    for m in [k for k in s if k.startswith(("lao-", "mc-"))]:
        p = PAPER_TABLE3.get(m)
        ps = f"{p[0]} | {p[1]:g} | {p[2]}" if p else "— | — | —"
        name = f"LAO-{m[4:]} (spread)" if m.startswith("lao") else f"MC-{m[3:]} (boundary LAO)"
        lines.append(
            f"| {name} | {s[m]['ssim2d']:.3f} | {s[m]['ssim3d']:.3f} | {s[m]['mse']:.2e} | "
            f"{s[m]['ms_median']:.1f} | {ps} |"
        )
    if "constant" in s:  # absent from results written before the floor row existed
        c = s["constant"]
        lines.append(
            f"| constant {r['constant_ao']:.3f} (training mean; floor) | {c['ssim2d']:.3f} | "
            f"{c['ssim3d']:.3f} | {c['mse']:.2e} | — | — | — | — |"
        )
    return "\n".join(lines) + "\n"


def format_generalization(r: dict[str, Any]) -> str:
    m = r["models"]
    lines = [
        f"Sect. 4.4 ({r['settings']['strategy']}, {r['settings']['loss']}, "
        f"{r['settings']['size']}³, F = {r['settings']['filters']}, {_budget(r['settings'])}, "
        f"seeds {r['settings']['seeds']}); CT volumes with items: {', '.join(r['ct_training_volumes'])}"
        + (
            f" (no usable random TF: {', '.join(r['ct_volumes_without_items'])})"
            if r.get("ct_volumes_without_items")
            else ""
        ),
        "",
        "| test volume | modality | CT-only SSIM-2D | CT-only MSE | all-data SSIM-2D | all-data MSE |",
        "|---|---|---|---|---|---|",
    ]
    for name, ct in m["ct"]["per_volume"].items():
        al = m["all"]["per_volume"][name]
        lines.append(
            f"| {name} | {ct['modality']} | {_pm(ct['ssim2d'], '.3f')} | {_pm(ct['mse'], '.2e')} | "
            f"{_pm(al['ssim2d'], '.3f')} | {_pm(al['mse'], '.2e')} |"
        )
    lines.append(
        f"| own validation split (held-out training volume) | CT / all | "
        f"{_pm(m['ct']['own_validation_ssim2d'], '.3f')} | {_pm(m['ct']['own_validation_mse'], '.2e')} | "
        f"{_pm(m['all']['own_validation_ssim2d'], '.3f')} | {_pm(m['all']['own_validation_mse'], '.2e')} |"
    )
    return "\n".join(lines) + "\n"
