"""Chip programs: a template folded with h, masses and damping, quantized for one chip.

Second-order cells (deformation), state words u (displacement, state format) and w = h v (scaled
velocity, velocity format — by default the state format), in state units (u_chip = u / u_scale).
One step of symplectic Euler:

    acc  = d_i w_i + sum_{q,s} c[p,q,i,s] u_q[nbr[i,s]] + b_i F_p,i        (exact, acc format)
    w'   = cast(acc -> velocity);   u' = fit(u + cast(w' -> state))         (fixed cells hold)

with d_i = 1 - h gamma_i / m_i, c = h^2 W / m_i and b_i = h^2 f_scale / (m_i u_scale); the force
input F is written by the host in state format, in units of f_scale newtons. Forward Euler uses
the old w in u' = u + w.

First-order cells (standard CNN templates), state x in state format, y = clip(x, -1, 1):

    acc  = c_self x_i + sum_s c_s y[nbr[i,s]] + g_i ;  x' = cast(acc)      (Chua-Yang)

with c_self = 1 - h, c = h A, and g_i = sum_s (hB)_s u[nbr] + h z computed once per run (exact,
in coef x state units). FSR folds the centre tap into c_self = 1 - h + h a00, uses y = x, and clips x'.

The accumulator is ``acc_bits`` wide with frac = coef.frac + max(state.frac, velocity.frac) (the
coarser products are shifted left exactly); the exact sum is fitted into it (events counted), then
rounded once into the velocity (second order) or state (first order) format. A velocity format
with more fractional bits than the state shrinks the deadband of slow modes (docs/fixed_point_model.md).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from numba import njit

from fixedpoint import Format, OverflowStats, quantize, to_float
from fixedpoint.kernels import quantize_scaled
from fixedpoint.modes import overflow_code, rounding_code
from templates import __version__
from templates.cards import Card
from templates.datapath import Boundary, Datapath, datapath
from templates.template import GRID_SLOTS, Template

__all__ = ["BOUNDARY_RULES", "ChipFormats", "NOISE_SHAPINGS", "TAP_SCALINGS",
           "FIRST_ORDER_INTEGRATORS", "grid_boundary", "grid_table", "known_invariant", "Program",
           "program", "program_card", "QuantReport", "register_cell", "SECOND_ORDER_INTEGRATORS", "space_variant",
           "taps_used"]

SECOND_ORDER_INTEGRATORS = ("symplectic_euler", "forward_euler")
TAP_SCALINGS = ("none", "auto")
NOISE_SHAPINGS = ("none", "error_feedback", "dither")
FIRST_ORDER_INTEGRATORS = ("chua_yang", "fsr")


@dataclass(frozen=True)
class ChipFormats:
    """Arithmetic of a chip: word formats and rounding/overflow modes (what a program needs)."""

    name: str
    state: Format
    coef: Format
    acc_bits: int
    velocity: Format | None = None    # w = h v words (second order); None = the state format
    rounding: str = "half_even"       # state cast after accumulation
    overflow: str = "saturate"        # state words
    coef_rounding: str = "half_even"  # coefficient quantization
    acc_overflow: str = "saturate"    # accumulator fit
    tap_scaling: str = "none"         # "auto": tap words get their own binary point per program (block scaling)
    noise_shaping: str = "none"       # "error_feedback": each cast's remainder carried into the next step;
    #                                   "dither": a seeded pseudo-random offset of up to half an LSB before each cast
    dither_seed: int = 0              # the dither's seed (0 .. 2^31 - 1)

    def __post_init__(self) -> None:
        if self.noise_shaping not in NOISE_SHAPINGS:
            raise ValueError(f"chip {self.name}: noise_shaping must be one of {', '.join(NOISE_SHAPINGS)}, "
                             f"got {self.noise_shaping!r}")
        if not (isinstance(self.dither_seed, int) and 0 <= self.dither_seed < 2 ** 31):
            raise ValueError(f"chip {self.name}: dither_seed must be an integer in 0 .. 2^31 - 1, got {self.dither_seed!r}")
        if self.tap_scaling not in TAP_SCALINGS:
            raise ValueError(f"chip {self.name}: tap_scaling must be one of {', '.join(TAP_SCALINGS)}, "
                             f"got {self.tap_scaling!r}")
        rounding_code(self.rounding)
        rounding_code(self.coef_rounding)
        overflow_code(self.overflow)
        overflow_code(self.acc_overflow)
        if not (self.state.signed and self.coef.signed and self.vel.signed):
            raise ValueError(f"chip {self.name}: state and coef formats must be signed (got {self.state}, {self.coef})")
        need = self.coef.word_bits + max(self.state.word_bits, self.vel.word_bits) - 1
        if self.acc_bits < need:
            raise ValueError(f"chip {self.name}: acc_bits={self.acc_bits} is narrower than one product "
                             f"({need} bits); widen the accumulator")
        if self.acc_bits > 62:
            raise ValueError(f"chip {self.name}: acc_bits={self.acc_bits} exceeds 62 (int64 guard bits)")

    @property
    def vel(self) -> Format:
        """Format of the scaled velocity words w (the state format unless one is given)."""
        return self.velocity or self.state

    @property
    def acc(self) -> Format:
        """Accumulator format of programs without block-scaled taps (``acc_for(0)``)."""
        return self.acc_for(0)

    def tap_for(self, tap_shift: int) -> Format:
        """Format of tap and input-coefficient words carrying ``tap_shift`` extra fractional bits."""
        return Format(self.coef.word_bits, self.coef.frac_bits + tap_shift)

    def acc_for(self, tap_shift: int) -> Format:
        """Accumulator of a program whose tap words carry ``tap_shift`` extra fractional bits:
        ``acc_bits`` wide, binary point of the finer of the tap x state and self x velocity products."""
        c = self.coef.frac_bits
        return Format(self.acc_bits, max(c + tap_shift + self.state.frac_bits, c + self.vel.frac_bits))


@dataclass(frozen=True)
class QuantReport:
    """What quantizing a program's coefficients did."""

    coef_max_abs_error: float      # max |q(c) - c| over all taps (coefficient units)
    coef_max_rel_error: float      # the same over max |c|
    saturated_taps: int            # taps clamped to the coef range
    dead_taps: int                 # non-zero taps that rounded to zero
    active_taps: int               # non-zero quantized taps (what the chip multiplies)
    slot_taps: int                 # all tap slots of the unpruned template (L*L*n*S present)
    zero_layer_pairs: list         # (p, q) layer pairs with no coupling at all
    shared_layers: bool            # every layer has the same template and no cross coupling
    left_out: list                 # human-readable list of what pruning removed


@dataclass(frozen=True, eq=False)
class Program:
    """A folded, quantized chip program (raw integer words plus their formats)."""

    kind: str                      # "second_order" | "first_order"
    integrator: str
    h: float                       # step: seconds (second order) or tau units (first order)
    formats: ChipFormats
    n_layers: int
    grid: tuple[int, int] | None
    nbr: np.ndarray                # (n, S) int64, -1 absent
    coef: np.ndarray               # (L, L, n, S) int64 raw coef words of the taps
    self_coef: np.ndarray          # (L, n) int64 raw coef: d_i (second order) / c_self (first order)
    input_coef: np.ndarray         # (n,) int64 raw coef b_i (second order; zeros for first order)
    bias: np.ndarray               # (L, n) int64 constant term in coef x state units (first order g_i)
    fixed: np.ndarray              # (n,) bool
    u_scale: float                 # metres per state unit (second order; 1.0 for first order)
    f_scale: float                 # newtons per state unit of the force input
    coef_float: np.ndarray         # (L, L, n, S) the exact folded taps (float discrete model)
    self_float: np.ndarray         # (L, n)
    input_float: np.ndarray        # (n,)
    bias_float: np.ndarray         # (L, n) in state units
    report: QuantReport
    provenance: dict = field(default_factory=dict)
    tap_shift: int = 0             # extra fractional bits of the tap and input words (block scaling)

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return int(self.nbr.shape[0])

    @property
    def tap_format(self) -> Format:
        """Format of the tap, input-coefficient and bias words: the coefficient word with
        ``tap_shift`` more fractional bits (the self coefficient keeps the coefficient format)."""
        return self.formats.tap_for(self.tap_shift)

    @property
    def acc_format(self) -> Format:
        """Accumulator format of this program: ``acc_bits`` wide, the binary point of the finer of the
        tap x state and self x velocity products."""
        return self.formats.acc_for(self.tap_shift)

    @cached_property
    def datapath(self) -> Datapath:
        """The chip arithmetic of one step (shifts, word ranges, modes) as one value (made once:
        a program's formats do not change)."""
        return datapath(self.kind, self.integrator, self.formats, self.tap_shift)

    def tap_matrix(self, quantized: bool = True):
        """The taps as a sparse (L n, L n) matrix C, C u = sum over taps of coefficient x source
        (state units): the chip's dequantized tap words, or with ``quantized=False`` the exact
        folded coefficients."""
        import scipy.sparse as sp
        L, n = self.n_layers, self.n_cells
        c = to_float(self.coef, self.tap_format) if quantized else self.coef_float
        p, q, i, s = np.nonzero(c * (self.nbr >= 0)[None, None])
        return sp.csr_matrix((c[p, q, i, s], (p * n + i, q * n + self.nbr[i, s])), shape=(L * n, L * n))

    def state_words(self, x: np.ndarray) -> np.ndarray:
        """Raw state words (int64, flat) of state-unit values ``x`` (a first-order initial state):
        rounded half to even and saturated, as the host loads them."""
        return quantize(np.asarray(x, np.float64).ravel(), self.formats.state)

    def force_words(self, forces: np.ndarray) -> np.ndarray:
        """Input words of ``forces`` (..., L) N: forces / f_scale in the state format, rounded with
        the chip's rounding mode and saturated (the words the host writes; int64, same shape).
        ValueError on a NaN force."""
        f = np.ascontiguousarray(forces, dtype=np.float64)
        out = np.empty(f.shape, np.int64)
        st = self.formats.state
        bad = quantize_scaled(f.reshape(-1), float(self.f_scale), st.frac_bits, st.min_raw, st.max_raw,
                              st.word_bits, rounding_code(self.formats.rounding), out.reshape(-1))
        if bad >= 0:
            raise ValueError(f"force words: force {bad // self.n_layers} (component {bad % self.n_layers}) is NaN; "
                             "a NaN force has no input word")
        return out


_SPACE_VARIANT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()     # Program -> bool, computed once


def space_variant(prog: Program) -> bool:
    """Whether any tap or self coefficient differs between cells (then a chip streams coefficients
    from template memory; otherwise they are one register set). Computed once per program; a
    card's program with every tap present (``program_card``) is known space-invariant when it is
    built. The scan compares every cell with cell 0, absent taps excepted only where cell 0 has the
    tap: a grid whose cell 0 lacks taps (an open boundary) counts as space-variant."""
    v = _SPACE_VARIANT.get(prog)
    if v is None:
        c = np.where(prog.nbr[None, None] >= 0, prog.coef, prog.coef[:, :, :1])
        v = bool((c != c[:, :, :1]).any() or (prog.self_coef != prog.self_coef[:, :1]).any())
        _SPACE_VARIANT[prog] = v
    return v


def register_cell(prog: Program) -> int | None:
    """A cell that has every tap of a space-invariant grid program (an interior one), whose words
    are the program's register set; None for space-variant programs and grids under 3 x 3."""
    if prog.grid is None or min(prog.grid) < 3 or space_variant(prog):
        return None
    R, C = prog.grid
    return (R // 2) * C + C // 2


def taps_used(prog: Program) -> np.ndarray:
    """(L, L, S) whether each tap is non-zero in some cell (what a chip multiplies). A
    space-invariant grid program reads it off its register cell."""
    ref = register_cell(prog)
    return prog.coef[:, :, ref] != 0 if ref is not None else (prog.coef != 0).any(axis=2)


def known_invariant(prog: Program) -> Program:
    """Record that ``prog``'s taps are the same in every cell (absent taps zeroed), so that
    ``space_variant`` need not scan them; returns ``prog``."""
    _SPACE_VARIANT[prog] = False
    return prog


def _quant(x: np.ndarray, fmt: Format, rounding: str, stats: OverflowStats) -> np.ndarray:
    return quantize(x, fmt, rounding=rounding, overflow="saturate", stats=stats)


def _report(cf: np.ndarray, cq: np.ndarray, fmt: Format, present: np.ndarray, sat: int,
            extra_float: list[np.ndarray], extra_raw: list[tuple[np.ndarray, Format]]) -> QuantReport:
    """What quantization did: ``cq`` the tap words of ``cf`` in ``fmt``; the extras are (float,
    (words, their format)) pairs (self and input coefficients)."""
    L = cq.shape[0]
    pair_nz = np.abs(cq).reshape(L, L, -1).sum(axis=2) != 0
    zero_pairs = [(p, q) for p in range(L) for q in range(L) if not pair_nz[p, q]]
    shared = L > 1 and all((p, q) in zero_pairs for p in range(L) for q in range(L) if p != q) and \
        all(np.array_equal(cq[0, 0], cq[p, p]) for p in range(L))
    return _summary(cf.ravel(), cq.ravel(), fmt, None, extra_float, extra_raw, sat, int(present.sum()) * L * L,
                    int(np.count_nonzero(cq)), zero_pairs, shared, L)


def _summary(taps_f: np.ndarray, taps_q: np.ndarray, fmt: Format, weight: np.ndarray | None,
             extra_float: list[np.ndarray], extra_raw: list[tuple[np.ndarray, Format]], sat: int, slot_taps: int,
             active: int, zero_pairs: list, shared: bool, L: int) -> QuantReport:
    """The ``QuantReport`` of flat tap words ``taps_q`` (of ``taps_f`` in ``fmt``) and the extras;
    ``weight``: how many cells each tap stands for (None: one each), for the dead-tap count."""
    allf = np.concatenate([taps_f] + [e.ravel() for e in extra_float])
    allq = np.concatenate([taps_q] + [e.ravel() for e, _ in extra_raw])
    deq = np.concatenate([to_float(taps_q, fmt)] + [to_float(e, f).ravel() for e, f in extra_raw])
    err = np.abs(deq - allf)
    scale = float(np.abs(allf).max()) or 1.0
    dead = (allf != 0) & (allq == 0)
    if weight is not None:
        dead = dead * np.concatenate([weight, np.ones(allf.size - weight.size, np.int64)])
    left = [f"{slot_taps - active} zero taps of {slot_taps} tap slots (no multiply, no memory)"]
    if zero_pairs:
        left.append(f"{len(zero_pairs)} uncoupled layer pairs without a path: {zero_pairs}")
    if shared:
        left.append(f"identical layers share one template set ({L} layers -> 1)")
    return QuantReport(
        coef_max_abs_error=float(err.max()) if err.size else 0.0,
        coef_max_rel_error=float(err.max() / scale) if err.size else 0.0,
        saturated_taps=int(sat), dead_taps=int(np.sum(dead)), active_taps=active, slot_taps=slot_taps,
        zero_layer_pairs=zero_pairs, shared_layers=shared, left_out=left)


def _balance_rows(cf: np.ndarray, cq: np.ndarray, nbr: np.ndarray, fmt: Format) -> np.ndarray:
    """Re-derive each centre tap as minus the sum of the quantized other taps of its row.

    Elastic operators give zero force for a rigid translation: every (layer pair, cell) row of
    taps sums to zero. Rounding each tap on its own breaks that, which adds spurious springs to
    ground whose size (a few LSB) rivals the slow modes' folded stiffness (h w_min)^2 and ruins
    the statics. Only rows whose float taps sum to zero (to 1e-9 of their largest tap) are
    balanced; the centre tap error stays within (S-1)/2 LSB.
    """
    centre = 4 if nbr.shape[1] == GRID_SLOTS else 0
    row_sum = cf.sum(axis=3)
    row_max = np.abs(cf).max(axis=3)
    ok = np.abs(row_sum) <= 1e-9 * np.maximum(row_max, 1e-300)
    out = cq.copy()
    others = cq.sum(axis=3) - cq[..., centre]
    out[..., centre] = np.where(ok, -others, cq[..., centre])
    return np.clip(out, fmt.min_raw, fmt.max_raw)


def program(template: Template, chip: ChipFormats, h: float, integrator: str = "symplectic_euler",
            u_max: float = 1e-2, f_max: float = 1.0, balance: bool = True) -> Program:
    """Fold ``template`` with step ``h`` (s) for ``chip`` and quantize it (second-order cells).

    ``u_max`` (m) and ``f_max`` (N) are the largest displacement and force the program must
    represent; each maps to half the state range, leaving 2x headroom for dynamic overshoot.
    ``balance`` keeps every row of taps summing exactly to zero after quantization, as the float
    operator does (see ``_balance_rows``); ``balance=False`` rounds every tap on its own.
    """
    if integrator not in SECOND_ORDER_INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r} for second-order cells; valid: "
                         f"{', '.join(SECOND_ORDER_INTEGRATORS)}")
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"step h={h!r} must be a positive number of seconds")
    if not (u_max > 0 and f_max > 0):
        raise ValueError(f"u_max={u_max!r} m and f_max={f_max!r} N must be positive")
    half = chip.state.max_value / 2
    u_scale, f_scale = u_max / half, f_max / half
    m = template.mass
    cf = template.weights * (h * h / m)[None, None, :, None]
    d = np.broadcast_to(1.0 - h * template.damping / m, (template.n_layers, template.n_cells)).copy()
    b = h * h * f_scale / (m * u_scale)
    k = tap_shift_for(chip, max(float(np.abs(cf).max(initial=0)), float(np.abs(b).max(initial=0))))
    tap = chip.tap_for(k)
    stats = OverflowStats()
    cq = _quant(cf, tap, chip.coef_rounding, stats)
    if balance:
        cq = _balance_rows(cf, cq, template.nbr, tap)
    dq = _quant(d, chip.coef, chip.coef_rounding, stats)
    bq = _quant(b, tap, chip.coef_rounding, stats)
    rep = _report(cf, cq, tap, template.nbr >= 0, stats.saturated, [d, b], [(dq, chip.coef), (bq, tap)])
    L, n = template.n_layers, template.n_cells
    prov = dict(template.provenance)
    prov.update({"chip": chip.name, "h": h, "integrator": integrator, "balanced": bool(balance),
                 "tap_shift": k, "program_version": __version__})
    return Program(kind="second_order", integrator=integrator, h=float(h), formats=chip, n_layers=L,
                   grid=template.grid, nbr=template.nbr.copy(), coef=cq, self_coef=dq, input_coef=bq,
                   bias=np.zeros((L, n), np.int64), fixed=template.fixed.copy(), u_scale=u_scale,
                   f_scale=f_scale, coef_float=cf, self_float=d, input_float=b,
                   bias_float=np.zeros((L, n)), report=rep, provenance=prov, tap_shift=k)


def tap_shift_for(chip: ChipFormats, largest: float) -> int:
    """Extra fractional bits of the tap words (block scaling, ``tap_scaling: auto``): the most that
    keeps the largest folded tap or input coefficient ``largest`` within half the coefficient range
    (room for a row's balanced centre tap), bounded so the self x velocity product, aligned to the
    finer accumulator binary point, still fits the accumulator with a guard bit. 0 for ``none``.

    The folded taps are h^2 K / m: at a tenth of the stable step they use 1% of a coefficient word
    whose range must also hold the self coefficient 1 - h gamma / m; their own binary point gives
    them the bits back (docs/fixed_point_model.md, "Block-scaled taps").
    """
    if chip.tap_scaling != "auto" or not largest > 0:
        return 0
    k = int(np.floor(np.log2(chip.coef.max_value / 2 / largest)))
    # self x velocity product: coef.word + vel.word bits, shifted left by k + state.frac - vel.frac
    room = chip.acc_bits - 2 - (chip.coef.word_bits + chip.vel.word_bits) - chip.state.frac_bits + chip.vel.frac_bits
    return int(max(-chip.coef.frac_bits, min(k, room, 30)))


BOUNDARY_RULES = tuple(b.rule for b in Boundary)


GRID_TABLE_CACHE_ENTRIES = 1 << 22     # tables up to this many entries (cells x 9) are kept (32 MB each)


def grid_table(rows: int, cols: int, row_rule: str, col_rule: str) -> np.ndarray:
    """(n, 9) tap table of a grid whose out-of-range neighbours follow ``row_rule`` / ``col_rule``
    (``open``: absent, -1; ``wrap``: periodic; ``replicate``: nearest edge cell). Read-only: tables
    of the same shape and rules are built once (the tiler asks for one per window)."""
    rows, cols = int(rows), int(cols)
    if rows * cols * 9 <= GRID_TABLE_CACHE_ENTRIES:
        return _cached_grid_table(rows, cols, row_rule, col_rule)
    return _build_grid_table(rows, cols, row_rule, col_rule)


@lru_cache(maxsize=16)
def _cached_grid_table(rows: int, cols: int, row_rule: str, col_rule: str) -> np.ndarray:
    return _build_grid_table(rows, cols, row_rule, col_rule)


#: rules of the tables ``grid_table`` built, by the table's id while it lives (``grid_boundary``
#: then need not compare a table with itself)
_RULES_OF: dict[int, dict] = {}


def _build_grid_table(rows: int, cols: int, row_rule: str, col_rule: str) -> np.ndarray:
    out = np.empty((rows * cols, 9), np.int64)
    _fill_grid_table(rows, cols, int(Boundary.of(row_rule)), int(Boundary.of(col_rule)), out)
    out.flags.writeable = False
    _RULES_OF[id(out)] = {"rows": row_rule, "cols": col_rule}
    weakref.finalize(out, _RULES_OF.pop, id(out), None)
    return out


@njit(cache=True)
def _wire(i: int, size: int, rule: int) -> int:
    """Index of grid coordinate ``i`` on an axis of ``size`` cells under ``rule`` (Boundary code), -1 absent."""
    if 0 <= i < size:
        return i
    if rule == 1:                     # wrap
        return i % size
    if rule == 2:                     # replicate
        return 0 if i < 0 else size - 1
    return -1


@njit(cache=True)
def _fill_grid_table(rows, cols, row_rule, col_rule, out):
    """Write the (rows cols, 9) tap table of ``grid_table`` into ``out`` (slot s = 3 (dr + 1) + dc + 1)."""
    for r in range(rows):
        for c in range(cols):
            i = r * cols + c
            for s in range(9):
                rr = _wire(r + s // 3 - 1, rows, row_rule)
                cc = _wire(c + s % 3 - 1, cols, col_rule)
                out[i, s] = rr * cols + cc if rr >= 0 and cc >= 0 else -1


def grid_boundary(nbr: np.ndarray, grid: tuple[int, int]) -> dict | None:
    """The named boundary rules {"rows": rule, "cols": rule} that rebuild ``nbr`` exactly, or None.
    The rules are read off cell 0's up and left taps, then checked against the whole table (the
    other rules are tried only when that check fails, as on grids one cell wide)."""
    if nbr.shape != (grid[0] * grid[1], 9):
        return None
    known = _RULES_OF.get(id(nbr))
    if known is not None and not nbr.flags.writeable:
        return dict(known)
    M, N = grid
    guess = ({-1: "open", (M - 1) * N: "wrap", 0: "replicate"}.get(int(nbr[0, 1])),
             {-1: "open", N - 1: "wrap", 0: "replicate"}.get(int(nbr[0, 3])))
    order = [guess] if None not in guess else []
    order += [(r, c) for r in BOUNDARY_RULES for c in BOUNDARY_RULES if (r, c) != guess]
    for row_rule, col_rule in order:
        if np.array_equal(grid_table(M, N, row_rule, col_rule), nbr):
            return {"rows": row_rule, "cols": col_rule}
    return None


def _present_counts(rows: int, cols: int, rule: Boundary) -> np.ndarray:
    """(9,) cells of a rows x cols grid whose tap s has a neighbour under ``rule`` (all of them
    unless the rule is open: then an edge row or column lacks the taps that point out of it)."""
    def axis(size: int, d: int) -> int:
        return size if rule != Boundary.OPEN else max(size - abs(d), 0)
    return np.array([axis(rows, s // 3 - 1) * axis(cols, s % 3 - 1) for s in range(9)], np.int64)


def _card_report(taps_f: np.ndarray, taps_q: np.ndarray, count: np.ndarray, fmt: Format, sat: int,
                 extra_float: list[np.ndarray], extra_raw: list[tuple[np.ndarray, Format]]) -> QuantReport:
    """``_report`` of a one-layer space-invariant program from its register set: the (9,) float
    and quantized taps and the number of cells where each tap is present (``_present_counts``)
    instead of per-cell words (the same figures: a tap counts once per cell that has it)."""
    used = count > 0
    active = int((count * (taps_q != 0)).sum())
    return _summary(taps_f[used], taps_q[used], fmt, count[used], extra_float, extra_raw, sat, int(count.sum()),
                    active, [] if active else [(0, 0)], False, 1)


@njit(cache=True)
def _card_input(u, rows, cols, rule, taps, edge, edge_add, const, out):
    """out[i] = sum over slots s of taps[s] x (the neighbour's u under the boundary ``rule``, or
    ``edge`` plus ``edge_add[s]`` where the rule leaves the tap absent) + ``const``, for every cell of
    the rows x cols image ``u`` (flat): a card's input term g = hB (*) u + hz, read off the image
    itself (interior cells need no boundary test)."""
    t0, t1, t2, t3, t4, t5, t6, t7, t8 = taps[0], taps[1], taps[2], taps[3], taps[4], taps[5], taps[6], taps[7], taps[8]
    for r in range(1, rows - 1):
        # row views indexed by an unsigned counter: numba then drops its negative-index checks and
        # the loop vectorises (an index like u[a + c - 1] ran 8x slower, 235 against 29 us at 256 x 256)
        ua, ub, ud = u[(r - 1) * cols:r * cols], u[r * cols:(r + 1) * cols], u[(r + 1) * cols:(r + 2) * cols]
        o = out[r * cols:(r + 1) * cols]
        for c in range(np.uint64(1), np.uint64(cols - 1)):
            o[c] = (const + t0 * ua[c - 1] + t1 * ua[c] + t2 * ua[c + 1]
                    + t3 * ub[c - 1] + t4 * ub[c] + t5 * ub[c + 1]
                    + t6 * ud[c - 1] + t7 * ud[c] + t8 * ud[c + 1])
    for r in range(rows):
        step = 1 if r == 0 or r == rows - 1 else max(cols - 1, 1)       # edge rows whole, else the two edge cells
        for c in range(0, cols, step):
            acc = const
            for s in range(9):
                rr = _wire(r + s // 3 - 1, rows, rule)
                cc = _wire(c + s % 3 - 1, cols, rule)
                if rr >= 0 and cc >= 0:
                    acc += taps[s] * u[rr * cols + cc]
                else:
                    acc += taps[s] * edge + edge_add[s]
            out[r * cols + c] = acc


def program_card(card: Card, u: np.ndarray, chip: ChipFormats, h: float | None = None,
                 integrator: str = "chua_yang") -> Program:
    """Fold and quantize a space-invariant first-order ``card`` for input image ``u`` (M x N, [-1,1]).

    The input term g = hB*u + hz (and the fixed-boundary contributions of A and B) is computed
    once, exactly, in coef x state units (frac = coef.frac + state.frac).
    """
    if integrator not in FIRST_ORDER_INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r} for first-order cells; valid: "
                         f"{', '.join(FIRST_ORDER_INTEGRATORS)}")
    if chip.noise_shaping != "none":
        raise ValueError(f"chip {chip.name}: noise_shaping {chip.noise_shaping} applies to second-order "
                         "(deformation) cells; run image templates on a chip with noise_shaping: none")
    h = card.h if h is None else float(h)
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"step h={h!r} must be a positive number of tau")
    u = np.asarray(u, dtype=np.float64)
    if u.ndim != 2:
        raise ValueError(f"card {card.name}: the input image must be 2-D (rows x columns), got shape {u.shape}")
    rows, cols = u.shape
    n = rows * cols
    code = Boundary.of(card.boundary_kind)
    nbr = grid_table(rows, cols, code.rule, code.rule)
    stats = OverflowStats()
    A = card.A.ravel() * h
    self_f = 1.0 - h
    if integrator == "fsr":
        self_f += A[4]
        A = A.copy()
        A[4] = 0.0
    Aq = _quant(A, chip.coef, chip.coef_rounding, stats)
    Bq = _quant(card.B.ravel() * h, chip.coef, chip.coef_rounding, stats)
    zq = _quant(np.array([card.z * h]), chip.coef, chip.coef_rounding, stats)
    sq = _quant(np.array([self_f]), chip.coef, chip.coef_rounding, stats)
    uq = quantize(u.ravel(), chip.state, rounding="half_even", overflow="saturate")
    bnd = int(quantize(np.array([card.boundary_value]), chip.state)[0])
    one = 1 << chip.state.frac_bits
    # the input term g, once per run: B (*) u over each cell's taps (a virtual cell beyond a fixed
    # boundary holds u_b and outputs y_b = clip(u_b), which A multiplies too), plus hz
    fixed_edge = card.boundary_kind == "fixed"
    yb = min(max(bnd, -one), one)
    g = np.empty(n, np.int64)
    _card_input(uq, rows, cols, int(code), Bq, bnd, Aq * yb if fixed_edge else np.zeros(9, np.int64),
                int(zq[0]) * one, g)
    gf = np.empty(n, np.float64)
    _card_input(np.ascontiguousarray(u).reshape(-1), rows, cols, int(code), card.B.ravel() * h, card.boundary_value,
                A * float(np.clip(card.boundary_value, -1, 1)) if fixed_edge else np.zeros(9), card.z * h, gf)
    # one register set: every cell's taps are the card's (zero where a fixed boundary leaves a tap
    # absent); read-only views, no per-cell coefficient words unless a tap is absent somewhere
    count = _present_counts(rows, cols, code)
    full = bool((count == n).all())
    if full:
        coef = np.broadcast_to(Aq.reshape(1, 1, 1, 9), (1, 1, n, 9))
        coef_f = np.broadcast_to(A.reshape(1, 1, 1, 9), (1, 1, n, 9))
    else:
        coef = np.where(nbr >= 0, Aq[None, :], 0)[None, None]
        coef_f = np.where(nbr >= 0, A[None, :], 0.0)[None, None]
        coef.flags.writeable = coef_f.flags.writeable = False
    rep = _card_report(A, Aq, count, chip.coef, stats.saturated, [card.B.ravel() * h, np.array([card.z * h, self_f])],
                       [(Bq, chip.coef), (np.concatenate([zq, sq]), chip.coef)])
    prov = {"card": card.name, "chip": chip.name, "h": h, "integrator": integrator,
            "program_version": __version__}
    prog = Program(kind="first_order", integrator=integrator, h=h, formats=chip, n_layers=1,
                   grid=(rows, cols), nbr=nbr, coef=coef, self_coef=np.full((1, n), int(sq[0])),
                   input_coef=np.zeros(n, np.int64), bias=g[None, :],
                   fixed=np.zeros(n, bool), u_scale=1.0, f_scale=1.0, coef_float=coef_f,
                   self_float=np.full((1, n), self_f), input_float=np.zeros(n), bias_float=gf[None, :],
                   report=rep, provenance=prov)
    # every tap present in every cell: the register set is the program (``space_variant`` need not
    # scan); a fixed boundary's absent edge taps are left to the scan, as for any program
    return known_invariant(prog) if full else prog
