"""AO method names: one grammar (:func:`parse_method`) for every caller, the Monte Carlo and LAO
settings a name means (:func:`settings_for`), the bound on their work (:func:`check_work`) and
the devices a network may run on (:func:`resolve_device`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvao.errors import DvaoError


def resolve_device(device: str) -> str:
    """``device`` when a network can run there: a device that this machine has
    (:func:`dvao.ao.devices.check_device`), but the AO marcher's own ``torch-cpu``."""
    from dvao.ao.devices import check_device

    if device == "torch-cpu":
        raise DvaoError("torch-cpu names an AO marcher; a network runs on cpu, cuda or cuda:N")
    return check_device(device)


METHOD_HELP = (
    "mc (ground truth, 512 rays), mc-N (Monte Carlo with N rays; mc-N@S: at step S, default "
    "0.5), mc-N+filter (then a guided "
    "filter), lao / lao-N (Hernell's LAO, spread light; default 32 rays), lao-boundary[-N] "
    "(= mc-N), dvao[:MODEL] (learned; MODEL = default, denoiser, denoiser-large, denoiser-c2, denoiser-mc8, paper or a path), auto "
    "(the fastest method whose benchmarked SSIM-2D ≥ 0.95 at the nearest grid)"
)


@dataclass(frozen=True)
class Method:
    """A parsed AO method name (:func:`parse_method`)."""

    family: str
    """``mc``, ``lao`` or ``dvao``."""
    rays: int | None = None
    """Rays per voxel (mc, lao)."""
    filter: bool = False
    """Guided filter after Monte Carlo (``mc-N+filter``)."""
    model: str | None = None
    """Learned model name or path (dvao)."""
    step: float | None = None
    """Ray-marching step in AO units (mc, lao; ``mc-64@1``); None = the method's own (0.5)."""

    @property
    def name(self) -> str:
        """The canonical name (``mc-512`` for ``mc``, ``mc-32`` for ``lao-boundary``)."""
        if self.family == "dvao":
            return "dvao" if self.model in (None, "default") else f"dvao:{self.model}"
        at = f"@{self.step:g}" if self.step is not None else ""
        return f"{self.family}-{self.rays}{at}" + ("+filter" if self.filter else "")


def _rays(text: str, name: str) -> int:
    from dvao.ao.settings import MAX_RAYS

    try:
        n = int(text)
    except ValueError:
        raise DvaoError(f"unknown AO method {name!r}: {text!r} is not a ray count") from None
    if not 1 <= n <= MAX_RAYS:
        raise DvaoError(f"AO method {name!r}: rays must be between 1 and {MAX_RAYS}, got {n}")
    return n


def _step(text: str, name: str) -> float | None:
    from dvao.ao.settings import AOSettings

    if not text:
        return None
    try:
        step = float(text)
    except ValueError:
        raise DvaoError(f"unknown AO method {name!r}: {text!r} is not a step") from None
    if not np.isfinite(step) or step <= 0:
        raise DvaoError(f"AO method {name!r}: the step must be a positive number, got {text}")
    AOSettings(step=step)  # its own bounds
    return None if step == AOSettings().step else step


def parse_method(name: str, rays: int | None = None) -> Method:
    """Parse an AO method name (see :data:`METHOD_HELP`); ``rays`` overrides the ray count.

    ``@S`` after the ray count sets the ray-marching step (AO units; default 0.5, the ground
    truth's): ``mc-64@1`` is 64 rays at step 1, half the samples of ``mc-64``.

    >>> parse_method("lao-boundary").name, parse_method("mc").name, parse_method("mc-8+filter").name
    ('mc-32', 'mc-512', 'mc-8+filter')
    >>> parse_method("mc-64@1").name, parse_method("mc-64@1").step, parse_method("mc-8@0.5").name
    ('mc-64@1', 1.0, 'mc-8')
    """
    if rays is not None and (isinstance(rays, bool) or not isinstance(rays, int) or rays <= 0):
        raise DvaoError(f"--rays must be a positive number of rays, got {rays}")
    text = str(name).strip()
    if text == "dvao" or text.startswith("dvao:"):
        model = text[5:] or "default"
        if rays is not None:
            raise DvaoError("--rays does not apply to a learned method (its model fixes it)")
        return Method("dvao", model=model)
    filt = text.endswith("+filter")
    base = text[: -len("+filter")] if filt else text
    base, at, step_text = base.partition("@")
    if at and not step_text:
        raise DvaoError(f"unknown AO method {name!r}: '@' needs a step (e.g. mc-64@1)")
    for prefix, family, default in (
        ("lao-boundary", "mc", 32),
        ("lao", "lao", 32),
        ("mc", "mc", 512),
    ):
        if base == prefix or base.startswith(prefix + "-"):
            n = _rays(base[len(prefix) + 1 :], text) if base != prefix else default
            if filt and family != "mc":
                raise DvaoError(f"unknown AO method {name!r}: +filter applies to mc-N only")
            step = _step(step_text, text)
            return Method(family, rays if rays is not None else n, filt, step=step)
    raise DvaoError(f"unknown AO method {name!r}; use {METHOD_HELP}")


def settings_for(method: Method, step: float | None = None):
    """The :class:`dvao.ao.AOSettings` of a Monte Carlo or LAO method: the ground truth's (or
    LAO-32's) with the method's ray count and, if given, another ``step``."""
    from dvao.ao import GROUND_TRUTH, LAO_PRESETS

    if method.family not in ("mc", "lao"):
        raise DvaoError(f"{method.name} is a learned method: its model fixes its settings")
    if step is not None and method.step is not None and float(step) != method.step:
        raise DvaoError(f"{method.name} sets step {method.step:g}; --step {step:g} contradicts it")
    step = step if step is not None else method.step
    base = GROUND_TRUTH if method.family == "mc" else LAO_PRESETS["lao-32"]
    return base.replace(rays=method.rays, **({"step": step} if step is not None else {}))


GT_128_WORK = 128**3 * 512 * 45
"""Samples of the 128³ ground truth (512 rays × 45 steps), the unit of work in messages."""
MAX_WORK = 1e13
"""More samples than this (≈ 200× the 128³ ground truth) are refused
unless the caller allows slow work (``allow_slow``, ``--allow-slow``)."""


def check_work(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    settings,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
    allow_slow: bool = False,
    explicit_step: bool = False,
    coarsen: int = 1,
) -> tuple[float, str | None]:
    """``(samples, warning)`` of marching ``settings`` on a grid: refuses more than
    :data:`MAX_WORK` samples unless ``allow_slow``, and an explicit step so long that every ray
    takes one sample (binary AO); the warning (None below ten 128³ ground truths) says how much
    work it is. ``coarsen``: the march on the grid that many times coarser, in the volume's own
    units (:func:`dvao.ao.coarse.march_coarse`)."""
    from dvao.ao import ray_geometry
    from dvao.ao.coarse import coarse_settings, coarse_shape
    from dvao.ao.monte_carlo import nominal_samples

    if coarsen > 1:
        unit = unit or min(spacing)
        shape = coarse_shape(shape, coarsen)
        spacing = tuple(s * coarsen for s in spacing)
        settings = coarse_settings(settings, coarsen)

    geo = ray_geometry(shape, spacing, settings, unit, diagonal)
    if explicit_step and geo.samples < 2:
        raise DvaoError(
            f"step {settings.step:g} is as long as the rays ({geo.samples} sample each, "
            "AO would be 0 or 1); use a shorter step"
        )
    work = nominal_samples(shape, settings.rays, geo.samples)
    if work > MAX_WORK and not allow_slow:
        raise DvaoError(
            f"{work:.3g} samples ({list(shape)} voxels × {settings.rays} rays × "
            f"{geo.samples} steps) is {work / GT_128_WORK:.0f}× the work of the 128³ ground "
            "truth; use a larger step or fewer rays, or allow slow work (--allow-slow)"
        )
    warning = None
    if work > 10 * GT_128_WORK:
        warning = f"{work:.3g} samples, {work / GT_128_WORK:.0f}× the work of the 128³ ground truth"
    return work, warning


def march_method(
    method: Method,
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings=None,
    **kw,
) -> np.ndarray:
    """AO of a Monte Carlo or LAO ``method`` on arrays: normalised intensities, an opacity
    table, the voxel spacing. ``settings``: the marching rules (default :func:`settings_for`;
    a dataset item passes its ground truth's rules, :meth:`dvao.ao.AOSettings.replace` d with
    the method's rays); ``kw`` go to the kernel (``unit``, ``diagonal``, ``device``,
    ``progress``, ``cancel``). LAO is Hernell's spread light; ``lao-boundary-N`` is ``mc-N``
    (the light at the ray's end is the ground truth's model). ``+filter`` runs the guided filter
    (:func:`dvao.ao.filter.guided_filter`, guided by the opacity) after Monte Carlo.

    >>> import numpy as np
    >>> from dvao.tf import preset
    >>> v = np.random.default_rng(0).random((8, 8, 8), np.float32)
    >>> march_method(parse_method("lao-8"), v, preset("ramp").lookup_table(), (1, 1, 1)).shape
    (8, 8, 8)
    """
    from dvao.ao import local_ambient_occlusion, monte_carlo_ao

    if settings is None:
        settings = settings_for(method)
    elif method.family in ("mc", "lao"):
        step = {"step": method.step} if method.step is not None else {}
        settings = settings.replace(rays=method.rays, **step)
    if method.family == "mc":
        ao = monte_carlo_ao(intensity, lut, spacing, settings, **kw)
    elif method.family == "lao":
        ao = local_ambient_occlusion(intensity, lut, spacing, settings, light="spread", **kw)
    else:
        raise DvaoError(f"{method.name} is a learned method: run it through ambient_occlusion")
    applied = filter_of(method)
    if applied is not None:
        from dvao.ao.filter import guided_filter
        from dvao.tf import lookup

        ao = guided_filter(ao, lookup(lut, intensity), applied["radius"], applied["eps"])
    return ao


def filter_of(method: Method) -> dict | None:
    """The filter a ``+filter`` method applies after its march, as its record says it (None for a
    method without one): the guided filter with the fitted radius and ε for its ray count,
    guided by the opacity."""
    if not method.filter:
        return None
    from dvao.ao.filter import fitted_parameters

    radius, eps = fitted_parameters(method.rays)
    return {"kind": "guided", "radius": radius, "eps": eps, "guide": "opacity"}
