"""``dvao demo``: the main job on the built-in sample (what ``make demo`` runs).

Loads the built-in cement micro-CT (a volume of the pinned validation set: the scores are
held-out scores), prints its ``dvao info`` and its split, draws a random TF with the paper's
generator (seed 0) next to it, and runs ``dvao compare`` with the validation set's ``micro-ct`` TF:
ground truth, the benchmark's ``auto`` pick, the learned default, the paper's network and LAO-32
side by side, a figure and a JSON table in the output folder, and the table printed.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run the main job on the built-in sample (make demo)")
    p.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    p.add_argument(
        "--model", default=None, help="learned model for dvao (default: the shipped default)"
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dvao.atomic import atomic_write_text
    from dvao.cli._common import check_output_folder, json_default, write_ao_output
    from dvao.cli.compare import format_table
    from dvao.compare import compare, save_figure
    from dvao.render import Camera, RenderSettings
    from dvao.samples import DEMO_SPLIT, DEMO_TF, DEMO_VOLUME
    from dvao.tf.formats import read_tf, write_tf
    from dvao.tf.peaks import histogram_peaks
    from dvao.tf.random import random_transfer_function
    from dvao.volume.io import load_volume

    t_start = time.perf_counter()
    out = Path(args.out)
    names = ["random-tf.json", "compare.png", "compare.json"]
    check_output_folder(out, [], files=names)  # before minutes of work, not after
    out.mkdir(parents=True, exist_ok=True)
    volume = load_volume(DEMO_VOLUME)
    lo, hi = volume.meta["value_range"]
    print(
        f"sample: {DEMO_VOLUME.name}  shape [z, y, x] = {list(volume.shape)}  spacing "
        f"{list(volume.spacing)}  stored {volume.meta['dtype']} {lo:g} … {hi:g}"
    )
    print(f"split: {DEMO_SPLIT}")
    peaks = histogram_peaks(volume.data)[:3]
    print("histogram peaks (normalised): " + ", ".join(f"{p['position']:.3f}" for p in peaks))

    random_tf = random_transfer_function(volume.data, 0)
    write_tf(random_tf, out / "random-tf.json")
    print(
        f"random TF (paper generator, seed 0): {len(random_tf.opacity_points)} points → "
        f"{out / 'random-tf.json'}"
    )

    tf = read_tf(DEMO_TF)
    result = compare(
        volume,
        tf,
        methods=["auto", "dvao", "mc-16@1", "mc-64", "dvao:paper", "lao-32"],
        model=args.model,
        device=args.device,
        camera=Camera(azimuth=30.0, elevation=20.0, zoom=0.8),
        settings=RenderSettings(width=384, height=384),
        progress=True,
    )
    save_figure(
        result, out / "compare.png", title="dvao demo: cement micro-CT (validation set), 128³"
    )
    for name, m in result.methods.items():
        slug = name.lower().replace(" ", "-")
        write_ao_output(
            volume,
            m.ao,
            out / f"ao-{slug}.nrrd",
            {
                "method": name,
                "seconds": m.seconds,
                "metrics_vs_ground_truth": m.metrics,
                "input": str(DEMO_VOLUME),
                "tf": str(DEMO_TF),
                **m.info,
            },
        )
    report = {
        "volume": str(DEMO_VOLUME),
        "tf": str(DEMO_TF),
        "split": DEMO_SPLIT,
        "shape": list(volume.shape),
        "methods": result.table(),
        "notes": result.notes,
        "total_seconds": time.perf_counter() - t_start,
    }
    atomic_write_text(
        out / "compare.json", json.dumps(report, indent=2, default=json_default) + "\n"
    )
    print(format_table(result.table()))
    for note in result.notes:
        print(f"note: {note}")
    print(
        f"wrote {out / 'compare.png'}, {out / 'compare.json'} and the AO volumes "
        f"({report['total_seconds']:.0f} s in all)"
    )
    return 0
