"""A 16-lane table gather for the numba kernels.

LLVM's loop vectoriser will not emit gathers on current x86 tunings (they were marked slow after
the 2023 "Downfall" microcode), so the lookup-table read of :mod:`dvao.ao.monte_carlo` would run
one lane at a time. :func:`gather16` issues the AVX-512 ``vgatherdps`` directly where the CPU has
it and falls back to a plain loop elsewhere; both give identical results.
"""

from __future__ import annotations

import llvmlite.binding as llvm
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 16


def _host_has_avx512() -> bool:
    try:
        return bool(llvm.get_host_cpu_features().get("avx512f", False))
    except Exception:  # unknown host: take the portable path
        return False


HAS_AVX512 = _host_has_avx512()


@intrinsic
def _gather16_avx512(typingctx, table, index, out, start, shift):
    """``out[start:start+16] = table[index[start:start+16] + shift]`` with one vgatherdps."""
    sig = types.void(table, index, out, start, shift)

    def codegen(context, builder, signature, args):
        tab = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.make_array(signature.args[1])(context, builder, args[1])
        dst = context.make_array(signature.args[2])(context, builder, args[2])
        s = context.cast(builder, args[3], signature.args[3], types.intp)
        sh = context.cast(builder, args[4], signature.args[4], types.intp)
        i8p = ir.IntType(8).as_pointer()
        vi = ir.VectorType(ir.IntType(32), LANES)
        vf = ir.VectorType(ir.FloatType(), LANES)
        vm = ir.VectorType(ir.IntType(1), LANES)
        fnty = ir.FunctionType(vf, [vf, i8p, vi, vm, ir.IntType(32)])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.avx512.mask.gather.dps.512")
        lanes = builder.load(builder.bitcast(builder.gep(idx.data, [s]), vi.as_pointer()), align=4)
        base = builder.bitcast(builder.gep(tab.data, [sh]), i8p)
        got = builder.call(fn, [ir.Constant(vf, None), base, lanes,
                                ir.Constant(vm, [1] * LANES), ir.Constant(ir.IntType(32), 4)])
        builder.store(got, builder.bitcast(builder.gep(dst.data, [s]), vf.as_pointer()), align=4)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, inline="always")
def _gather16_loop(table, index, out, start, shift):
    for i in range(start, start + LANES):
        out[i] = table[index[i] + shift]


gather16 = _gather16_avx512 if HAS_AVX512 else _gather16_loop
"""``out[start:start+16] = table[index[start:start+16] + shift]``; arrays must hold 16 from ``start``."""
