"""Write docs/benchmarks/validation.json: the pinned validation set of the quality benchmark.

    .venv/bin/python scripts/make_validation_set.py ../shared/data docs/benchmarks/validation.json

Volumes are named by their path under ``shared/data`` and their sha256; each carries its TFs as
full definitions in the native volume's normalised intensity (min–max), so the set never moves
when the generator, the presets or ``shared/data`` change. Per volume: three TFs of the paper's
random generator (seeds 0, 1, 2 on the native normalised volume) and two hand-made ones (presets
chosen by modality). ``excluded`` lists every file that must stay out of training and tuning:
the validation volumes and other files of the same subjects. ``tune`` names the volumes that
early stopping and learning-rate schedules may use.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from dvao.tf import preset, random_transfer_function
from dvao.tf.formats import tf_to_document
from dvao.volume import load_volume

VOLUMES = [
    ("cement", "qim3d-examples/cement_128x128x128.tif", "micro-CT", ["micro-ct", "ramp"]),
    (
        "totalseg-ct",
        "totalsegmentator-example/example_ct.nii.gz",
        "CT (HU)",
        ["ct-bone", "ct-soft-tissue"],
    ),
    (
        "mni152-t1",
        "nilearn-mni152/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz",
        "MR",
        ["mr-default", "ramp"],
    ),
    ("hydrogen", "vtk-examples/hydrogen.vti", "simulation", ["ramp", "mr-default"]),
]
SAME_SUBJECT = [
    "totalsegmentator-example/example_ct_sm.nii.gz",
    "totalsegmentator-example/example_seg.nii.gz",
    "nilearn-mni152/mni_icbm152_gm_tal_nlin_sym_09a_converted.nii.gz",
    "nilearn-mni152/mni_icbm152_wm_tal_nlin_sym_09a_converted.nii.gz",
]
TUNE = ["qim3d-examples/NT_128x128x128.tif", "vtk-examples/vase.vti"]
NATIVE = "mni152-t1"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(root: str, out: str) -> None:
    root_p = Path(root)
    volumes = []
    for name, rel, kind, presets in VOLUMES:
        v = load_volume(root_p / rel)
        norm = v.meta["normalization"]
        tfs = []
        for seed in (0, 1, 2):
            tf = random_transfer_function(v.data, seed)
            tfs.append(
                {
                    "name": f"random-{seed}",
                    "origin": {"generator": "paper", "seed": seed},
                    "tf": tf_to_document(tf),
                }
            )
        for p in presets:
            tf = preset(p)
            if tf.data_range is not None:
                tf = tf.to_normalized(norm["low"], norm["high"])
            tf.name = p
            tfs.append({"name": p, "origin": {"preset": p}, "tf": tf_to_document(tf)})
        volumes.append(
            {
                "name": name,
                "path": rel,
                "sha256": sha256(root_p / rel),
                "kind": kind,
                "shape": list(v.shape),
                "spacing": list(v.spacing),
                "normalization": norm,
                "tfs": tfs,
            }
        )
    doc = {
        "about": "The pinned validation set of `dvao bench quality` (scripts/make_validation_set.py). "
        "Scored only: never trained or tuned on. TFs are in the native volume's min-max "
        "normalised intensity.",
        "volumes": volumes,
        "native": NATIVE,
        "excluded": [v["path"] for v in volumes] + SAME_SUBJECT,
        "tune": TUNE,
    }
    Path(out).write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:3])
