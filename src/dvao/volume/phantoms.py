"""Synthetic volumes of known geometry: training data where scans are scarce.

The denoiser fails most on thin sharp structures and dense porous material (``docs/learned-ao.md``
§6); scans of those are few. Each phantom here is a binary material mask of a known
construction, blurred by a Gaussian of ``blur`` voxels (the scanner's partial-volume effect)
and given Gaussian noise of ``noise`` (in units of the material's value, 1), on a cube of
``size`` voxels of unit spacing:

- ``plates``: thin slabs of random orientation, ``thickness`` voxels thick;
- ``rods``: straight cylinders of random direction, ``thickness`` voxels across;
- ``shells``: hollow spheres, walls ``thickness`` voxels thick;
- ``lattice``: a CAD-like periodic strut lattice, struts ``thickness`` voxels across along the
  three axes, with a random period of ``size / 8`` to ``size / 4`` and a random phase;
- ``foam``: dense porous material, a smoothed random field thresholded so that the material
  fills ``1 − porosity`` of the cube exactly (to the voxel).

Every draw comes from ``numpy.random.default_rng(seed)``: the same arguments give the same bytes.
"""

from __future__ import annotations

import numpy as np

from dvao.errors import DvaoError
from dvao.volume.volume import Volume

PHANTOMS = ("plates", "rods", "shells", "lattice", "foam")
"""The phantom kinds, by name."""
MAX_SIZE = 512
"""Largest phantom edge (a 512³ float32 phantom is 0.5 GiB)."""


def _directions(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _grid(size: int) -> np.ndarray:
    """Voxel-centre coordinates ``[3, size, size, size]`` (z, y, x)."""
    return np.stack(np.meshgrid(*(np.arange(size, dtype=np.float32),) * 3, indexing="ij"))


def material_mask(
    kind: str,
    size: int,
    *,
    count: int = 6,
    thickness: float = 2.0,
    porosity: float = 0.6,
    seed: int = 0,
) -> np.ndarray:
    """The phantom's material, a boolean ``[size, size, size]`` array (module docstring)."""
    if kind not in PHANTOMS:
        raise DvaoError(f"unknown phantom {kind!r}; choose one of {', '.join(PHANTOMS)}")
    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= MAX_SIZE:
        raise DvaoError(f"phantom size must be a whole number in 16…{MAX_SIZE}, got {size!r}")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise DvaoError(f"phantom count must be a whole number ≥ 1, got {count!r}")
    if not np.isfinite(thickness) or not 0.5 <= thickness <= size / 4:
        raise DvaoError(f"phantom thickness must lie in 0.5…{size / 4:g} voxels, got {thickness}")
    if not np.isfinite(porosity) or not 0.0 < porosity < 1.0:
        raise DvaoError(f"phantom porosity must lie strictly between 0 and 1, got {porosity}")
    rng = np.random.default_rng(seed)
    if kind == "foam":
        from scipy.ndimage import gaussian_filter

        field = gaussian_filter(rng.normal(size=(size,) * 3).astype(np.float32), size / 24)
        # the largest round((1 − porosity) · N) values of the field are material: the porosity
        # holds to the voxel
        n_material = int(round((1.0 - porosity) * field.size))
        mask = np.zeros(field.size, bool)
        mask[np.argsort(field, axis=None)[field.size - n_material :]] = True
        return mask.reshape(field.shape)
    p = _grid(size)
    mask = np.zeros((size,) * 3, bool)
    if kind == "lattice":
        period = max(rng.uniform(size / 8, size / 4), 2 * thickness + 1)
        phase = rng.uniform(0, period, size=3)
        near = [np.abs((p[a] - phase[a]) / period - np.round((p[a] - phase[a]) / period)) * period
                for a in range(3)]  # fmt: skip
        half = thickness / 2
        for a in range(3):  # struts along axis a: near a lattice line in the two other axes
            b, c = (x for x in range(3) if x != a)
            mask |= (near[b] < half) & (near[c] < half)
        return mask
    for _ in range(count):
        point = rng.uniform(0.2 * size, 0.8 * size, size=3).astype(np.float32)
        rel = p - point[:, None, None, None]
        if kind == "plates":
            n = _directions(rng, 1)[0].astype(np.float32)
            mask |= np.abs(np.tensordot(n, rel, axes=1)) < thickness / 2
        elif kind == "rods":
            d = _directions(rng, 1)[0].astype(np.float32)
            along = np.tensordot(d, rel, axes=1)
            dist2 = (rel**2).sum(0) - along**2
            mask |= dist2 < (thickness / 2) ** 2
        else:  # shells
            radius = rng.uniform(0.08 * size, 0.25 * size)
            r = np.sqrt((rel**2).sum(0))
            mask |= np.abs(r - radius) < thickness / 2
    return mask


def phantom(
    kind: str,
    size: int = 128,
    *,
    count: int = 6,
    thickness: float = 2.0,
    porosity: float = 0.6,
    blur: float = 0.7,
    noise: float = 0.05,
    seed: int = 0,
) -> Volume:
    """A phantom volume: :func:`material_mask` as 1 in 0, blurred and noisy (float32)."""
    from scipy.ndimage import gaussian_filter

    if not np.isfinite(blur) or not 0.0 <= blur <= 4.0:
        raise DvaoError(f"phantom blur must lie in 0…4 voxels, got {blur}")
    if not np.isfinite(noise) or not 0.0 <= noise <= 1.0:
        raise DvaoError(f"phantom noise must lie in 0…1, got {noise}")
    mask = material_mask(kind, size, count=count, thickness=thickness, porosity=porosity, seed=seed)
    data = mask.astype(np.float32)
    if blur > 0:
        data = gaussian_filter(data, blur)
    if noise > 0:
        data += np.random.default_rng([seed, 1]).normal(0.0, noise, data.shape).astype(np.float32)
    return Volume(data, spacing=(1.0, 1.0, 1.0))
