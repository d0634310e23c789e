"""fixedpoint: bit-exact two's complement fixed-point words with ap_fixed-like semantics.

Public contract: ``Format``, ``quantize``, ``to_float``, ``cast``, ``mul``, ``add``,
``OverflowStats``, the mode names ``ROUNDING`` / ``OVERFLOW``; numba building blocks in
``fixedpoint.kernels``.
"""
from fixedpoint import numba_cache as _numba_cache

_numba_cache.install()      # before any kernel below is decorated (a dispatcher takes its cache stamp then)

from fixedpoint import threads as _threads  # noqa: E402
from fixedpoint.format import Format, storage_dtype  # noqa: E402
from fixedpoint.modes import OVERFLOW, ROUNDING, overflow_code, rounding_code  # noqa: E402
from fixedpoint.ops import OverflowStats, add, add_format, cast, mul, mul_format, quantize, to_float  # noqa: E402

_threads.install()

__all__ = [
    "Format", "OverflowStats", "OVERFLOW", "ROUNDING", "add", "add_format", "cast", "mul",
    "mul_format", "overflow_code", "quantize", "rounding_code", "storage_dtype", "to_float",
]
