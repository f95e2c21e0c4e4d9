"""The inner step of the AO ray marcher, written as explicit 16-lane LLVM vector code.

:func:`tile_step` advances the rays of a *tile* of voxels by one sample: ``ROWS`` neighbouring
rows ``j … j+ROWS−1`` of one z-slice, 16 consecutive voxels ``i`` of each. Every voxel of the
tile uses the same (direction, step), hence the same neighbour offsets and trilinear weights
(:func:`dvao.ao.rays.ray_tables`), so the tile needs

* ``2 · (ROWS + 1)`` pairs of contiguous 16-float loads: padded rows ``jy … jy+ROWS`` of planes
  ``kz`` and ``kz + 1``, each at ``x`` and ``x + 1``. Output row ``j`` interpolates padded rows
  ``jy+r`` and ``jy+r+1``, so neighbouring output rows share the x-interpolated rows;
* one table read per voxel for the two texels ``lut[t]`` and ``lut[t+1]`` at once: a 64-bit
  gather (``vpgatherdq``, scale 4) of 8 lanes, twice, then a de-interleave;
* the masked front-to-back update ``occ ← occ + (1 − occ)·α`` for lanes whose ray is inside the
  box along ``x`` (``lo ≤ i < hi``), whose row is still inside along ``y`` (bit ``r`` of ``rows``)
  and which have not terminated (``occ < early_stop``). LAO's spread light also adds
  ``w·δ`` to ``dark``.

It returns a 64-bit mask with bit ``16·r + l`` set when lane ``l`` of row ``r`` is still live
after the step; a tile whose mask is 0 is done for this direction (all three conditions only
ever switch lanes off as the ray advances). Its arguments come in named groups, as they change:
:class:`TileVolume` and :class:`TileState` once per row group, :class:`TileSample` once per
(direction, step), and the tile's first voxel ``b``.

Why hand-written: LLVM's loop vectoriser splits short runs into scalar remainders and will not
emit gathers on current x86 tunings, so the numba loops it replaced ran at a third of this
speed. Off AVX-512 the gathers become lane-by-lane loads (same results, bit for bit: a test
compares both on this machine).

Numba's on-disk cache keys the marcher on ``numba_backend.py`` only: after editing this file, delete
the cached builds (``find src -name '*.nbi' -o -name '*.nbc' | xargs rm``).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import llvmlite.binding as llvm
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 16
"""Voxels per tile row (one 512-bit float32 vector)."""
ROWS = 4
"""Output rows per tile: ``ROWS · LANES`` live bits fit the returned 64-bit mask."""


class TileVolume(NamedTuple):
    """What a tile step reads (the same for every tile of a row group)."""

    vp: np.ndarray
    """float32: the flat zero-padded volume (with a margin, so that masked lanes read in bounds)."""
    lut: np.ndarray
    """float32: the opacity table."""
    sy: int
    """The padded volume's row stride."""
    sz: int
    """Its plane stride."""


class TileState(NamedTuple):
    """The per-voxel state that a tile step updates (one row group's work rows)."""

    occ: np.ndarray
    """float32 flat ``[ROWS, width]``: accumulated occlusion."""
    dark: np.ndarray
    """float32 flat ``[ROWS, width]``: light-weighted occlusion increments (spread light only)."""
    width: int
    """Row length of ``occ`` and ``dark`` (a multiple of :data:`LANES`)."""
    es: float
    """The early stop (float32): lanes whose ``occ`` reached it are done."""


class TileSample(NamedTuple):
    """One (direction, step): the same for every tile that it advances."""

    base: int
    """Flat index of voxel ``i = 0``'s lower neighbour in padded row ``jy`` of plane ``kz``."""
    wx: float
    """Upper-neighbour weights (float32), per axis."""
    wy: float
    wz: float
    wm: float
    """The spread-light weight of this sample (float32)."""
    lo: int
    """Voxels ``lo ≤ i < hi`` still have this sample inside the box along ``x``."""
    hi: int
    rows: int
    """Bit ``r``: row ``r`` still has this sample inside the box along ``y``."""


def _host_has_avx512() -> bool:
    """Whether numba compiles for a target with AVX-512F (host CPU, or NUMBA_CPU_NAME/FEATURES)."""
    if os.environ.get("DVAO_NO_AVX512"):
        return False
    from numba.core import config

    if config.CPU_FEATURES:  # an explicit feature string decides
        return "+avx512f" in config.CPU_FEATURES.split(",")
    if (
        config.CPU_NAME and config.CPU_NAME != "host"
    ):  # a named (e.g. generic) target: stay portable
        return False
    try:
        return bool(llvm.get_host_cpu_features().get("avx512f", False))
    except Exception:  # unknown host: take the portable path
        return False


HAS_AVX512 = _host_has_avx512()

_f32 = ir.FloatType()
_i1, _i32, _i64 = ir.IntType(1), ir.IntType(32), ir.IntType(64)
_vf = ir.VectorType(_f32, LANES)
_vi = ir.VectorType(_i32, LANES)
_vi8 = ir.VectorType(_i32, 8)
_vq8 = ir.VectorType(_i64, 8)
_vm8 = ir.VectorType(_i1, 8)


def _splat(builder: ir.IRBuilder, value: ir.Value) -> ir.Value:
    vt = ir.VectorType(value.type, LANES)
    v = builder.insert_element(ir.Constant(vt, None), value, ir.Constant(_i32, 0))
    return builder.shuffle_vector(v, ir.Constant(vt, None), ir.Constant(_vi, [0] * LANES))


def _texel_pairs(
    builder: ir.IRBuilder, lut: ir.Value, t: ir.Value, avx512: bool
) -> tuple[ir.Value, ir.Value]:
    """``(lut[t], lut[t + 1])`` for 16 lanes of ``t``."""
    if avx512:
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(_vq8, [_vq8, i8p, _vi8, _vm8, _i32])
        fn = cgutils.get_or_insert_function(
            builder.module, fnty, "llvm.x86.avx512.mask.gather.dpq.512"
        )
        base = builder.bitcast(lut, i8p)
        halves = []
        for h in (0, 8):
            idx = builder.shuffle_vector(t, t, ir.Constant(_vi8, list(range(h, h + 8))))
            q = builder.call(
                fn,
                [
                    ir.Constant(_vq8, None),
                    base,
                    idx,
                    ir.Constant(_vm8, [1] * 8),
                    ir.Constant(_i32, 4),
                ],
            )
            halves.append(builder.bitcast(q, _vf))  # lanes (lut[t], lut[t+1]) interleaved
        a0 = builder.shuffle_vector(halves[0], halves[1], ir.Constant(_vi, list(range(0, 32, 2))))
        a1 = builder.shuffle_vector(halves[0], halves[1], ir.Constant(_vi, list(range(1, 32, 2))))
        return a0, a1
    a0 = a1 = ir.Constant(_vf, None)
    for lane in range(LANES):
        at = ir.Constant(_i32, lane)
        p = builder.gep(lut, [builder.extract_element(t, at)])
        a0 = builder.insert_element(a0, builder.load(p), at)
        a1 = builder.insert_element(a1, builder.load(builder.gep(p, [ir.Constant(_i32, 1)])), at)
    return a0, a1


_GROUPS = (TileVolume, TileState, TileSample)
"""The argument groups of a tile step, in its order (its last argument, ``b``, is a number)."""


def _make_tile_step(spread: bool, avx512: bool):
    @intrinsic
    def tile_step(typingctx, volume, state, sample, b):
        """Advance one tile by one sample; see the module docstring.

        ``volume``: a :class:`TileVolume`; ``state``: a :class:`TileState`; ``sample``: a
        :class:`TileSample`; ``b``: the tile's first voxel.
        """
        sig = types.int64(volume, state, sample, b)

        def codegen(context, builder, signature, args):
            def field(k, name):
                """``(numba type, LLVM value)`` of field ``name`` of argument ``k`` (0–2)."""
                i = _GROUPS[k]._fields.index(name)
                return signature.args[k].types[i], builder.extract_value(args[k], i)

            def array(k, name):
                ty, value = field(k, name)
                return context.make_array(ty)(context, builder, value)

            def arg(k, name, ty=types.intp):
                fty, value = field(k, name) if name else (signature.args[k], args[k])
                return context.cast(builder, value, fty, ty)

            V, S, T, B = 0, 1, 2, 3  # volume, state, sample, b
            avp, alut = array(V, "vp"), array(V, "lut")
            aocc, adark = array(S, "occ"), array(S, "dark")
            base_, sy_, sz_ = arg(T, "base"), arg(V, "sy"), arg(V, "sz")
            width_, b_ = arg(S, "width"), arg(B, None)
            ax1, ay1, az1, wm_ = (arg(T, k, types.float32) for k in ("wx", "wy", "wz", "wm"))
            es_ = arg(S, "es", types.float32)
            rows_ = arg(T, "rows", types.int64)
            one = ir.Constant(_f32, 1.0)
            vzero = ir.Constant(_vf, [0.0] * LANES)
            vone = ir.Constant(_vf, [1.0] * LANES)
            vax0, vax1 = _splat(builder, builder.fsub(one, ax1)), _splat(builder, ax1)
            vay0, vay1 = _splat(builder, builder.fsub(one, ay1)), _splat(builder, ay1)
            vaz0, vaz1 = _splat(builder, builder.fsub(one, az1)), _splat(builder, az1)
            fma = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(_vf, [_vf, _vf, _vf]), "llvm.fma.v16f32"
            )

            def lerp(a, c, w0, w1):  # a·w0 + c·w1, as the plain oracle's (1 − w)·a + w·c
                return builder.call(fma, [a, w0, builder.fmul(c, w1)])

            vfp = _vf.as_pointer()
            p0 = builder.add(base_, b_)

            def x_lerped(offset):
                ptr = builder.gep(avp.data, [builder.add(p0, offset)])
                lo_ = builder.load(builder.bitcast(ptr, vfp), align=4)
                hi_ = builder.load(
                    builder.bitcast(builder.gep(ptr, [ir.Constant(_i64, 1)]), vfp), align=4
                )
                return lerp(lo_, hi_, vax0, vax1)

            near = [x_lerped(builder.mul(ir.Constant(_i64, r), sy_)) for r in range(ROWS + 1)]
            far = [
                x_lerped(builder.add(sz_, builder.mul(ir.Constant(_i64, r), sy_)))
                for r in range(ROWS + 1)
            ]

            n_tex = context.cast(
                builder, builder.extract_value(alut.shape, 0), types.intp, types.int32
            )
            top = builder.sub(n_tex, ir.Constant(_i32, 1))
            vftop = _splat(builder, builder.sitofp(top, _f32))
            vtmax = _splat(builder, builder.sub(top, ir.Constant(_i32, 1)))
            lane = builder.add(
                _splat(builder, arg(B, None, types.int32)), ir.Constant(_vi, list(range(LANES)))
            )
            inside_x = builder.and_(
                builder.icmp_signed(">=", lane, _splat(builder, arg(T, "lo", types.int32))),
                builder.icmp_signed("<", lane, _splat(builder, arg(T, "hi", types.int32))),
            )
            ves, vwm = _splat(builder, es_), _splat(builder, wm_)
            # Three phases over the rows, so that the four rows' table gathers are in flight together.
            texel = []
            for r in range(ROWS):
                v = lerp(
                    lerp(near[r], near[r + 1], vay0, vay1),
                    lerp(far[r], far[r + 1], vay0, vay1),
                    vaz0,
                    vaz1,
                )
                v = builder.select(builder.fcmp_ordered(">", v, vzero), v, vzero)
                v = builder.select(builder.fcmp_ordered("<", v, vone), v, vone)
                pos = builder.fmul(v, vftop)
                t = builder.fptosi(pos, _vi)
                t = builder.select(builder.icmp_signed("<", t, vtmax), t, vtmax)
                texel.append((t, builder.fsub(pos, builder.sitofp(t, _vf))))
            pairs = [_texel_pairs(builder, alut.data, t, avx512) for t, _ in texel]
            result = ir.Constant(_i64, 0)
            for r in range(ROWS):
                f = texel[r][1]
                a0, a1 = pairs[r]
                alpha = lerp(a0, a1, builder.fsub(vone, f), f)
                at = builder.add(builder.mul(ir.Constant(_i64, r), width_), b_)
                optr = builder.bitcast(builder.gep(aocc.data, [at]), vfp)
                o = builder.load(optr, align=4)
                row_on = _splat(
                    builder, builder.trunc(builder.lshr(rows_, ir.Constant(_i64, r)), _i1)
                )
                active = builder.and_(inside_x, row_on)
                live = builder.and_(active, builder.fcmp_ordered("<", o, ves))
                delta = builder.select(live, builder.fmul(builder.fsub(vone, o), alpha), vzero)
                o2 = builder.fadd(o, delta)
                builder.store(o2, optr, align=4)
                if spread:
                    dptr = builder.bitcast(builder.gep(adark.data, [at]), vfp)
                    builder.store(
                        builder.call(fma, [vwm, delta, builder.load(dptr, align=4)]), dptr, align=4
                    )
                still = builder.and_(active, builder.fcmp_ordered("<", o2, ves))
                bits = builder.zext(builder.bitcast(still, ir.IntType(LANES)), _i64)
                result = builder.or_(result, builder.shl(bits, ir.Constant(_i64, LANES * r)))
            return result

        return sig, codegen

    return tile_step


tile_step_occlusion = _make_tile_step(spread=False, avx512=HAS_AVX512)
"""Ground-truth update (light at the ray's end): ``occ`` only."""
tile_step_spread = _make_tile_step(spread=True, avx512=HAS_AVX512)
"""LAO's spread light: ``occ`` and the light-weighted ``dark``."""
portable_tile_step_spread = _make_tile_step(spread=True, avx512=False)
"""The lane-by-lane gather variant (what hosts without AVX-512 run); tested against the above."""
