"""Tap sums of the stencil kernel's bundles as int16 pair dot products (x86 AVX512-VNNI).

The float64 bundle loop spends two conversions on every coefficient word (int16 -> int32 ->
float64) beside its one multiply-add, and on a Zen 5 core those conversions, not the multiplies,
bound it (docs/performance.md, "int16 pair dot products"). ``vpdpwssd`` multiplies the 32
int16 words of one register by the 32 of another and adds each adjacent pair of products into
one of 16 int32 lanes, in one instruction. So two taps of a cell go into one lane: their two
coefficient words sit side by side in an int32 "pair plane" word, and their two source words
are put side by side at run time.

A source word is a state word of up to 24 bits, so it is split into y = 256 * hi + lo, with lo
its low 8 bits (0 .. 255) and hi = y >> 8 (arithmetic: bits 8 .. 23 of the word), exactly. So both
halves of a pair word are bytes of the two source words, and one byte shuffle each builds the low
and the high pair words (``vpermt2b`` on a CPU with AVX512-VBMI, another byte-shuffle sequence of
LLVM's choice elsewhere; the low one then masked), where the sign-extending split this replaced
took 14 shifts and logic operations a pair beside its 6 dot products. Two int32 accumulators per
destination layer collect sum(c * lo) and sum(c * hi), and the tap sum is lo_sum + 256 * hi_sum.
Every sum is an exact integer as long as neither accumulator can leave int32; ``fits`` checks that
from the coefficient words and the state range. The result is the same integer as the float64 (or
int64) path's, in any order of the taps.

``tile`` is an LLVM intrinsic: sixteen cells of every source pair into the three destination
layers' accumulators. It runs only where the CPU has AVX512-VNNI and AVX512-BW (``available``).
"""
from __future__ import annotations

import functools
import os

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["LANES", "acc_pitch", "available", "fits", "pair_planes", "tile"]

LANES = 16                  # int32 lanes of a zmm register: cells per tile
_I32 = ir.IntType(32)
_V32 = ir.VectorType(_I32, LANES)
_V8 = ir.VectorType(ir.IntType(8), 4 * LANES)
# byte k of the two sources' 128 bytes (little-endian words, the second source's from 64): a pair
# word's low half is the first source's byte 0 (then masked to 0 .. 255), its high half the
# second's; the high parts are bytes 1 and 2 of each, the word's bits 8 .. 23 (= y >> 8 as int16)
_LO_BYTES = ir.Constant(ir.VectorType(_I32, 4 * LANES),
                        [v for i in range(LANES) for v in (4 * i, 4 * i + 1, 64 + 4 * i, 64 + 4 * i + 1)])
_HI_BYTES = ir.Constant(ir.VectorType(_I32, 4 * LANES),
                        [v for i in range(LANES) for v in (4 * i + 1, 4 * i + 2, 64 + 4 * i + 1, 64 + 4 * i + 2)])


@functools.cache
def available() -> bool:
    """Whether this process compiles for a CPU with AVX512-VNNI and AVX512-BW: the host's own
    (numba compiles for it unless NUMBA_CPU_NAME names another CPU). Asked once per process
    (LLVM's feature query takes about 0.15 ms, and every model build asks)."""
    if os.environ.get("NUMBA_CPU_NAME", "host") != "host":
        return False
    import llvmlite.binding as ll
    try:
        feats = ll.get_host_cpu_features()
    except RuntimeError:                       # (a host whose features LLVM cannot read)
        return False
    return bool(feats.get("avx512vnni") and feats.get("avx512bw") and feats.get("avx512f"))


def fits(coef_abs_sum: float, y_max: int) -> bool:
    """Whether both int32 accumulators stay exact: ``coef_abs_sum`` is the largest sum over a
    destination layer's bundle taps of |coefficient word| in any cell, ``y_max`` the largest
    |source word|. The high parts (y >> 8, at most (y_max >> 8) + 1 in magnitude) must fit int16,
    which also keeps every word within the 24 bits the byte shuffles take; the low parts are at
    most 255."""
    hi = (y_max >> 8) + 1
    return hi < 2 ** 15 and coef_abs_sum * max(hi, 255) < 2 ** 31


def pair_planes(planes: np.ndarray, rows: np.ndarray, width: int, origin: int = 0) -> np.ndarray:
    """The int32 pair planes of int16 ``planes``, tile-major: ``out[j, k, i]`` holds, for compute
    index ``origin + 16 j + i``, the words of plane rows ``rows[k, 0]`` (low half) and
    ``rows[k, 1]`` (high half; -1: a zero word); tiles up to column ``width`` (at least the
    planes', zeros beyond: a tile may run past).

    A tile's words for every pair are one contiguous run of whole 64-byte lines, so a step reads
    the pair planes as one sequential stream; with row-major planes (a row per pair and
    destination, 33 rows at 128 x 128 x 3: as many streams) and the older pair-word split, which
    alone changed nothing, the step ran 1.13-1.22x slower (docs/performance.md, eleventh stop)."""
    n_tiles = -(-(width - origin) // LANES)
    raw = np.zeros(n_tiles * rows.shape[0] * LANES + LANES, np.int32)
    skip = (-(raw.ctypes.data // 4)) % LANES                  # (numpy aligns to 16 bytes at least)
    out = raw[skip:skip + n_tiles * rows.shape[0] * LANES].reshape(n_tiles, rows.shape[0], LANES)
    m = planes.shape[1] - origin
    for k, (a, b) in enumerate(rows):
        lo = planes[a, origin:].astype(np.int32) & 0xFFFF
        hi = planes[b, origin:].astype(np.int32) << 16 if b >= 0 else 0
        col = np.zeros(n_tiles * LANES, np.int32)
        col[:m] = lo | hi
        out[:, k, :] = col.reshape(n_tiles, LANES)
    return out


@njit(cache=True)
def acc_pitch(n: int, itemsize: int) -> int:
    """Columns of a block's accumulator rows for ``n`` cells of ``itemsize`` bytes: whole tiles,
    and rows that do not start within 256 bytes of one another modulo 4 KiB (a load at a recent
    store's address modulo 4 KiB waits as if it overlapped it, ``stencil.ALIAS_BYTES``)."""
    p = -(-n // LANES) * LANES
    while (p * itemsize) % 4096 < 256 or (p * itemsize) % 4096 > 4096 - 256:
        p += LANES
    return p


_HOST_VNNI = available()


def _ptr(context, builder, arrty, arr, idx):
    ary = context.make_array(arrty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, arrty, ary, idx, wraparound=False)


def _load(builder, ptr):
    return builder.load(builder.bitcast(ptr, _V32.as_pointer()), align=4)


def _splat(v: int):
    return ir.Constant(_V32, [v] * LANES)


@intrinsic
def tile(typingctx, acc, x, pairs, plan, d0, d1, d2, o, kc, t, first):
    """Sixteen cells of every source pair: acc[d0], acc[d1], acc[d2] (the destination layers'
    accumulator rows, float64 or int64 words) at columns t .. t + 15 ``first`` ? set to : plus
    the tap sums. ``x``: the padded state words, flat (every layer's row after the other);
    ``plan`` (``StencilModel._pair_plan``): per pair, the flat index in ``x`` of both sources
    (at o + t), and ``pairs[kc, 3 k .. 3 k + 2]`` (``pair_planes``: tile kc) hold pair k's
    coefficient words for each destination. The two int32 sums per destination stay in
    registers over the pairs (an LLVM loop)."""
    def codegen(context, builder, sig, args):
        acc_t, x_t, pp_t, plan_t = sig.args[:4]
        a, xv, pp, pl, d0v, d1v, d2v, ov, kcv, tv, firstv = args
        i64 = ir.IntType(64)
        if not _HOST_VNNI:           # (compiled but never run: the model uses it only where available)
            trap = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), []), "llvm.trap")
            builder.call(trap, [])
            return context.get_dummy_value()
        dot = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_V32, [_V32, _V32, _V32]),
                                             "llvm.x86.avx512.vpdpwssd.512")
        npr = cgutils.unpack_tuple(builder, context.make_array(plan_t)(context, builder, pl).shape, 2)[0]
        entry = builder.block
        loop = builder.append_basic_block("pairs")
        done = builder.append_basic_block("pairs_done")
        builder.branch(loop)
        builder.position_at_end(loop)
        k = builder.phi(i64)
        k.add_incoming(ir.Constant(i64, 0), entry)
        sums = []
        for _ in range(6):
            ph = builder.phi(_V32)
            ph.add_incoming(_splat(0), entry)
            sums.append(ph)

        ot = builder.add(ov, tv)
        ys = []
        for c in (0, 1):
            off = builder.load(_ptr(context, builder, plan_t, pl, [k, ir.Constant(i64, c)]))
            y = _load(builder, _ptr(context, builder, x_t, xv, [builder.add(ot, off)]))
            ys.append(builder.bitcast(y, _V8))
        lo_pair = builder.and_(builder.bitcast(builder.shuffle_vector(ys[0], ys[1], _LO_BYTES), _V32), _splat(0x00FF00FF))
        hi_pair = builder.bitcast(builder.shuffle_vector(ys[0], ys[1], _HI_BYTES), _V32)
        new = []
        for j in range(3):
            row = builder.add(builder.mul(k, ir.Constant(i64, 3)), ir.Constant(i64, j))
            c = _load(builder, _ptr(context, builder, pp_t, pp, [kcv, row, ir.Constant(i64, 0)]))
            new.append(builder.call(dot, [sums[2 * j], c, lo_pair]))
            new.append(builder.call(dot, [sums[2 * j + 1], c, hi_pair]))
        k1 = builder.add(k, ir.Constant(i64, 1))
        here = builder.block
        k.add_incoming(k1, here)
        for ph, v in zip(sums, new):
            ph.add_incoming(v, here)
        builder.cbranch(builder.icmp_signed("<", k1, npr), loop, done)
        builder.position_at_end(done)
        f64 = acc_t.dtype == types.float64
        wt = ir.VectorType(ir.DoubleType() if f64 else i64, LANES)
        for j, d in enumerate((d0v, d1v, d2v)):
            lo, hi = new[2 * j], new[2 * j + 1]
            if f64:
                v = builder.fadd(builder.sitofp(lo, wt), builder.fmul(builder.sitofp(hi, wt), ir.Constant(wt, [256.0] * LANES)))
            else:
                v = builder.add(builder.sext(lo, wt), builder.shl(builder.sext(hi, wt), ir.Constant(wt, [8] * LANES)))
            dst = builder.bitcast(_ptr(context, builder, acc_t, a, [d, tv]), wt.as_pointer())
            old = builder.load(dst, align=8)
            keep = builder.select(firstv, ir.Constant(wt, [0.0 if f64 else 0] * LANES), old)
            builder.store(builder.fadd(keep, v) if f64 else builder.add(keep, v), dst, align=8)
        return context.get_dummy_value()
    return types.none(acc, x, pairs, plan, d0, d1, d2, o, kc, t, first), codegen
