"""The chip datapath of a program as one value, and the one boundary enum every level shares.

A ``Datapath`` is everything the integer step of a program needs besides its coefficient words:
the cell kind, the rounding and overflow modes (codes of ``fixedpoint.modes``), the alignment
shifts of the products to the accumulator's binary point, the bits the two rounding casts drop,
and the raw ranges and widths of the state, velocity and accumulator words. Every level that
computes words (the fixed-point functional model, its stencil back end, the cycle model, the RTL
parameters) derives these numbers here, from ``Program.formats``, and nowhere else.

Kernels receive it as one plain tuple (``Datapath.consts``, fixed order, documented below) and the
four mode codes as another (``Datapath.modes``), never as loose scalars.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from fixedpoint.modes import overflow_code, rounding_code

__all__ = ["Boundary", "Datapath", "datapath", "remainder_widths", "KIND_CHUA_YANG", "KIND_FORWARD", "KIND_FSR", "KIND_SYMPLECTIC",
           "KINDS"]

#: Cell kind codes, one per integrator (also the RTL's KIND parameter).
KIND_SYMPLECTIC, KIND_FORWARD, KIND_CHUA_YANG, KIND_FSR = range(4)
KINDS = {"symplectic_euler": KIND_SYMPLECTIC, "forward_euler": KIND_FORWARD,
         "chua_yang": KIND_CHUA_YANG, "fsr": KIND_FSR}


class Boundary(IntEnum):
    """What the virtual cells beyond a grid edge hold (one code for every level and the RTL).

    OPEN: a constant (0 for an absent neighbour; a card's ``fixed`` boundary value); WRAP:
    periodic; REPLICATE: the nearest edge cell (zero flux).
    """

    OPEN = 0
    WRAP = 1
    REPLICATE = 2

    @classmethod
    def of(cls, name: str) -> Boundary:
        """The code of a program rule (open / wrap / replicate) or a card kind (fixed / periodic /
        zeroflux); ValueError naming the valid names otherwise."""
        try:
            return _BOUNDARY_NAMES[name]
        except KeyError:
            raise ValueError(f"unknown boundary {name!r}; valid: {', '.join(_BOUNDARY_NAMES)}") from None

    @property
    def rule(self) -> str:
        """The program rule name (open, wrap, replicate)."""
        return self.name.lower()


_BOUNDARY_NAMES = {"open": Boundary.OPEN, "wrap": Boundary.WRAP, "replicate": Boundary.REPLICATE,
                   "fixed": Boundary.OPEN, "periodic": Boundary.WRAP, "zeroflux": Boundary.REPLICATE}


@dataclass(frozen=True)
class Datapath:
    """The arithmetic of one program's step on its chip (all integers; shifts in bits).

    ``sh_u`` / ``sh_w``: left shifts aligning coef x state and coef x velocity products to the
    accumulator's fractional bits; ``d``: bits the accumulator -> output cast drops (output =
    velocity word for second-order cells, state word for first-order cells); ``dv``: bits the
    w -> u cast drops; ``s_*``, ``v_*``, ``a_*``: raw (lo, hi, width) of the state, velocity and
    accumulator words; ``one``: 1.0 in raw state words; ``ef``: error-feedback rounding
    (``noise_shaping: error_feedback``, second-order cells): the remainder of the velocity cast
    (accumulator LSBs) and of the w -> u cast (velocity LSBs) are kept per cell and added before
    the same cast in the next step (docs/fixed_point_model.md, "Error-feedback rounding");
    ``dither`` / ``seed``: seeded dithered rounding (``noise_shaping: dither``, second-order
    cells): a pseudo-random offset uniform over one output LSB, a function of (seed, step, cell,
    layer, cast) only (``fixedpoint.kernels.dither_offset``), is added before each of the two casts.
    """

    kind: int
    rounding: int
    overflow: int
    acc_overflow: int
    sh_u: int
    sh_w: int
    d: int
    dv: int
    s_lo: int
    s_hi: int
    s_bits: int
    v_lo: int
    v_hi: int
    v_bits: int
    a_lo: int
    a_hi: int
    a_bits: int
    one: int
    ef: bool = False
    dither: bool = False
    seed: int = 0

    @property
    def shaped(self) -> bool:
        """Whether the casts are noise-shaped (error feedback or dither)."""
        return self.ef or self.dither

    @property
    def remainder_bits(self) -> tuple[int, int]:
        """Widths of the two error-feedback remainder words (velocity cast, w -> u cast); (0, 0) without it."""
        return remainder_widths(self.d, self.dv) if self.ef else (0, 0)

    @property
    def second_order(self) -> bool:
        """Whether the cells carry a velocity word (deformation cells)."""
        return self.kind in (KIND_SYMPLECTIC, KIND_FORWARD)

    @property
    def narrow(self) -> bool:
        """Whether every state and velocity word fits 32 bits (kernels then convert through int32:
        AVX2 has vector int32 <-> float64 conversions but none for int64)."""
        return max(self.s_bits, self.v_bits) <= 32

    @property
    def modes(self) -> tuple[int, int, int, int]:
        """(kind, rounding, overflow, accumulator overflow) codes, the compile-time part."""
        return (self.kind, self.rounding, self.overflow, self.acc_overflow)

    @property
    def consts(self) -> tuple[int, ...]:
        """(sh_u, sh_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one):
        the tuple kernels unpack, in this order."""
        return (self.sh_u, self.sh_w, self.d, self.dv, self.s_lo, self.s_hi, self.s_bits, self.v_lo,
                self.v_hi, self.v_bits, self.a_lo, self.a_hi, self.a_bits, self.one)

    def run_time(self) -> tuple[tuple, np.int64]:
        """(``consts`` as int64, dither seed as int64): the run-time argument of the compiled step
        loops, which freeze only ``modes`` and the noise-shaping flags (one numba type for every
        word length, so one compiled loop serves them all)."""
        return tuple(np.int64(v) for v in self.consts), np.int64(self.seed)


def remainder_widths(d: int, dv: int) -> tuple[int, int]:
    """Signed widths (bits) of the error-feedback remainders of a cast dropping ``d`` bits and of
    one dropping ``dv`` bits: a remainder of a cast dropping k bits needs k + 1 bits (at least 2)."""
    return max(d, 1) + 1, max(dv, 1) + 1


def datapath(kind: str, integrator: str, formats, tap_shift: int = 0) -> Datapath:
    """The ``Datapath`` of a program of ``kind`` ("second_order" / "first_order") stepped with
    ``integrator`` on chip arithmetic ``formats`` (a ``templates.program.ChipFormats``), its tap words
    carrying ``tap_shift`` extra fractional bits (block scaling; the self coefficient does not)."""
    f = formats
    out = f.vel if kind == "second_order" else f.state
    acc = f.acc_for(tap_shift)
    af = acc.frac_bits
    return Datapath(
        kind=KINDS[integrator], rounding=rounding_code(f.rounding), overflow=overflow_code(f.overflow),
        acc_overflow=overflow_code(f.acc_overflow),
        sh_u=af - (f.coef.frac_bits + tap_shift) - f.state.frac_bits,
        sh_w=af - f.coef.frac_bits - f.vel.frac_bits,
        d=af - out.frac_bits, dv=f.vel.frac_bits - f.state.frac_bits,
        s_lo=f.state.min_raw, s_hi=f.state.max_raw, s_bits=f.state.word_bits,
        v_lo=f.vel.min_raw, v_hi=f.vel.max_raw, v_bits=f.vel.word_bits,
        a_lo=acc.min_raw, a_hi=acc.max_raw, a_bits=acc.word_bits, one=1 << f.state.frac_bits,
        ef=kind == "second_order" and f.noise_shaping == "error_feedback",
        dither=kind == "second_order" and f.noise_shaping == "dither", seed=int(f.dither_seed))
