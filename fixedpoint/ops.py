"""Array-level fixed-point operations on raw int64 words (the contract other packages use).

Products and sums are exact (the result format grows); rounding and overflow happen only in
``quantize`` and ``cast``. Every cast can report how many words saturated or wrapped through an
``OverflowStats`` passed as ``stats=``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fixedpoint.format import Format
from fixedpoint.kernels import PARALLEL_MIN, array_kernels
from fixedpoint.modes import overflow_code, rounding_code

__all__ = ["add", "add_format", "cast", "mul", "mul_format", "OverflowStats", "quantize", "to_float"]


@dataclass
class OverflowStats:
    """Counts of words that saturated or wrapped in the casts it was passed to."""

    saturated: int = 0
    wrapped: int = 0

    @property
    def events(self) -> int:
        """Total overflow events."""
        return self.saturated + self.wrapped


def _fmt(fmt: Format | str) -> Format:
    return fmt if isinstance(fmt, Format) else Format.parse(fmt)


def _as_raw(raw: np.ndarray | int, fmt: Format, what: str) -> np.ndarray:
    arr = np.asarray(raw)
    if arr.dtype.kind not in "iu":
        raise ValueError(f"{what}: raw words must be integers, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    if arr.size and (arr.min() < fmt.min_raw or arr.max() > fmt.max_raw):
        bad = int(np.flatnonzero((arr < fmt.min_raw) | (arr > fmt.max_raw))[0])
        raise ValueError(
            f"{what}: raw word {int(arr.flat[bad])} at flat index {bad} is outside {fmt} "
            f"[{fmt.min_raw}, {fmt.max_raw}]; cast it first or use a wider format"
        )
    return arr


def quantize(
    x: np.ndarray | float,
    fmt: Format | str,
    rounding: str = "half_even",
    overflow: str = "saturate",
    stats: OverflowStats | None = None,
) -> np.ndarray:
    """Quantize real values ``x`` to raw words of ``fmt`` (int64 array of x's shape).

    Exact for every finite float64: each value is split into an integer mantissa and a power of
    two, then rounded with ``rounding`` and fitted with ``overflow``. NaN is refused; +-inf
    saturates (and is refused under ``wrap``).
    """
    fmt = _fmt(fmt)
    rc, oc = rounding_code(rounding), overflow_code(overflow)
    xa = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(xa).reshape(-1)
    if oc == overflow_code("wrap") and np.isinf(flat).any():
        i = int(np.flatnonzero(np.isinf(flat))[0])
        raise ValueError(f"quantize to {fmt}: infinity at flat index {i} cannot wrap; use overflow='saturate'")
    neg_inf = -fmt.max_raw if (overflow == "saturate_sym" and fmt.signed) else fmt.min_raw
    big = float(np.abs(flat).max()) if flat.size else 0.0          # NaN if any is NaN: then not scaled
    scaled = fmt.frac_bits >= 0 and big * 2.0 ** fmt.frac_bits < 2.0 ** 52
    k = array_kernels(rc, oc, flat.size >= PARALLEL_MIN).quantize
    out, n_sat, n_wrap, n_nan = k(flat, fmt.frac_bits, fmt.min_raw, fmt.max_raw, fmt.word_bits, neg_inf, scaled)
    if n_nan:
        i = int(np.flatnonzero(np.isnan(flat))[0])
        raise ValueError(f"quantize to {fmt}: NaN at flat index {i}; NaN has no fixed-point value")
    if stats is not None:
        stats.saturated += int(n_sat)
        stats.wrapped += int(n_wrap)
    return out.reshape(xa.shape)


def to_float(raw: np.ndarray | int, fmt: Format | str) -> np.ndarray:
    """Real values of raw words: raw * 2**-frac_bits (float64; exact while |raw| < 2**53)."""
    fmt = _fmt(fmt)
    # a product by a power of two is exact while the result stays normal (always, for integers)
    return np.asarray(raw, dtype=np.int64).astype(np.float64) * (2.0 ** -fmt.frac_bits)


def cast(
    raw: np.ndarray | int,
    src: Format | str,
    dst: Format | str,
    rounding: str = "half_even",
    overflow: str = "saturate",
    stats: OverflowStats | None = None,
) -> np.ndarray:
    """Convert raw words of ``src`` to raw words of ``dst`` with explicit rounding and overflow."""
    src, dst = _fmt(src), _fmt(dst)
    rc, oc = rounding_code(rounding), overflow_code(overflow)
    arr = _as_raw(raw, src, f"cast {src} -> {dst}")
    out, n_sat, n_wrap = array_kernels(rc, oc, arr.size >= PARALLEL_MIN).cast(
        arr.ravel(), src.frac_bits - dst.frac_bits, dst.min_raw, dst.max_raw, dst.word_bits)
    if stats is not None:
        stats.saturated += int(n_sat)
        stats.wrapped += int(n_wrap)
    return out.reshape(arr.shape)


def mul_format(fa: Format, fb: Format) -> Format:
    """Format of an exact product: widths and fractional bits add; signed if either is."""
    signed = fa.signed or fb.signed
    word = fa.word_bits + fb.word_bits
    if word > (64 if signed else 63):
        raise ValueError(f"exact product of {fa} and {fb} needs {word} bits, more than an int64 word holds; "
                         "cast an operand to a narrower format first")
    return Format(word, fa.frac_bits + fb.frac_bits, signed)


def add_format(fa: Format, fb: Format) -> Format:
    """Format of an exact sum: aligned binary points, one carry bit (ap_fixed rules)."""
    signed = fa.signed or fb.signed
    frac = max(fa.frac_bits, fb.frac_bits)
    ia = fa.int_bits + (1 if signed and not fa.signed else 0)
    ib = fb.int_bits + (1 if signed and not fb.signed else 0)
    word = max(ia, ib) + 1 + frac
    if word > (64 if signed else 63):
        raise ValueError(f"exact sum of {fa} and {fb} needs {word} bits, more than an int64 word holds; "
                         "cast an operand to a narrower format first")
    return Format(max(word, 1), frac, signed)


def mul(a: np.ndarray | int, fa: Format | str, b: np.ndarray | int, fb: Format | str) -> tuple[np.ndarray, Format]:
    """Exact product of raw words; returns (raw, format)."""
    fa, fb = _fmt(fa), _fmt(fb)
    out_fmt = mul_format(fa, fb)
    return _as_raw(a, fa, "mul a") * _as_raw(b, fb, "mul b"), out_fmt


def add(a: np.ndarray | int, fa: Format | str, b: np.ndarray | int, fb: Format | str) -> tuple[np.ndarray, Format]:
    """Exact sum of raw words (binary points aligned); returns (raw, format)."""
    fa, fb = _fmt(fa), _fmt(fb)
    out_fmt = add_format(fa, fb)
    a64 = _as_raw(a, fa, "add a") << (out_fmt.frac_bits - fa.frac_bits)
    b64 = _as_raw(b, fb, "add b") << (out_fmt.frac_bits - fb.frac_bits)
    return a64 + b64, out_fmt
