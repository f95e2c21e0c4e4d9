"""Write a scan resampled (trilinear) to N³ as a uint16 OME-Zarr image: the out-of-core case of
``BENCHMARKS.md`` ("Learned AO at scale"), e.g. the bonsai CT at 1024³ (2 GiB of uint16).

    .venv/bin/python scripts/make_scale_zarr.py ../shared/data/scivis-bonsai/bonsai.vti 1024 \\
        data-build/scale/bonsai-1024.zarr

Values are the source's min-max range mapped to 0…65535. The resampling holds the N³ float32 grid
in memory once (4 GiB at 1024³); ``dvao ao`` on the result never holds it whole.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import zarr

from dvao.atomic import atomic_folder
from dvao.volume import read_volume, resize_trilinear
from dvao.volume.zarr_store import ome_attributes


def main(source: str, n: int, out: str) -> None:
    volume = read_volume(source)
    data = resize_trilinear(volume.data, (n, n, n))
    lo, hi = float(volume.data.min()), float(volume.data.max())
    data -= lo
    data *= 65535.0 / max(hi - lo, 1e-12)
    np.clip(data, 0, 65535, out=data)
    spacing = tuple(s * m / n for s, m in zip(volume.spacing, volume.shape))
    with atomic_folder(out) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=2)
        array = group.create_array("0", shape=(n, n, n), chunks=(128, 128, 128), dtype="uint16")
        for z in range(0, n, 128):
            array[z : z + 128] = np.rint(data[z : z + 128]).astype(np.uint16)
        group.attrs.update(ome_attributes(spacing, volume.origin, volume.direction, Path(out).stem))
    print(f"{out}: {n}³ uint16, spacing {spacing} mm")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
