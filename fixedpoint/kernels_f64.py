"""Float64 twins of ``fixedpoint.kernels``: the same word arithmetic on raw words held in float64.

A float64 holds every integer below 2**53 exactly, and scaling by a power of two is exact, so while
every raw word and intermediate sum stays below 2**52 in magnitude these functions return exactly
the words and events of ``cast_word`` / ``fit_word`` (tested against them for every mode). Callers
check the bound before choosing this path. The point is speed: AVX2 has
vector float64 floor/min/max/FMA but no 64-bit integer multiply, min/max or arithmetic shift, so
loops over float64 words vectorise where the int64 ones do not.

Conventions as in ``fixedpoint.kernels``: modes are integer codes frozen in by the caller, ``lo``
and ``hi`` are the raw range of the destination word (as floats), events are 0 none, 1 saturated,
2 wrapped.

The casts carry ``forceinline=True`` (LLVM's alwaysinline): in the large one-thread stencil kernel
LLVM otherwise declined to inline them, and a call per cell kept the update loop scalar (8-12x
slower than inlined; docs/performance.md). numba's own ``inline="always"`` on the overloads did
the same but cost 4-8x the compile time and printed numba IR warnings.
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import overload

from fixedpoint.kernels import cast_word, fit_word, round_shift
from fixedpoint.modes import (
    EV_NONE, EV_SATURATED, EV_WRAPPED, FLOOR, HALF_AWAY, HALF_DOWN, HALF_UP, HALF_ZERO,
    SATURATE_SYM, TOWARD_ZERO, WRAP,
)

__all__ = ["cast_any", "cast_f64", "cast_sum_any", "EXACT_F64", "fit_any", "fit_f64", "pow2", "rescale_any", "round_scaled"]

#: magnitude below which every raw word and intermediate sum must stay for exact float64 words
EXACT_F64 = float(2 ** 52)


_TWO_M62 = 2.0 ** -62


@njit(cache=True, inline="always")
def _pow2_half(k):
    """Exactly 2.0**k for an integer |k| <= 62: a shift and a conversion (times the constant
    2**-62 for k < 0; no division, whose zero check would be a branch the loop keeps)."""
    return np.float64(np.int64(1) << (k + 62)) * _TWO_M62 if k < 0 else np.float64(np.int64(1) << k)


@njit(cache=True, inline="always")
def pow2(k):
    """Exactly 2.0**k for an integer |k| <= 124 (any shift between words of up to 64 bits).

    ``2.0 ** k`` with a run-time integer k compiles to a multiply loop, which stays inside the
    caller's loops and stops them vectorising (15x slower on a rounding loop); these few
    instructions hoist out of the loop instead, and a constant k folds to a constant. The two
    halves are each exact and their product is a power of two, so exact too.
    """
    h = k >> 1
    return _pow2_half(h) * _pow2_half(k - h)


@njit(cache=True, forceinline=True)
def round_scaled(t, neg, rmode):
    """Round ``t = raw / 2**d`` (exact; raw < 2**52) to an integer by mode; ``neg``: raw < 0."""
    if rmode == FLOOR:
        return np.floor(t)
    if rmode == TOWARD_ZERO:
        return np.trunc(t)
    up = np.floor(t + 0.5)               # nearest, ties up (t + 0.5 is exact below 2**52)
    down = np.ceil(t - 0.5)              # nearest, ties down
    if rmode == HALF_UP:
        return up
    if rmode == HALF_DOWN:
        return down
    if rmode == HALF_ZERO:
        return up if neg else down
    if rmode == HALF_AWAY:
        return down if neg else up
    return np.rint(t)                    # HALF_EVEN: IEEE round-to-nearest-even


@njit(cache=True, forceinline=True)
def fit_f64(v, lo, hi, wbits, omode):
    """Fit float64 word ``v`` into [lo, hi] (``wbits``-bit word); returns (word, event)."""
    if omode == SATURATE_SYM and lo < 0:
        lo = -hi
    if omode == WRAP:
        if v > hi or v < lo:
            m = pow2(wbits)
            if lo < 0:
                half = pow2(wbits - 1)
                return v - m * np.floor((v + half) / m), EV_WRAPPED
            return v - m * np.floor(v / m), EV_WRAPPED
        return v, EV_NONE
    c = min(max(v, lo), hi)
    return c, EV_SATURATED if c != v else EV_NONE


@njit(cache=True, inline="always")
def _round_fit(t, neg, d, lo, hi, wbits, rmode, omode):
    """Fit ``t`` = a raw word times 2**-d (exact), rounded first when bits were dropped (d > 0;
    ``neg``: the word is negative). One fit on a select, not one per branch: with a run-time d
    the caller's loop stays vectorisable."""
    return fit_f64(round_scaled(t, neg, rmode) if d > 0 else t, lo, hi, wbits, omode)


@njit(cache=True, forceinline=True)
def cast_f64(raw, d, lo, hi, wbits, rmode, omode):
    """Drop ``d`` fractional bits of float64 word ``raw`` (any sign of d) with rounding, then fit."""
    return _round_fit(raw * pow2(-d), raw < 0, d, lo, hi, wbits, rmode, omode)



def cast_any(raw, d, lo, hi, wbits, rmode, omode):
    """``cast_word`` for integer words, ``cast_f64`` for float64 words; for numba code only.

    Lets one kernel body serve both word back ends: the implementation is chosen from the type
    of ``raw`` when the caller compiles (no runtime dispatch, nothing captured in a closure).
    """
    raise TypeError("cast_any is resolved by numba; call cast_word or cast_f64 from Python")


def fit_any(v, lo, hi, wbits, omode):
    """``fit_word`` for integer words, ``fit_f64`` for float64 words; for numba code only."""
    raise TypeError("fit_any is resolved by numba; call fit_word or fit_f64 from Python")


def cast_sum_any(p, kp, q, kq, d, lo, hi, wbits, rmode, omode):
    """``cast_any(p * kp + q * kq, d, ...)`` for powers of two ``kp``, ``kq`` (raw alignments of
    two addends); for numba code only. On float64 words the alignments and the drop fold into two
    constants, ``kp * 2**-d`` and ``kq * 2**-d``, so the sum comes out already scaled: one multiply
    fewer on each cell's dependency chain, and the same words (each product is a power-of-two
    scaling of an exact integer and their exact sum is representable, so it is what the fused
    multiply-add returns)."""
    raise TypeError("cast_sum_any is resolved by numba; call cast_word or cast_f64 from Python")


def rescale_any(raw, d, rmode):
    """``cast_any`` without the fit: drop ``d`` fractional bits (any sign) with rounding, for a
    caller that proved the result fits its word; for numba code only."""
    raise TypeError("rescale_any is resolved by numba")


@overload(cast_any, jit_options={"cache": True, "forceinline": True})
def _cast_any(raw, d, lo, hi, wbits, rmode, omode):
    if isinstance(raw, types.Float):
        return lambda raw, d, lo, hi, wbits, rmode, omode: cast_f64(raw, d, lo, hi, wbits, rmode, omode)
    return lambda raw, d, lo, hi, wbits, rmode, omode: cast_word(raw, d, lo, hi, wbits, rmode, omode)


@overload(fit_any, jit_options={"cache": True, "forceinline": True})
def _fit_any(v, lo, hi, wbits, omode):
    if isinstance(v, types.Float):
        return lambda v, lo, hi, wbits, omode: fit_f64(v, lo, hi, wbits, omode)
    return lambda v, lo, hi, wbits, omode: fit_word(v, lo, hi, wbits, omode)


@overload(cast_sum_any, jit_options={"cache": True, "forceinline": True})
def _cast_sum_any(p, kp, q, kq, d, lo, hi, wbits, rmode, omode):
    if isinstance(p, types.Float):
        def f64(p, kp, q, kq, d, lo, hi, wbits, rmode, omode):
            s = pow2(-d)
            t = p * (kp * s) + q * (kq * s)
            return _round_fit(t, t < 0, d, lo, hi, wbits, rmode, omode)
        return f64
    return lambda p, kp, q, kq, d, lo, hi, wbits, rmode, omode: cast_word(p * kp + q * kq, d, lo, hi, wbits, rmode,
                                                                          omode)


@overload(rescale_any, jit_options={"cache": True, "forceinline": True})
def _rescale_any(raw, d, rmode):
    if isinstance(raw, types.Float):
        def f64(raw, d, rmode):
            t = raw * pow2(-d)
            return round_scaled(t, raw < 0, rmode) if d > 0 else t
        return f64

    def i64(raw, d, rmode):
        return round_shift(raw, d, rmode) if d > 0 else raw << -d
    return i64
