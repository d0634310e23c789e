"""Numba building blocks for bit-exact fixed-point arithmetic on int64 raw words.

The emulator's kernels call these in their inner loops. Modes are integer codes from
``fixedpoint.modes``; callers freeze them in as compile-time constants by closing over them (see
``array_kernels``), so each (rounding, overflow) pair compiles once and the mode branches fold away.

Conventions: a word of format (W bits, F frac bits) has raw range ``[lo, hi]`` (``lo < 0`` means
signed). Re-scaling a raw word from F_src to F_dst fractional bits drops ``d = F_src - F_dst`` bits
(``d > 0``: rounding right shift; ``d <= 0``: exact left shift). Every function returns the result
and an event code (0 none, 1 saturated, 2 wrapped) so callers count overflow, never hide it.
"""
from __future__ import annotations

import math
from functools import cache
from typing import NamedTuple
from collections.abc import Callable

import numpy as np
from numba import njit, prange

from fixedpoint.modes import (
    EV_NONE, EV_SATURATED, EV_WRAPPED, FLOOR, HALF_AWAY, HALF_DOWN, HALF_UP,
    HALF_ZERO, SATURATE, SATURATE_SYM, TOWARD_ZERO, WRAP,
)

__all__ = ["array_kernels", "ArrayKernels", "cast_word", "dither_offset", "ef_remainder", "fit_word", "float_word",
           "quantize_scaled", "round_shift", "scaled_word", "shift_left_fit", "wrap_word"]

_MIN64 = np.int64(-(1 << 63))


@njit(cache=True)
def _round_inc(q, r, half, neg, rmode):
    """Rounding increment (0 or 1) given floor quotient q, remainder r in [0, 2*half), sign."""
    if rmode == FLOOR:
        return 0
    if rmode == TOWARD_ZERO:
        return 1 if (r != 0 and neg) else 0
    if rmode == HALF_UP:
        return 1 if r >= half else 0
    if rmode == HALF_DOWN:
        return 1 if r > half else 0
    if rmode == HALF_ZERO:
        return 1 if (r > half or (r == half and neg)) else 0
    if rmode == HALF_AWAY:
        return 1 if (r > half or (r == half and not neg)) else 0
    # HALF_EVEN (the last mode)
    return 1 if (r > half or (r == half and (q & 1) == 1)) else 0


@njit(cache=True)
def round_shift(raw, d, rmode):
    """Divide int64 ``raw`` by 2**d (d >= 1) and round with mode ``rmode``; exact for every d.

    For d <= 62 the remainder is taken directly; for larger d the dropped bits are folded into two
    guard bits (half bit and sticky bit), so any shift amount rounds exactly.
    """
    if d <= 62:
        q = raw >> d
        return q + _round_inc(q, raw & ((np.int64(1) << d) - 1), np.int64(1) << (d - 1), raw < 0, rmode)
    k = d - 2                                   # bits below the two guard bits (k >= 61)
    if k <= 62:
        t = (raw >> k) | (1 if (raw & ((np.int64(1) << k) - 1)) != 0 else 0)
    else:
        if raw >= 0:
            sticky = 1 if raw != 0 else 0
        else:
            sticky = 0 if (k == 63 and raw == _MIN64) else 1
        t = (raw >> 63) | sticky
    q = t >> 2
    return q + _round_inc(q, t & 3, 2, raw < 0, rmode)


@njit(cache=True)
def wrap_word(v, wbits, signed):
    """Keep the low ``wbits`` bits of ``v`` (two's complement; sign-extended when signed)."""
    if wbits >= 64:
        return v
    m = v & ((np.int64(1) << wbits) - 1)
    if signed and m >= (np.int64(1) << (wbits - 1)):
        m -= np.int64(1) << wbits
    return m


@njit(cache=True)
def fit_word(v, lo, hi, wbits, omode):
    """Fit int64 ``v`` into the raw range [lo, hi] of a ``wbits``-bit word; returns (word, event)."""
    signed = lo < 0
    if omode == SATURATE_SYM and signed:
        lo = -hi
    if omode == WRAP:
        if v > hi or v < lo:
            return wrap_word(v, wbits, signed), EV_WRAPPED
        return v, EV_NONE
    c = min(max(v, lo), hi)                     # branch-free clamp
    return c, EV_SATURATED if c != v else EV_NONE


@njit(cache=True)
def _sr(x, s):
    """Arithmetic right shift that stays exact floor(x / 2**s) for any s >= 0."""
    return x >> (s if s < 63 else 63)


@njit(cache=True)
def shift_left_fit(raw, s, lo, hi, wbits, omode):
    """Exact ``raw * 2**s`` (s >= 0) fitted into [lo, hi]; returns (word, event)."""
    signed = lo < 0
    if omode == SATURATE_SYM and signed:
        lo = -hi
    if s == 0:
        return fit_word(raw, lo, hi, wbits, omode)
    above = raw > _sr(hi, s)
    fl = _sr(lo, s)
    if s <= 62:
        lo_divisible = (lo & ((np.int64(1) << s) - 1)) == 0
    else:
        lo_divisible = lo == 0 or (s == 63 and lo == _MIN64)
    below = raw < fl or (raw == fl and not lo_divisible)
    if not (above or below):
        return raw << s, EV_NONE
    if omode == WRAP:
        if s >= 64:
            return np.int64(0), EV_WRAPPED
        u = np.uint64(raw) << np.uint64(s)
        return wrap_word(np.int64(u), wbits, signed), EV_WRAPPED
    return (hi if above else lo), EV_SATURATED


@njit(cache=True)
def cast_word(raw, d, lo, hi, wbits, rmode, omode):
    """Re-scale a raw word by dropping ``d`` fractional bits (any sign) with rounding, then fit.

    Returns (word, event). This is the one place rounding and overflow happen (docs/fixedpoint.md).
    """
    if d > 0:
        return fit_word(round_shift(raw, d, rmode), lo, hi, wbits, omode)
    return shift_left_fit(raw, -d, lo, hi, wbits, omode)


_TWO52 = 4503599627370496.0                # 2**52: below it a float64 has a binary point inside its mantissa
_TINY = 2.2250738585072014e-308             # smallest normal float64


@njit(cache=True, inline="always")
def scaled_word(y, lo, hi, wbits, rmode, omode):
    """(word, event) of the real value ``y`` in raw units (already scaled by 2**frac; |y| < 2**52,
    which the caller checks), rounded with ``rmode`` and fitted with ``omode``. Exact: the
    fraction f = |y| - floor(|y|) is exact below 2**52 and becomes two guard bits (half and
    sticky) under the integer part, which ``cast_word`` rounds away like any dropped bits."""
    a = abs(y)
    fl = np.int64(a)                             # truncation: floor for a >= 0
    f = a - fl
    if f == 0.0:
        q, code = (fl if y >= 0 else -fl), 0
    elif y > 0:
        q, code = fl, 2 * (f >= 0.5) + (f != 0.5)
    else:                                        # -(fl + f) = (-fl - 1) + (1 - f)
        q, code = -fl - 1, 2 * (f <= 0.5) + (f != 0.5)
    return cast_word(np.int64(q) * 4 + code, 2, lo, hi, wbits, rmode, omode)


@njit(cache=True)
def float_word(v, frac, lo, hi, wbits, rmode, omode):
    """The raw word of finite float64 ``v`` in a format of ``frac`` fractional bits and raw range
    [lo, hi] (``wbits`` wide), rounded with ``rmode`` and fitted with ``omode``: (word, event).
    Exact: ``scaled_word`` of v 2**frac where that product is exact and below 2**52, else the
    53-bit mantissa of v and its power of two."""
    y = math.ldexp(v, frac)
    a = abs(y)
    if a < _TWO52 and (a >= _TINY or v == 0.0):
        return scaled_word(y, lo, hi, wbits, rmode, omode)
    mf, e = math.frexp(v)
    return cast_word(np.int64(math.ldexp(mf, 53)), -(e - 53 + frac), lo, hi, wbits, rmode, omode)


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True)
def dither_offset(seed, step, index, d):
    """The dither added before a cast that drops ``d`` bits: uniform in [-2^(d-1), 2^(d-1)) raw
    LSBs of its input, a pure function of (``seed``, ``step``, ``index``): z = step * 0x9E3779B97F4A7C15
    + (seed << 32) + index (mod 2^64), then the splitmix64 finaliser (Steele, Lea and Flood, "Fast
    splittable pseudorandom number generators", OOPSLA 2014), its top d bits, centred. 0 when the
    cast drops no bits. A counter-based stream: every level draws the same offset for a cell's cast
    whatever order it updates the cells in (``index`` = 2 (layer n + cell) + 0 or 1 for the velocity
    or the w -> u cast)."""
    if d <= 0:
        return np.int64(0)
    z = np.uint64(step) * _GOLDEN + (np.uint64(seed) << np.uint64(32)) + np.uint64(index)
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return np.int64(z >> np.uint64(64 - d)) - (np.int64(1) << np.int64(d - 1))


@njit(cache=True)
def ef_remainder(raw, word, d, event):
    """What a cast of ``raw`` to ``word`` (dropping ``d`` bits) left behind, in LSBs of ``raw``:
    raw - word * 2^d, the error-feedback remainder carried into the next step's cast. 0 when the
    cast dropped no bits or saturated / wrapped (a remainder of an overflow would wind up).
    Exact for int64 and for float64 words within 2^53."""
    if d <= 0 or event != EV_NONE:
        return raw - raw
    return raw - word * (np.int64(1) << d)


@njit(cache=True)
def quantize_scaled(vals, scale, frac, lo, hi, wbits, rmode, out):
    """out[i] = the raw word of vals[i] / scale in a format of ``frac`` fractional bits and raw
    range [lo, hi] (``wbits`` wide): rounded with ``rmode``, saturated (+-inf to the range ends).

    Exact for every finite float64 (``float_word``, as ``fixedpoint.quantize``). Returns the index
    of the first NaN (its word unset), or -1.
    """
    for i in range(vals.size):
        x = vals[i] / scale
        if x != x:
            return i
        if x == np.inf:
            out[i] = hi
        elif x == -np.inf:
            out[i] = lo
        else:
            out[i], _ = float_word(x, frac, lo, hi, wbits, rmode, SATURATE)
    return -1


class ArrayKernels(NamedTuple):
    """Array kernels compiled for one (rounding, overflow) pair; see ``array_kernels``."""

    cast: Callable
    quantize: Callable
    mac_cast: Callable


PARALLEL_MIN = 1 << 18    # elements from which ``array_kernels`` callers take the parallel variant


@cache
def array_kernels(rmode: int, omode: int, parallel: bool = True) -> ArrayKernels:
    """Element-wise array kernels with the two modes frozen in as compile-time constants.

    Each kernel is a closure over ``rmode``/``omode`` (numba treats them as constants, so the mode
    branches fold away) compiled with ``cache=True`` and ``parallel`` (``prange`` over elements;
    counts are reductions). The serial variant is for arrays under ``PARALLEL_MIN`` elements: a
    parallel region wakes the waiting threads first, 60-140 us on this project's 2-vCPU host once
    they sleep. Quantizing with sleeping threads, serial against parallel: 9 words 10 against
    144 us, 65 536 words 69 against 132 us, 262 144 words 216 against 231 us, 2**20 749 against
    608 us. Signatures, all returning (words, n_saturated, n_wrapped):

    - ``cast(raw, d, lo, hi, wbits)``: drop ``d`` fractional bits of each word, then fit;
    - ``quantize(x, frac, lo, hi, wbits, neg_inf, scaled)``: float64 values, exactly
      (``float_word``); +inf gives ``hi``, -inf ``neg_inf`` (both counted saturated), NaN gives 0
      and is counted (a fourth return value) for the caller to refuse; ``scaled``: the caller
      checked that every |x| 2**frac is below 2**52 with frac >= 0 (``scaled_word`` directly);
    - ``mac_cast(a, b, c, d, lo, hi, wbits)``: ``cast(a*b + c)``, exact multiply-accumulate then
      one rounding; inputs in any integer storage dtype, int64 arithmetic, output in ``a``'s dtype.

    ``parallel`` is read in each body: numba's on-disk cache keys a closure on its cell values but
    not on decorator flags, so the two variants must differ in a cell.
    """
    rmode = int(rmode)
    omode = int(omode)
    parallel = bool(parallel)

    @njit(cache=True, parallel=parallel)
    def cast(raw, d, lo, hi, wbits):
        parallel  # noqa: B018  (a cell: see above)
        out = np.empty_like(raw)
        n_sat = 0
        n_wrap = 0
        for i in prange(raw.size):
            v, ev = cast_word(np.int64(raw[i]), d, lo, hi, wbits, rmode, omode)
            out[i] = v
            n_sat += np.int64(ev == EV_SATURATED)
            n_wrap += np.int64(ev == EV_WRAPPED)
        return out, n_sat, n_wrap

    @njit(cache=True, parallel=parallel)
    def quantize(x, frac, lo, hi, wbits, neg_inf, scaled):
        parallel  # noqa: B018  (a cell: see above)
        out = np.empty(x.size, np.int64)
        n_sat = 0
        n_wrap = 0
        n_nan = 0
        if scaled:                               # every x[i] 2**frac exact and below 2**52: one product each
            two = math.ldexp(1.0, frac)
            for i in prange(x.size):
                w, ev = scaled_word(x[i] * two, lo, hi, wbits, rmode, omode)
                out[i] = w
                n_sat += np.int64(ev == EV_SATURATED)
                n_wrap += np.int64(ev == EV_WRAPPED)
            return out, n_sat, n_wrap, n_nan
        for i in prange(x.size):
            v = x[i]
            if v != v:
                n_nan += 1
                out[i] = 0
            elif v == np.inf or v == -np.inf:
                out[i] = hi if v > 0 else neg_inf
                n_sat += 1
            else:
                w, ev = float_word(v, frac, lo, hi, wbits, rmode, omode)
                out[i] = w
                n_sat += np.int64(ev == EV_SATURATED)
                n_wrap += np.int64(ev == EV_WRAPPED)
        return out, n_sat, n_wrap, n_nan

    @njit(cache=True, parallel=parallel)
    def mac_cast(a, b, c, d, lo, hi, wbits):
        parallel  # noqa: B018  (a cell: see above)
        out = np.empty(a.size, dtype=a.dtype)
        n_sat = 0
        n_wrap = 0
        for i in prange(a.size):
            v, ev = cast_word(np.int64(a[i]) * np.int64(b[i]) + np.int64(c[i]), d, lo, hi, wbits, rmode, omode)
            out[i] = v
            n_sat += np.int64(ev == EV_SATURATED)
            n_wrap += np.int64(ev == EV_WRAPPED)
        return out, n_sat, n_wrap

    return ArrayKernels(cast, quantize, mac_cast)
