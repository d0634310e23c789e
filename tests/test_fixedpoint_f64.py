"""The float64 word kernels (fixedpoint.kernels_f64) against the int64 ones (fixedpoint.kernels).

Oracle: ``cast_word`` / ``round_shift`` on int64 words, themselves tested against the big-integer
reference (tests/fixedref.py, test_fixedpoint_props.py). The claim under test: while every raw
word, shifted word and destination bound stays below 2**52 in magnitude, ``cast_f64`` returns the
same word (as an exactly integral float64) and the same event code, and ``round_scaled`` the same
rounded quotient, for all 7 rounding x 3 overflow modes, signed and unsigned destinations of 2..52
bits and drops d of -8..40 (left shifts that overflow, saturate or wrap included). Tolerance: none,
bit for bit.

The modes are compile-time constants of small njit wrappers (closures, one per mode pair), as the
models call these kernels.
"""
from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numba import njit

from fixedpoint.kernels import cast_word, round_shift
from fixedpoint.kernels_f64 import EXACT_F64, cast_f64, cast_sum_any, pow2, round_scaled
from fixedpoint.modes import OVERFLOW, ROUNDING

LIM = 2 ** 52                       # every magnitude stays strictly below this
MODE_PAIRS = [(r, o) for r in range(len(ROUNDING)) for o in range(len(OVERFLOW))]
D_RANGE = (-8, 40)


@cache
def _twins(rmode: int, omode: int):
    """Both kernels over arrays of (raw, d, lo, hi, wbits), modes frozen in: int64 and float64 results."""

    @njit(cache=True)
    def run(raw, d, lo, hi, wbits):
        n = raw.size
        wi = np.empty(n, np.int64)
        ei = np.empty(n, np.int64)
        wf = np.empty(n, np.float64)
        ef = np.empty(n, np.int64)
        qi = np.zeros(n, np.int64)
        qf = np.zeros(n, np.float64)
        for k in range(n):
            v, e = cast_word(raw[k], d[k], lo[k], hi[k], wbits[k], rmode, omode)
            wi[k] = v
            ei[k] = e
            rf = np.float64(raw[k])
            v2, e2 = cast_f64(rf, d[k], np.float64(lo[k]), np.float64(hi[k]), wbits[k], rmode, omode)
            wf[k] = v2
            ef[k] = e2
            if d[k] >= 1:
                qi[k] = round_shift(raw[k], d[k], rmode)
                qf[k] = round_scaled(rf * 2.0 ** -d[k], raw[k] < 0, rmode)
        return wi, ei, wf, ef, qi, qf

    return run


def _bounds(wbits: np.ndarray, signed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw range [lo, hi] of wbits-bit destination words."""
    one = np.int64(1)
    lo = np.where(signed, -(one << (wbits - 1)), 0)
    hi = np.where(signed, (one << (wbits - 1)) - 1, (one << wbits) - 1)
    return lo, hi


def _check(rmode, omode, raw, d, wbits, signed):
    """Run both kernels on the cases and assert equal words, events and rounded quotients."""
    raw, d, wbits, signed = (np.ascontiguousarray(a) for a in np.broadcast_arrays(raw, d, wbits, signed))
    raw, d, wbits = raw.astype(np.int64), d.astype(np.int64), wbits.astype(np.int64)
    lo, hi = _bounds(wbits, signed)
    s = np.maximum(-d, 0)
    assert (np.abs(raw) < LIM >> s).all() and (wbits <= 52).all()     # the cases are inside the claim
    wi, ei, wf, ef, qi, qf = _twins(rmode, omode)(raw, d, lo, hi, wbits)
    bad = np.flatnonzero((wf != wi) | (ei != ef) | (qf != qi))           # wi < 2**52: exact as float64
    if bad.size:
        k = bad[0]
        pytest.fail(f"{ROUNDING[rmode]}/{OVERFLOW[omode]}: raw={raw[k]} d={d[k]} wbits={wbits[k]} signed={signed[k]}: "
                    f"int64 ({wi[k]}, ev {ei[k]}, q {qi[k]}) != float64 ({wf[k]!r}, ev {ef[k]}, q {qf[k]!r}); "
                    f"{bad.size} of {raw.size} cases differ")
    return ei


@cache
def _sweep() -> tuple[np.ndarray, ...]:
    """Every (wbits 2..52, signed, d -8..40) with edge words, exact ties and random words: flat arrays."""
    rng = np.random.default_rng(20240612)
    wb, sg, d = (a.ravel() for a in np.meshgrid(np.arange(2, 53), [False, True], np.arange(D_RANGE[0], D_RANGE[1] + 1),
                                                indexing="ij"))
    lo, hi = _bounds(wb, sg)
    s = np.maximum(-d, 0)
    top = (LIM - 1) >> s                                  # largest magnitude with |raw << s| < 2**52
    cols = [np.zeros_like(d), np.ones_like(d), -np.ones_like(d), top, -top, top - 1, 1 - top]
    for b in (lo, hi):                                    # the destination's edges, in source units
        for off in (-1, 0, 1):                            # (lo >> s) - 1 and (hi >> s) + 1 overflow a left shift
            cols.append((b >> s) + off)
            cols.append(b + off)
    pos = np.maximum(d, 1)
    for q in (-5, -2, -1, 0, 1, 2, 5):                    # exact ties (q << d) + 2**(d-1), both signs, q odd and even
        cols.append((q << pos) + (1 << (pos - 1)))
    for b in (lo, hi):                                    # ties at the destination's edges
        for off in (-1, 0, 1):
            cols.append(((b + off) << pos) + (1 << (pos - 1)))
    cols.append(((top >> pos) << pos) + (1 << (pos - 1)) - (1 << pos))   # the largest ties below 2**52
    cols.append(-(((top >> pos) << pos) + (1 << (pos - 1))))
    mag = rng.integers(0, 52, size=(8, d.size))          # random words, log-uniform magnitude up to 2**51
    rnd = rng.integers(0, 1 << 51, size=(8, d.size)) >> (51 - mag)
    cols.extend(np.where(rng.random(mag.shape) < 0.5, -rnd, rnd) >> s)
    raw = np.stack(cols, axis=1)
    n = raw.shape[1]
    raw, wb, sg, d = raw.ravel(), np.repeat(wb, n), np.repeat(sg, n), np.repeat(d, n)
    keep = np.abs(raw) < LIM >> np.maximum(-d, 0)                # inside the claim (edge columns may leave it)
    return raw[keep], d[keep], wb[keep], sg[keep]


@njit(cache=True)
def _pow2_all(ks):
    out = np.empty(ks.size)
    for i in range(ks.size):
        out[i] = pow2(ks[i])
    return out


def test_pow2_is_exact_over_every_shift_between_64_bit_words():
    """``pow2`` (the loop-free 2**k of the run-time format kernels) against math.ldexp, compiled
    with k as run-time values, and through Python."""
    import math
    ks = np.arange(-124, 125, dtype=np.int64)
    ref = np.array([math.ldexp(1.0, int(k)) for k in ks])
    assert np.array_equal(_pow2_all(ks), ref)
    assert all(pow2.py_func(int(k)) == r for k, r in zip(ks, ref))


def test_exact_bound_is_2_to_52():
    assert EXACT_F64 == LIM


@pytest.mark.parametrize("rmode, omode", MODE_PAIRS, ids=[f"{ROUNDING[r]}-{OVERFLOW[o]}" for r, o in MODE_PAIRS])
def test_sweep_equals_int64_kernels(rmode, omode):
    raw, d, wb, sg = _sweep()
    ev = _check(rmode, omode, raw, d, wb, sg)
    # the sweep reaches every event kind the mode has, in both directions of the shift
    want = {0, 2} if OVERFLOW[omode] == "wrap" else {0, 1}
    for side in (d > 0, d < 0):
        assert set(np.unique(ev[side]).tolist()) == want


@st.composite
def cases(draw):
    """One destination format and drop, and up to 16 words inside the claim (edges, ties, random)."""
    wbits = draw(st.integers(2, 52))
    signed = draw(st.booleans())
    d = draw(st.integers(*D_RANGE))
    s = max(-d, 0)
    top = (LIM - 1) >> s
    word = st.integers(-top, top)
    if d >= 1:
        q = st.integers(-(top >> d), (top >> d) - 1)
        word = st.one_of(word, q.map(lambda q: (q << d) + (1 << (d - 1))))   # exact ties
    lo, hi = _bounds(np.int64(wbits), np.bool_(signed))
    edge = [v for v in (int(lo) >> s, int(hi) >> s, (int(hi) >> s) + 1, (int(lo) >> s) - 1, top, -top, 0)
            if abs(v) <= top]
    raws = draw(st.lists(st.one_of(word, st.sampled_from(edge)), min_size=1, max_size=16))
    return np.array(raws, np.int64), d, wbits, signed


@settings(max_examples=400, deadline=None)
@given(case=cases(), rmode=st.sampled_from(range(len(ROUNDING))), omode=st.sampled_from(range(len(OVERFLOW))))
def test_random_words_equal_int64_kernels(case, rmode, omode):
    raw, d, wbits, signed = case
    _check(rmode, omode, raw, d, wbits, signed)


@njit(cache=True)
def _sum_twins(p, kp, q, kq, d, lo, hi, wbits, rmode, omode):
    """``cast_sum_any`` on float64 words and ``cast_word`` of the int64 sum: (int64 word, event,
    float64 word as int64, event) per case. The modes are run-time values here (one compile for
    the 21 pairs; the same branches the models fold with constants)."""
    n = p.size
    out = np.empty((4, n), np.int64)
    for k in range(n):
        v, e = cast_word(p[k] * kp[k] + q[k] * kq[k], d[k], lo[k], hi[k], wbits[k], rmode, omode)
        v2, e2 = cast_sum_any(np.float64(p[k]), np.float64(kp[k]), np.float64(q[k]), np.float64(kq[k]), d[k],
                              np.float64(lo[k]), np.float64(hi[k]), wbits[k], rmode, omode)
        out[0, k], out[1, k], out[2, k], out[3, k] = v, e, np.int64(v2), e2
        if v2 != np.float64(np.int64(v2)):
            out[2, k] = -(2 ** 62)                      # not integral: never equal to an int64 word
    return out


@pytest.mark.parametrize("rmode, omode", MODE_PAIRS, ids=[f"{ROUNDING[r]}-{OVERFLOW[o]}" for r, o in MODE_PAIRS])
def test_cast_of_an_aligned_sum_equals_the_int64_cast(rmode, omode):
    """The stencil step's folded cast of b0 * 2**sh_u + (sc * w) * 2**sh_w: alignments 2**0..2**20,
    drops -4..40, destinations of 2..52 bits, addends log-uniform, exact ties and the destination's
    edges, every sum and product below 2**52 (the claim's bound)."""
    rng = np.random.default_rng(7 + 31 * rmode + omode)
    n = 6000
    a, b = rng.integers(0, 21, n), rng.integers(0, 21, n)
    d = rng.integers(-4, 41, n)
    wbits = rng.integers(2, 53, n)
    signed = rng.random(n) < 0.8
    top = (LIM >> 2) >> np.maximum(a, b)                 # each product and the sum below 2**52
    top = np.maximum(top >> np.maximum(-d, 0), 1)        # and the left-shifted sum (d < 0)
    mag = rng.random((2, n)) * np.log2(top)
    p = np.where(rng.random(n) < 0.5, -1, 1) * np.floor(2.0 ** mag[0]).astype(np.int64)
    q = np.where(rng.random(n) < 0.5, -1, 1) * np.floor(2.0 ** mag[1]).astype(np.int64)
    # exact ties: q = 0 and p * 2**a an odd multiple of 2**(d-1)
    tie = (rng.random(n) < 0.2) & (d >= 1) & (a < d)
    p = np.where(tie, (2 * (p >> np.maximum(d, 1)) + 1) << np.maximum(d - 1 - a, 0), p)
    q = np.where(tie, 0, q)
    lo, hi = _bounds(wbits, signed)
    kp, kq = np.int64(1) << a, np.int64(1) << b
    s = p * kp + q * kq
    keep = (np.abs(s) < LIM >> np.maximum(-d, 0)) & (np.abs(p * kp) < LIM) & (np.abs(q * kq) < LIM)
    args = [np.ascontiguousarray(v[keep]).astype(np.int64) for v in (p, kp, q, kq, d, lo, hi, wbits)]
    out = _sum_twins(*args, rmode, omode)
    bad = np.flatnonzero((out[0] != out[2]) | (out[1] != out[3]))
    assert not bad.size, (f"{ROUNDING[rmode]}/{OVERFLOW[omode]}: {bad.size} of {out.shape[1]} differ, first "
                          f"p={args[0][bad[0]]} kp={args[1][bad[0]]} q={args[2][bad[0]]} kq={args[3][bad[0]]} "
                          f"d={args[4][bad[0]]} wbits={args[7][bad[0]]}: int64 {out[0, bad[0]]} ev {out[1, bad[0]]}, "
                          f"float64 {out[2, bad[0]]} ev {out[3, bad[0]]}")
    assert keep.sum() > 0.9 * n
    assert (out[1] != 0).any() and (out[1] == 0).any()   # both fitted and overflowing words are reached
