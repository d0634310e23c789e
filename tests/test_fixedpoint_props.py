"""Property-based tests of ``fixedpoint`` against the big-integer reference (every mode)."""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import fixedpoint as fp
from tests.fixedref import ref_cast, ref_fit, ref_quantize

MODES_R = list(fp.ROUNDING)
MODES_O = list(fp.OVERFLOW)


@st.composite
def formats(draw, max_bits: int = 64, max_frac: int = 80):
    signed = draw(st.booleans())
    w = draw(st.integers(1, max_bits if signed else min(max_bits, 63)))
    f = draw(st.integers(-8, max_frac))
    return fp.Format(w, f, signed)


@st.composite
def raws(draw, fmt: fp.Format, n: int = 12):
    edge = [fmt.min_raw, fmt.max_raw, 0, min(1, fmt.max_raw), max(-1, fmt.min_raw),
            fmt.min_raw + 1 if fmt.min_raw + 1 <= fmt.max_raw else fmt.min_raw]
    vals = draw(st.lists(st.one_of(st.sampled_from(edge), st.integers(fmt.min_raw, fmt.max_raw)),
                         min_size=1, max_size=n))
    return vals


@settings(max_examples=300, deadline=None)
@given(data=st.data(), rounding=st.sampled_from(MODES_R), overflow=st.sampled_from(MODES_O))
def test_cast_matches_bigint_reference(data, rounding, overflow):
    src = data.draw(formats())
    dst = data.draw(formats())
    vals = data.draw(raws(src))
    # also place exact ties: raw values whose dropped bits are exactly one half
    d = src.frac_bits - dst.frac_bits
    if 1 <= d <= 62:
        tie = (1 << (d - 1))
        for base in (0, 3, -5):
            v = (base << d) + tie
            if src.min_raw <= v <= src.max_raw:
                vals.append(v)
    stats = fp.OverflowStats()
    got = fp.cast(np.array(vals, dtype=np.int64), src, dst, rounding, overflow, stats=stats)
    exp = [ref_cast(v, src.frac_bits, dst.word_bits, dst.frac_bits, dst.signed, rounding, overflow) for v in vals]
    assert got.tolist() == [e[0] for e in exp], (src, dst, rounding, overflow)
    assert stats.saturated == sum(e[1] == "sat" for e in exp)
    assert stats.wrapped == sum(e[1] == "wrap" for e in exp)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=300, deadline=None)
@given(fmt=formats(), xs=st.lists(finite, min_size=1, max_size=10),
       rounding=st.sampled_from(MODES_R), overflow=st.sampled_from(MODES_O))
def test_quantize_matches_bigint_reference(fmt, xs, rounding, overflow):
    # ties in the chosen format: odd multiples of half an LSB
    xs = xs + [np.ldexp(2 * k + 1, -fmt.frac_bits - 1) for k in (-3, 0, 2)]
    stats = fp.OverflowStats()
    got = fp.quantize(np.array(xs), fmt, rounding, overflow, stats=stats)
    exp = [ref_quantize(x, fmt.word_bits, fmt.frac_bits, fmt.signed, rounding, overflow) for x in xs]
    assert got.tolist() == [e[0] for e in exp]
    assert stats.events == sum(bool(e[1]) for e in exp)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_mul_add_exact(data):
    fa = data.draw(formats(max_bits=24, max_frac=24))
    fb = data.draw(formats(max_bits=24, max_frac=24))
    a = data.draw(raws(fa, 6))
    b = data.draw(raws(fb, 6))
    n = min(len(a), len(b))
    a, b = np.array(a[:n]), np.array(b[:n])
    p, pf = fp.mul(a, fa, b, fb)
    assert pf.frac_bits == fa.frac_bits + fb.frac_bits
    for i in range(n):
        assert int(p[i]) == int(a[i]) * int(b[i])
        assert pf.min_raw <= int(p[i]) <= pf.max_raw
    s, sf = fp.add(a, fa, b, fb)
    two = Fraction(2)
    for i in range(n):
        exact = int(a[i]) * two ** -fa.frac_bits + int(b[i]) * two ** -fb.frac_bits
        assert int(s[i]) * two ** -sf.frac_bits == exact
        assert sf.min_raw <= int(s[i]) <= sf.max_raw


def test_format_contract():
    f = fp.Format.parse("s16.12")
    assert (f.word_bits, f.frac_bits, f.signed, f.int_bits) == (16, 12, True, 4)
    assert f.lsb == 2.0 ** -12 and f.min_raw == -32768 and f.max_raw == 32767
    assert f.min_value == -8.0 and f.max_value == 8.0 - 2.0 ** -12
    u = fp.Format.parse("u8.8")
    assert (u.min_raw, u.max_raw, u.max_value) == (0, 255, 255 / 256)
    assert str(u) == "u8.8" and fp.Format.parse(str(f)) == f
    assert fp.Format(64, 0).min_raw == -(1 << 63)


@pytest.mark.parametrize("args,field", [((0, 0), "word_bits"), ((65, 0), "word_bits"), ((64, 0, False), "word_bits"),
                                        ((8, 2000), "frac_bits"), ((8.0, 2), "word_bits"), ((8, 2, 1), "signed")])
def test_format_invalid_names_field(args, field):
    with pytest.raises(ValueError, match=field):
        fp.Format(*args)


@pytest.mark.parametrize("text", ["16.12", "s16", "x8.8", "s8.a", ""])
def test_format_parse_invalid(text):
    with pytest.raises(ValueError, match="format"):
        fp.Format.parse(text)


def test_unknown_modes_list_valid_ones():
    with pytest.raises(ValueError, match="half_even"):
        fp.quantize([1.0], "s8.4", rounding="nearest")
    with pytest.raises(ValueError, match="saturate_sym"):
        fp.cast([1], "s8.4", "s8.2", overflow="clip")


def test_nan_refused_inf_saturates():
    with pytest.raises(ValueError, match="NaN"):
        fp.quantize([0.0, float("nan")], "s8.4")
    s = fp.OverflowStats()
    assert fp.quantize([np.inf, -np.inf], "s8.4", stats=s).tolist() == [127, -128]
    assert s.saturated == 2
    assert fp.quantize([-np.inf], "s8.4", overflow="saturate_sym").tolist() == [-127]
    with pytest.raises(ValueError, match="wrap"):
        fp.quantize([np.inf], "s8.4", overflow="wrap")


def test_cast_refuses_out_of_range_raw():
    with pytest.raises(ValueError, match="outside s8.4"):
        fp.cast([200], "s8.4", "s8.2")


def test_product_too_wide_refused():
    with pytest.raises(ValueError, match="bits"):
        fp.mul([1], "s40.20", [1], "s40.20")


def test_reference_self_check():
    # the reference itself on hand-checked cases (so the oracle cannot drift silently)
    assert ref_fit(128, 8, True, "wrap") == (-128, "wrap")
    assert ref_fit(-128, 8, True, "saturate_sym") == (-127, "sat")
    assert ref_cast(3, 1, 8, 0, True, "half_even", "saturate") == (2, "")   # 1.5 -> 2
    assert ref_cast(5, 1, 8, 0, True, "half_even", "saturate") == (2, "")   # 2.5 -> 2
    assert ref_cast(-3, 1, 8, 0, True, "half_zero", "saturate") == (-1, "")  # -1.5 -> -1
    assert ref_cast(-3, 1, 8, 0, True, "half_down", "saturate") == (-2, "")
    assert ref_cast(-3, 1, 8, 0, True, "toward_zero", "saturate") == (-1, "")


def _hard_values(f: int) -> np.ndarray:
    """Values whose quantization at f fractional bits is easy to get wrong: ties, one ulp either
    side of a tie, values in (-1, 0) LSB whose integer part is -1 (where y - floor(y) rounds),
    signed zeros, subnormals, and values at the 2**52 LSB limit of the one-product path."""
    k = np.random.default_rng(52 + f).integers(-(1 << 20), 1 << 20, 400).astype(np.float64)
    ties = (k + 0.5) * 2.0 ** -f
    near = np.concatenate([np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf)])
    frac = np.array([-0.5 + 2.0 ** -54, -0.5 - 2.0 ** -53, -2.0 ** -60, -1.0 + 2.0 ** -53, 0.25, -0.25, 0.75, -0.75])
    edge = np.array([0.0, -0.0, 5e-324, -5e-324, 2.0 ** 52 - 1.5, -(2.0 ** 52) + 0.5, 2.0 ** 51 + 0.5])
    return np.concatenate([ties, near, frac * 2.0 ** -f, edge * 2.0 ** -f])


@pytest.mark.parametrize("rounding", MODES_R)
@pytest.mark.parametrize("overflow", MODES_O)
@pytest.mark.parametrize("fmt", [(16, 12), (32, 20), (62, 40), (64, 10)])
def test_quantize_one_product_path_is_exact_on_hard_values(fmt, rounding, overflow):
    """``quantize`` takes one product per value when every |x| 2**frac is below 2**52 and a
    mantissa split otherwise: both agree with exact rational rounding (``ref_quantize``) on values
    chosen to break a float shortcut."""
    w, f = fmt
    x = _hard_values(f)
    ref = [ref_quantize(float(v), w, f, True, rounding, overflow)[0] for v in x]
    fast = fp.quantize(x, fp.Format(w, f), rounding, overflow)                      # every |x| 2**f < 2**52
    slow = fp.quantize(np.append(x, 2.0 ** (60 - f)), fp.Format(w, f), rounding, overflow)[:-1]   # mantissa split
    assert np.abs(x).max() * 2.0 ** f < 2.0 ** 52
    assert fast.tolist() == ref
    assert slow.tolist() == ref


@pytest.mark.parametrize("rounding", MODES_R)
@pytest.mark.parametrize("overflow", MODES_O)
def test_the_serial_and_parallel_array_kernels_give_the_same_words_and_counts(rounding, overflow):
    """``ops`` runs arrays under ``PARALLEL_MIN`` elements on the serial variant of the array
    kernels (no thread wake-up) and larger ones on the parallel variant: both are the same
    closure, so they must agree word for word, with the same event counts, on each path
    (one product per value, mantissa split, infinities and NaN)."""
    from fixedpoint.kernels import array_kernels
    rc, oc = fp.rounding_code(rounding), fp.overflow_code(overflow)
    ser, par = array_kernels(rc, oc, False), array_kernels(rc, oc, True)
    rng = np.random.default_rng(7)
    fmt = fp.Format(12, 6)
    x = np.concatenate([rng.uniform(-40, 40, 5000), _hard_values(6), [np.inf, -np.inf, np.nan]])
    for scaled in (True, False):
        xs = x[np.isfinite(x)] if scaled else x
        args = (xs, fmt.frac_bits, fmt.min_raw, fmt.max_raw, fmt.word_bits, fmt.min_raw, scaled)
        a, b = ser.quantize(*args), par.quantize(*args)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:] and a[1] + a[2] > 0                 # some saturated or wrapped: counts exercised
    raw = rng.integers(-(1 << 20), 1 << 20, 5000)
    a, b = ser.cast(raw, 9, fmt.min_raw, fmt.max_raw, fmt.word_bits), par.cast(raw, 9, fmt.min_raw, fmt.max_raw,
                                                                              fmt.word_bits)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1:] == b[1:]
