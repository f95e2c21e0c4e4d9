"""The figures Engel & Ropinski published (Deep Volumetric Ambient Occlusion, IEEE TVCG 2020):
Tables 1–3 and Sect. 4.4, kept here once for the reproduction (:mod:`dvao.train.reproduce`) and
the benchmarks (:mod:`dvao.bench.model`) to compare against."""

from __future__ import annotations

PAPER_GPU = "NVIDIA RTX 2070, fp16 mixed precision, 128³"
"""Where the paper timed its networks."""
PAPER_INFERENCE_MIB = 1322
"""The paper's inference memory (MiB) of its default network."""

PAPER_LOSS_ORDER = ("dssim2d", "dssim2d+mse", "dssim3d", "dssim3d+mse", "mse")
"""Table 1's loss rows in the paper's order (read from its text)."""
PAPER_TABLE1: dict[str, dict[str, tuple[float, float]]] = {
    # loss -> strategy -> (SSIM, MSE), paper Table 1 (test set of 80 CQ500 head CTs, 128³).
    "dssim2d": {
        "preclassified": (0.879, 0.029),
        "global-concat": (0.814, 0.041),
        "adain-texture": (0.737, 0.052),
        "latent-concat-texture": (0.656, 0.076),
        "adain-points": (0.627, 0.084),
        "latent-concat-points": (0.657, 0.084),
    },
    "dssim2d+mse": {
        "preclassified": (0.875, 0.008),
        "global-concat": (0.813, 0.015),
        "adain-texture": (0.673, 0.050),
        "latent-concat-texture": (0.610, 0.062),
        "adain-points": (0.525, 0.112),
        "latent-concat-points": (0.610, 0.051),
    },
    "dssim3d": {
        "preclassified": (0.874, 0.033),
        "global-concat": (0.817, 0.034),
        "adain-texture": (0.625, 0.053),
        "latent-concat-texture": (0.675, 0.074),
        "adain-points": (0.517, 0.078),
        "latent-concat-points": (0.660, 0.075),
    },
    "dssim3d+mse": {
        "preclassified": (0.866, 0.007),
        "global-concat": (0.811, 0.017),
        "adain-texture": (0.681, 0.034),
        "latent-concat-texture": (0.645, 0.055),
        "adain-points": (0.479, 0.089),
        "latent-concat-points": (0.588, 0.070),
    },
    "mse": {
        "preclassified": (0.776, 0.008),
        "global-concat": (0.679, 0.015),
        "adain-texture": (0.508, 0.064),
        "latent-concat-texture": (0.534, 0.063),
        "adain-points": (0.503, 0.092),
        "latent-concat-points": (0.556, 0.057),
    },
}
PAPER_TABLE1_MS = {
    "preclassified": 411,
    "global-concat": 348,
    "adain-texture": 347,
    "latent-concat-texture": 346,
    "adain-points": 329,
    "latent-concat-points": 340,
}
"""Paper Table 1, inference time per strategy (RTX 2070, 128³)."""
PAPER_TABLE2 = {8: (0.843, 0.013, 261), 16: (0.875, 0.008, 411), 24: (0.880, 0.007, 572)}
"""F -> (SSIM, MSE, ms), paper Table 2 (Preclassified, DSSIM-2D + MSE)."""
PAPER_TABLE3 = {
    "dvao": (0.81, 7e-3, 411),
    "lao-16": (0.74, 2e-3, 87),
    "lao-32": (0.83, 7e-4, 111),
    "lao-190": (0.96, 8e-5, 417),
}
"""Method -> (SSIM, MSE, ms), paper Table 3 (128³, RTX 2070)."""
PAPER_GENERALIZATION = {
    "micro-CT": "0.786 (mouse micro-CT), 0.866 (chameleon CT)",
    "MR": "0.751 (MSE 0.021)",
    "EM": "0.869 (MSE 0.022)",
    "CT": "0.875 (Table 1, held-out head CTs)",
}
"""Paper Sect. 4.4: SSIM of the CT-trained model on other structures and modalities."""
