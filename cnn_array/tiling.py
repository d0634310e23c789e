"""Tiles of a digital program too large for its chip's memories, streamed through the chip (docs/tiling.md).

A grid program whose footprint (``cnn_array.memory.footprint``) exceeds the chip's memories is
split into ``nr x nc`` rectangular tiles. Each tile owns a block of cells (the blocks partition
the grid) and is run on the chip as a **window**: its block plus a halo of ``k`` cells on every
side that is not an edge of the whole grid (a wrapped axis has no edge). A round is ``k`` steps
(temporal blocking): per round, tile by tile, the host loads the window's state words (and its
template words, unless every tile's templates fit the template memory at once), the chip runs
``k`` steps of the window's program, and the host reads back the owned block's state words.

Why it is exact: a 3 x 3 tap reads cells one row and one column away, so a wrong value moves one
cell per step. Only the window's outermost ring reads cells outside the window (whatever its
boundary rule puts there); after j steps the cells within j - 1 of that ring may be wrong, so
with a halo of k the owned block is exact after k steps. Every tile of a round reads the state
at the start of the round (the host keeps the two copies a chip keeps in its two banks), so the
words after every round, and the words and events of every owned cell, are those of the untiled
run. The window's program is the whole program's words sliced to the window
(``window_program``): no re-quantization. Its edges keep the grid's boundary rules (at a halo
edge any rule would do), so a space-invariant program keeps its taps in coefficient registers.

The planner (``plan``) tries halos k = 1 .. ``K_MAX`` and tile grids, keeps the ones whose
largest window fits the memories, estimates cycles per step from the closed form of
docs/microarch.md plus the host-bus transfers, builds the best ``EXACT_CANDIDATES`` exactly and
keeps the fastest: ``(sum over tiles of (load + k steps + write-back)) / k`` cycles per step.
Refused in one line: general meshes, grids whose neighbour table follows no per-axis boundary
rule, dithered rounding (its offsets are drawn from the cell's index in the whole net), and a
memory too small for any window.

``TiledModel`` runs the fixed-point level's back end tile by tile (same words as the untiled
run); ``TiledCycleModel`` runs the cycle model tile by tile and adds the transfers to the cycle
records.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from cnn_array.cycle import FIELDS, CycleModel, CycleState, CycleTrace
from cnn_array.memory import ChipMemory, Footprint, cell_words, footprint, stripe_footprint
from cnn_array.microarch import MicroArch, StepCycles, active_taps, bus_cycles, space_variant, step_cycles, window_of
from cnn_array.models.fixed import FixedState, load_arrays, trace_buffers
from templates.program import Program, grid_boundary, grid_table

__all__ = ["EXACT_CANDIDATES", "K_MAX", "plan", "refusal", "Tile", "TiledCycleModel", "TiledModel", "TilePlan",
           "window_program"]

K_MAX = 32               # largest halo (= steps per round) the planner tries, cells
EXACT_CANDIDATES = 4     # plans built exactly (windows, programs, footprints) out of the best estimates

_H = FIELDS.index("host_io")
_T = FIELDS.index("total")
_W = FIELDS.index("host_words")
_E = FIELDS.index("events")


@dataclass(frozen=True, eq=False)
class Tile:
    """One tile: its window (global rows and columns, cells in window order), the window cells it
    owns, the window's program, its footprint and its host-bus words per round."""

    rows: np.ndarray          # (R,) global row of each window row
    cols: np.ndarray          # (C,) global column of each window column
    cells: np.ndarray         # (R C,) global cell of each window cell (row-major)
    own: np.ndarray           # window index of each cell this tile owns (writes back)
    prog: Program             # the window's program
    need: Footprint           # its memory footprint (busiest PE)
    template_words: int       # its coefficient words (template memory), all PEs
    words_in: int             # host-bus words loaded per round (state, remainders, templates unless resident)
    words_out: int            # host-bus words read back per round (owned cells' state and remainders)
    step: StepCycles          # closed-form cycles of one of its steps without host writes
    order: np.ndarray         # argsort of ``cells`` (window index of each cell in ascending global order)

    @property
    def owned(self) -> np.ndarray:
        """Global cells this tile owns."""
        return self.cells[self.own]

    def local(self, cells: np.ndarray) -> np.ndarray:
        """Window index of each global cell in ``cells`` (-1: not in the window)."""
        srt = self.cells[self.order]
        pos = np.minimum(np.searchsorted(srt, cells), srt.size - 1)
        return np.where(srt[pos] == cells, self.order[pos], -1)


@dataclass(frozen=True, eq=False)
class TilePlan:
    """How a program runs in tiles on a chip: ``steps_per_round`` k (= the halo in cells, one cell
    per step for 3 x 3 taps), the ``split`` (tiles along rows, columns), the tiles, whether every
    tile's templates stay in template memory (``resident``), and what the untiled program needs."""

    prog: Program
    ma: MicroArch
    memory: ChipMemory
    steps_per_round: int
    split: tuple[int, int]
    tiles: tuple[Tile, ...]
    resident: bool
    need: Footprint

    @property
    def halo(self) -> int:
        """Halo width, cells (k: one cell per step of a round)."""
        return self.steps_per_round

    @property
    def setup_words(self) -> int:
        """Template words loaded once before the first round (resident templates), else 0."""
        return sum(t.template_words for t in self.tiles) if self.resident else 0

    def rounds(self, k0: int, steps: int) -> list[tuple[int, int]]:
        """Rounds [a, b) (absolute steps) of an advance of ``steps`` steps from step ``k0``: rounds
        start at multiples of k, so a run's rounds do not depend on how it is split into calls
        (a call boundary inside a round cuts it short: one more load and write-back)."""
        k, out, a = self.steps_per_round, [], k0
        while a < k0 + steps:
            b = min(k0 + steps, (a // k + 1) * k)
            out.append((a, b))
            a = b
        return out

    def moved(self, rounds: int) -> dict:
        """What ``rounds`` rounds move over the host bus: {"rounds", "transfer_words_total"} (the
        templates loaded once included)."""
        per_round = sum(t.words_in + t.words_out for t in self.tiles)
        return {"rounds": rounds, "transfer_words_total": rounds * per_round + self.setup_words}

    def round_cycles(self, steps: int, force_words: np.ndarray | None = None) -> int:
        """Closed-form cycles of a round of ``steps`` steps: per tile, the load, the steps (with
        ``force_words`` (tiles, steps) words the host writes before each step) and the write-back."""
        total = 0
        for i, t in enumerate(self.tiles):
            host = 0 if force_words is None else sum(bus_cycles(self.ma, int(f)) for f in force_words[i])
            total += bus_cycles(self.ma, t.words_in) + steps * t.step.total + host + bus_cycles(self.ma, t.words_out)
        return total

    @property
    def cycles_per_step(self) -> float:
        """Cycles per step of full rounds without host force writes."""
        return self.round_cycles(self.steps_per_round) / self.steps_per_round

    def summary(self) -> dict:
        """The plan and its costs as a JSON-ready dict (words, cycles at the chip clock, seconds;
        ``macs_vs_untiled``: multiplies of a round's steps over the untiled ones, above 1 by the
        halos' recomputation, below 1 where a window's own pruning drops taps the whole net needs)."""
        k, ma = self.steps_per_round, self.ma
        untiled = step_cycles(self.prog, ma).total
        w_in = sum(t.words_in for t in self.tiles)
        w_out = sum(t.words_out for t in self.tiles)
        bus = sum(bus_cycles(ma, t.words_in) + bus_cycles(ma, t.words_out) for t in self.tiles)
        macs = sum(t.step.macs for t in self.tiles)
        cps = self.cycles_per_step
        biggest = max(self.tiles, key=lambda t: t.cells.size)
        return {"tiles": len(self.tiles), "split": list(self.split), "halo": self.halo, "steps_per_round": k,
                "tile_max": [int(biggest.rows.size), int(biggest.cols.size)],
                "exceeds": self.memory.overflow(self.need), "memory": self.memory.as_dict(),
                "need_untiled": self.need.as_dict(),
                "need_tile_max": {f"{m}_words_per_pe": max(getattr(t.need, m) for t in self.tiles)
                                  for m in ("state", "template", "line_buffer")},
                "templates_resident": self.resident, "setup_transfer_words": self.setup_words,
                "transfer_words_per_round": {"in": w_in, "out": w_out},
                "transfer_words_per_step": (w_in + w_out) / k, "transfer_cycles_per_step": bus / k,
                "cycles_per_step": cps, "untiled_cycles_per_step": untiled, "extra_cycles_per_step": cps - untiled,
                "latency_s_per_step": cps / ma.clock_hz,
                "macs_vs_untiled": macs / max(step_cycles(self.prog, ma).macs, 1)}


# ----------------------------------------------------------------------------------------- windows

def window_program(prog: Program, rows: np.ndarray, cols: np.ndarray, row_rule: str, col_rule: str) -> Program:
    """The program of the window ``rows`` x ``cols`` (global indices, window order) of grid program
    ``prog``: its words sliced to the window's cells, taps wired by ``grid_table`` with the given
    boundary rules (a tap they make absent gets a zero coefficient)."""
    N = prog.grid[1]
    cells = (np.asarray(rows)[:, None] * N + np.asarray(cols)[None, :]).ravel()
    nbr = grid_table(len(rows), len(cols), row_rule, col_rule)
    keep = nbr >= 0
    prov = dict(prog.provenance)
    prov["window"] = {"rows": [int(rows[0]), int(rows[-1])], "cols": [int(cols[0]), int(cols[-1])]}
    win = dataclasses.replace(
        prog, grid=(len(rows), len(cols)), nbr=nbr, coef=prog.coef[:, :, cells] * keep,
        self_coef=prog.self_coef[:, cells], input_coef=prog.input_coef[cells], bias=prog.bias[:, cells],
        fixed=prog.fixed[cells], coef_float=prog.coef_float[:, :, cells] * keep, self_float=prog.self_float[:, cells],
        input_float=prog.input_float[cells], bias_float=prog.bias_float[:, cells], provenance=prov)
    window_of(prog, win)
    return win


@njit(cache=True)
def _axis(n: int, parts: int, k: int, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """(window lengths, owned lengths) of ``parts`` tiles along an axis of ``n`` cells with halo
    ``k`` (at most one part per cell): tile i owns cells [i n / parts, (i + 1) n / parts)."""
    win = np.empty(parts, np.int64)
    own = np.empty(parts, np.int64)
    for i in range(parts):
        a, e = (i * n) // parts, ((i + 1) * n) // parts
        own[i] = e - a
        if parts == 1:
            win[i] = n
        elif wrap:
            win[i] = e - a + 2 * k
        else:
            win[i] = min(n, e + k) - max(0, a - k)
    return win, own


def _windows(n: int, parts: int, k: int, wrap: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """(global indices of the window, owned mask) of each tile along an axis (see ``_axis``)."""
    b = (np.arange(parts + 1) * n) // parts
    out = []
    for a, e in zip(b[:-1], b[1:]):
        if parts == 1:
            pos = np.arange(n)
        elif wrap:
            pos = np.arange(a - k, e + k)
        else:
            pos = np.arange(max(0, a - k), min(n, e + k))
        out.append((pos % n, (pos >= a) & (pos < e)))
    return out


# ----------------------------------------------------------------------------------------- planner

@dataclass(frozen=True)
class _Search:
    """What the planner's fit checks and estimates need of the program and the chip (once per plan)."""

    M: int
    N: int
    wrap: tuple[bool, bool]
    words: tuple[int, int, int]      # cell_words of the program
    cell_cycles: int                 # cycles of one cell update, all layers
    layers: int
    ma: MicroArch
    mem: ChipMemory
    _stats: dict = dataclasses.field(default_factory=dict, repr=False)

    def stats(self, axis: int, parts: int, k: int) -> tuple[int, int, int, int] | None:
        """(longest window, sum of the windows, widest stripe, sum of the widest stripes) of
        ``parts`` tiles along ``axis`` with halo k; None when the split is impossible (more parts
        than cells, or a wrapped window longer than the axis)."""
        key = (axis, parts, k)
        if key not in self._stats:
            n, wrap = (self.M, self.N)[axis], self.wrap[axis]
            out = None
            if parts <= n:
                win, _ = _axis(n, parts, k, wrap)
                width = -(-win // self.ma.pes)
                if win.max() <= n:
                    out = (int(win.max()), int(win.sum()), int(width.max()), int(width.sum()))
            self._stats[key] = out
        return self._stats[key]

    def fits(self, rs: tuple, cs: tuple | None) -> tuple[bool, bool]:
        """(the state memory and line buffer hold the longest window, its templates fit too: one
        window's, or every window's at once) for the row and column statistics (``stats``)."""
        if cs is None:
            return False, False
        mem = self.mem
        fp = stripe_footprint(self.layers, self.ma.pes, rs[0], cs[2], self.words)
        state = fp.state <= mem.state_words_per_pe and fp.line_buffer <= mem.line_buffer_words_per_pe
        resident = rs[1] * cs[3] * self.words[2] <= mem.template_words_per_pe
        return state, state and (resident or fp.template <= mem.template_words_per_pe)

    def columns(self, k: int, rs: tuple, hint: int | None = None) -> int | None:
        """The fewest tile columns that fit with row statistics ``rs`` and halo k (None: none
        does). With more columns a window is narrower (its state and templates shrink) and the
        windows together longer: bisect the state, then the templates. ``hint``: the answer for
        the previous row count, tried first (with fewer, shorter rows it is usually the answer
        again: then two checks settle it instead of a bisection)."""
        def ok(nc: int) -> tuple[bool, bool]:
            return self.fits(rs, self.stats(1, nc, k))
        if hint is not None and hint > 1 and ok(hint)[1] and not ok(hint - 1)[1]:
            return hint
        if ok(1)[1]:
            return 1
        lo, hi = 2, self.N
        if hi < lo or not ok(hi)[0]:
            return None
        while lo < hi:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if ok(mid)[0] else (mid + 1, hi)
        if ok(lo)[1]:
            return lo
        if not ok(self.N)[1]:
            return None
        hi = self.N
        while lo < hi:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if ok(mid)[1] else (mid + 1, hi)
        return lo

    def estimate(self, k: int, nr: int, nc: int) -> float:
        """Cycles per step of the split (nr, nc) with halo k, every cell live, the whole program's
        taps: the tiles' loads, k steps (closed form) and write-backs over k."""
        ma, P = self.ma, self.ma.pes
        (rw, ro), (cw, co) = _axis(self.M, nr, k, self.wrap[0]), self._cols(nc, k)
        banked, rem, tmpl = self.words
        words = (P, banked, rem, tmpl, self.mem.template_words_per_pe)
        cycles = (ma.bus_latency_cycles, float(ma.bus_words_per_cycle), float(ma.halo_words_per_cycle), self.layers,
                  ma.pipeline_depth, ma.barrier_cycles, self.cell_cycles)
        return _estimate(rw, ro, cw, co, words, cycles, k)

    def _cols(self, nc: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``_axis`` of the column split (few distinct ones per plan: kept)."""
        key = ("cols", nc, k)
        if key not in self._stats:
            self._stats[key] = _axis(self.N, nc, k, self.wrap[1])
        return self._stats[key]


@njit(cache=True)
def _estimate(rw, ro, cw, co, words, cycles, k):
    """``_Search.estimate``'s sum over the tiles (window rows rw / owned rows ro by window columns
    cw / owned columns co); ``words`` (PEs, banked, other and template words per cell, template
    words per PE), ``cycles`` (bus latency, bus and halo words per cycle, layers, pipeline depth,
    barrier, cycles per cell update). Every term is a whole number, so the sum is exact in any order."""
    P, banked, rem, tmpl, template_words = words
    lat, wpc, halo_wpc, layers, depth, barrier, cell_cycles = cycles
    width = np.empty(cw.size, np.int64)
    wsum = 0
    for j in range(cw.size):
        width[j] = -(-cw[j] // P)
        wsum += width[j]
    resident = rw.sum() * wsum * tmpl <= template_words
    per_in = banked + rem + (0 if resident else tmpl)
    total = 0.0
    for i in range(rw.size):
        halo = math.ceil(2 * rw[i] * layers / halo_wpc) if P > 1 else 0.0
        for j in range(cw.size):
            bus = 2 * lat + math.ceil(rw[i] * cw[j] * per_in / wpc) + math.ceil(ro[i] * co[j] * (banked + rem) / wpc)
            step = halo + (depth - 1) + barrier + rw[i] * width[j] * cell_cycles
            total += bus + k * step
    return total / k


def _search(prog: Program, ma: MicroArch, mem: ChipMemory, rules: tuple[str, str]) -> _Search:
    """What the fit checks and estimates of ``prog`` on the chip need (``_Search``)."""
    M, N = prog.grid
    T = active_taps(prog)
    issue = -(-T // ma.multipliers_per_pe)
    cyc = np.maximum(issue, -(-T // ma.template_words_per_cycle)) if space_variant(prog) else issue
    return _Search(M, N, (rules[0] == "wrap", rules[1] == "wrap"), cell_words(prog), int(cyc.sum()), prog.n_layers,
                   ma, mem)


def _candidates(prog: Program, ma: MicroArch, mem: ChipMemory, rules: tuple[str, str],
                ks: range) -> list[tuple[float, int, int, int]]:
    """(estimated cycles per step, k, nr, nc) of the fitting splits: for each halo k and row count
    nr, the fewest tile columns that fit (more columns only add halo)."""
    M = prog.grid[0]
    se = _search(prog, ma, mem, rules)
    out = []
    for k in ks:
        nc = None
        for nr in range(1, M + 1):
            rs = se.stats(0, nr, k)
            nc = None if rs is None else se.columns(k, rs, nc)
            if nc is None:
                continue
            out.append((se.estimate(k, nr, nc), k, nr, nc))
            if nc == 1:
                break                           # more row tiles only add halo
    return out


def _build(prog: Program, ma: MicroArch, mem: ChipMemory, rules: tuple[str, str], k: int, nr: int,
           nc: int, need: Footprint) -> TilePlan | None:
    """The exact plan of one split, or None if one of its windows does not fit the memories."""
    M, N = prog.grid
    wrap = tuple(r == "wrap" for r in rules)
    rr, cr = rules          # at a halo edge any rule does (only the outer ring reads past it): the grid's own
    shells = []
    for ri, rm in _windows(M, nr, k, wrap[0]):
        for ci, cm in _windows(N, nc, k, wrap[1]):
            tp = window_program(prog, ri, ci, rr, cr)
            words = cell_words(tp)
            shells.append((ri, ci, np.flatnonzero((rm[:, None] & cm[None, :]).ravel()), tp, footprint(tp, ma),
                           int((~tp.fixed).sum()) * words[2], words))
    resident = sum(s[4].template for s in shells) <= mem.template_words_per_pe   # every PE, every tile
    tiles = []
    for ri, ci, own, tp, fp, tw, (banked, rem, _) in shells:
        if fp.state > mem.state_words_per_pe or fp.line_buffer > mem.line_buffer_words_per_pe or \
                not (resident or fp.template <= mem.template_words_per_pe):
            return None
        cells = (ri[:, None] * N + ci[None, :]).ravel()
        tiles.append(Tile(ri, ci, cells, own, tp, fp, tw, cells.size * (banked + rem) + (0 if resident else tw),
                          own.size * (banked + rem), step_cycles(tp, ma), np.argsort(cells)))
    owned = np.concatenate([t.owned for t in tiles])
    if owned.size != prog.n_cells or not (np.bincount(owned, minlength=prog.n_cells) == 1).all():
        raise RuntimeError("tiles do not partition the grid")
    return TilePlan(prog, ma, mem, k, (nr, nc), tuple(tiles), resident, need)


def plan(prog: Program, ma: MicroArch, memory: ChipMemory | None, halo: int | None = None,
         chip: str = "the chip") -> TilePlan | None:
    """How ``prog`` runs on a chip with micro-architecture ``ma`` and memories ``memory``: None when
    it fits (or the chip's memories are unbounded), else the fastest ``TilePlan`` (module
    docstring); ``halo`` fixes k. ValueError (one line naming the bound and the fix) when it
    cannot be tiled."""
    if memory is None:
        return None
    need = footprint(prog, ma)
    if memory.fits(need):
        return None
    return _plan(prog, ma, memory, halo, chip, need)


def refusal(prog: Program, ma: MicroArch, memory: ChipMemory | None, halo: int | None = None,
            chip: str = "the chip") -> str | None:
    """Why ``plan`` would refuse ``prog`` (its one line), or None, without searching: the net's
    checks, then the smallest windows (one cell per tile and halo, the split every other split's
    windows contain) against the memories. Where that split fits, ``plan`` finds the best."""
    if memory is None:
        return None
    need = footprint(prog, ma)
    if memory.fits(need):
        return None
    try:
        rules, ks = _checks(prog, memory, halo, chip, need)
    except ValueError as exc:
        return str(exc)
    M, N = prog.grid
    se = _search(prog, ma, memory, rules)
    if not se.fits(se.stats(0, M, ks[0]), se.stats(1, N, ks[0]))[1]:
        return _no_window(prog, memory, chip, need, ks)
    return None


def _checks(prog: Program, memory: ChipMemory, halo: int | None, chip: str,
            need: Footprint) -> tuple[tuple[str, str], range]:
    """(the grid's boundary rules, the halos to try) of a program that exceeds the memories, or
    ValueError (one line) when it cannot be tiled at all."""
    why = f"{chip}: {'; '.join(memory.overflow(need))}"
    fix = "or a chip with larger memories (its YAML's memory section)"
    if prog.grid is None:
        raise ValueError(f"{why}, and a general mesh cannot be tiled (halos follow grid rows and columns); "
                         f"use a grid net {fix}")
    bnd = grid_boundary(prog.nbr, prog.grid)
    if bnd is None:
        raise ValueError(f"{why}, and the grid's neighbour table follows no per-axis boundary rule, so it cannot "
                         f"be tiled; rebuild the net as a plain grid {fix}")
    if prog.datapath.dither:
        raise ValueError(f"{why}, and dithered rounding draws each offset from the cell's index in the whole net, "
                         f"which a tile does not have; use noise_shaping error_feedback or none, {fix}")
    if halo is not None and not (isinstance(halo, int) and 1 <= halo <= max(prog.grid)):
        raise ValueError(f"halo {halo!r}: expected a whole number of cells from 1 to {max(prog.grid)} "
                         "(one per step of a round; 3 x 3 taps)")
    ks = range(halo, halo + 1) if halo is not None else range(1, K_MAX + 1)
    return (bnd["rows"], bnd["cols"]), ks


def _no_window(prog: Program, memory: ChipMemory, chip: str, need: Footprint, ks: range) -> str:
    return (f"{chip}: {'; '.join(memory.overflow(need))}, and no window of the {prog.n_layers}-layer net fits "
            f"these memories with a halo of {ks[0]} to {ks[-1]} cells; use a chip with larger memories "
            "(its YAML's memory section)")


@lru_cache(maxsize=4)      # a plan holds its windows' programs: 110 MiB for a 200 x 200 net
def _plan(prog: Program, ma: MicroArch, memory: ChipMemory, halo: int | None, chip: str,
          need: Footprint) -> TilePlan:
    rules, ks = _checks(prog, memory, halo, chip, need)
    cands = sorted(_candidates(prog, ma, memory, rules, ks))
    best, built = None, 0
    for _, k, nr, nc in cands:
        p = _build(prog, ma, memory, rules, k, nr, nc, need)
        if p is None:
            continue
        built += 1
        if best is None or p.cycles_per_step < best.cycles_per_step:
            best = p
        if built == EXACT_CANDIDATES:
            break
    if best is None:
        raise ValueError(_no_window(prog, memory, chip, need, ks))
    return best


# ------------------------------------------------------------------------------------- run engines

class _Tiled:
    """What both tiled engines share: the plan, the per-tile engines, loads and traces per tile."""

    def __init__(self, plan_: TilePlan, engine_of: Callable[[Program], object]) -> None:
        self.plan = plan_
        self.prog = plan_.prog
        self.engines = [engine_of(t.prog) for t in plan_.tiles]
        self.rounds = 0                 # rounds run

    def report(self) -> dict:
        """The plan's summary plus what the run moved: rounds and host-bus words (templates
        loaded once included)."""
        return {**self.plan.summary(), **self.plan.moved(self.rounds)}

    def _book_round(self) -> None:
        self.rounds += 1

    def _loads(self, tile: Tile, lc: np.ndarray, lw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The loads of ``lc`` (global cells) that act on the tile's window, in window indices."""
        loc = tile.local(lc) if lc.size else lc
        hit = loc >= 0
        return loc[hit], np.ascontiguousarray(lw[:, hit])

    @staticmethod
    def _trace_rows(k0: int, a: int, b: int, every: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows of the call's trace, steps into the round after which they are taken) of round [a, b)."""
        if every <= 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        s = np.arange(a + 1, b + 1)
        s = s[(s - k0) % every == 0]
        return (s - k0) // every - 1, s - a - 1

    @staticmethod
    def _write_back(state, st, tile: Tile) -> np.ndarray:
        """Copy the tile's owned cells (words, remainders, events) from its window state ``st`` into
        the whole ``state``; returns their event counts."""
        own, owned = tile.own, tile.owned
        state.x[:, owned] = st.x[:, own]
        state.w[:, owned] = st.w[:, own]
        state.e[:, :, owned] = st.e[:, :, own]
        got = st.events_per_cell[own]
        state.events_per_cell[owned] += got
        return got

    @staticmethod
    def _put_trace(tu: np.ndarray, tw: np.ndarray, rows: np.ndarray, pos: np.ndarray, at: np.ndarray,
                   ru: np.ndarray, rw: np.ndarray) -> None:
        """Write a tile's trace rows ``at`` of its traced cells into the call's trace at ``rows``, ``pos``."""
        if rows.size and pos.size:
            tu[rows[:, None], :, pos[None, :]] = np.moveaxis(ru[at], 1, 2)
            tw[rows[:, None], :, pos[None, :]] = np.moveaxis(rw[at], 1, 2)

    def _traced(self, tile: Tile, tc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions in ``tc``, window indices) of the traced cells this tile owns."""
        if not tc.size:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        loc = tile.local(tc)
        mine = np.isin(loc, tile.own)
        return np.flatnonzero(mine), loc[mine]


class TiledModel(_Tiled):
    """The fixed-point model of a tiled program: ``engine_of(window program)`` (the fixed level's
    back end) runs each tile; the interface and the words of ``FixedModel``."""

    def left_out(self) -> list[str]:
        """What the run leaves out: the back ends' lists of every tile, each line once."""
        return list(dict.fromkeys(f"tiles: {line}" for eng in self.engines for line in eng.left_out()))

    def initial(self, x0: np.ndarray | None = None, w0: np.ndarray | None = None) -> FixedState:
        """State words of the whole grid at rest (zeros) or given raw words."""
        L, n = self.prog.n_layers, self.prog.n_cells
        x = np.zeros((L, n), np.int64) if x0 is None else np.array(x0, dtype=np.int64).reshape(L, n)
        w = np.zeros((L, n), np.int64) if w0 is None else np.array(w0, dtype=np.int64).reshape(L, n)
        return FixedState(x, w, 0, np.zeros(n, np.int64), [], e=np.zeros((2, L, n), np.int64))

    def advance(self, state: FixedState, steps: int, load_cells: np.ndarray | None = None,
                load_words: np.ndarray | None = None, trace_every: int = 0,
                trace_cells: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Run ``steps`` steps in place, round by round, tile by tile (``FixedModel.advance``'s
        interface). A round's events are booked on its last step (per cell they are exact)."""
        L, k0 = self.prog.n_layers, state.steps
        lc, lw = load_arrays(load_cells, load_words, steps, L, self.prog.n_cells)
        tc, tu, tw = trace_buffers(trace_cells, trace_every, steps, L)
        ev = np.zeros(steps, np.int64)
        for a, b in self.plan.rounds(k0, steps):
            self._book_round()
            old = (state.x.copy(), state.w.copy(), state.e.copy())
            rows, at = self._trace_rows(k0, a, b, trace_every)
            for tile, eng in zip(self.plan.tiles, self.engines):
                c = tile.cells
                st = FixedState(old[0][:, c], old[1][:, c], a, np.zeros(c.size, np.int64), None,
                                e=old[2][:, :, c])
                llc, llw = self._loads(tile, lc, lw[a - k0:b - k0])
                pos, loc = self._traced(tile, tc)
                ru, rw_ = eng.advance(st, b - a, llc, llw, 1 if rows.size and pos.size else 0, loc)
                ev[b - k0 - 1] += int(self._write_back(state, st, tile).sum())
                self._put_trace(tu, tw, rows, pos, at, ru, rw_)
        state.book(steps, ev)
        return tu, tw


class TiledCycleModel(_Tiled):
    """The cycle model of a tiled program: one ``CycleModel`` per tile on the chip's
    micro-architecture; per step, the records of every tile's step summed, the round's loads on
    its first step and its write-backs on its last (``host_io``, ``host_words`` and ``total``)."""

    def __init__(self, plan_: TilePlan) -> None:
        super().__init__(plan_, lambda p: CycleModel(p, plan_.ma))
        self.ma = plan_.ma

    def initial(self, x0: np.ndarray | None = None, w0: np.ndarray | None = None) -> CycleState:
        """Chip state of the whole grid at rest or from raw words."""
        return CycleModel.initial(self, x0, w0)

    def pruning_report(self, state: CycleState | None = None) -> dict:
        """The pruning report of the untiled program (``CycleModel.pruning_report``)."""
        return CycleModel(self.prog, self.ma).pruning_report(state)

    def interpret(self, *args, **kwargs) -> CycleTrace:
        """Not for tiled programs (the stepped interpreter runs one untiled array)."""
        raise ValueError("the stepped interpreter runs untiled programs; this one runs in tiles: use the "
                         "compiled path")

    def advance(self, state: CycleState, steps: int, load_cells: np.ndarray | None = None,
                load_words: np.ndarray | None = None, record_states: bool = False, trace_every: int = 0,
                trace_cells: np.ndarray | None = None) -> CycleTrace:
        """Run ``steps`` steps in place, round by round, tile by tile (``CycleModel.advance``'s
        interface without ``record_states``). A tile's input memory starts each round empty, so the
        host writes its force words on the round's first step (then whenever they change)."""
        if record_states:
            raise ValueError("record_states: a tiled run keeps the whole state only between rounds")
        L, n, k0, ma = self.prog.n_layers, self.prog.n_cells, state.steps, self.ma
        lc, lw = load_arrays(load_cells, load_words, steps, L, n)
        tc, tu, tw = trace_buffers(trace_cells, trace_every, steps, L)
        rec = np.zeros((steps, len(FIELDS)), np.int64)
        for a, b in self.plan.rounds(k0, steps):
            self._book_round()
            old = (state.x.copy(), state.w.copy(), state.e.copy())
            rows, at = self._trace_rows(k0, a, b, trace_every)
            for tile, cm in zip(self.plan.tiles, self.engines):
                c = tile.cells
                st = CycleState(old[0][:, c], old[1][:, c], np.zeros((L, c.size), np.int64), None, a,
                                np.zeros(c.size, np.int64), [], old[2][:, :, c])
                llc, llw = self._loads(tile, lc, lw[a - k0:b - k0])
                pos, loc = self._traced(tile, tc)
                tr = cm.advance(st, b - a, llc, llw, trace_every=1 if rows.size and pos.size else 0, trace_cells=loc)
                got = self._write_back(state, st, tile)
                part = tr.rec.copy()
                part[:, _E] = 0
                part[-1, _E] = int(got.sum())
                load, back = bus_cycles(ma, tile.words_in), bus_cycles(ma, tile.words_out)
                part[0, [_H, _T]] += load
                part[-1, [_H, _T]] += back
                part[0, _W] += tile.words_in
                part[-1, _W] += tile.words_out
                rec[a - k0:b - k0] += part
                self._put_trace(tu, tw, rows, pos, at, tr.trace_u, tr.trace_w)
        state.steps += steps
        state.events_per_step.extend(rec[:, _E].tolist())
        return CycleTrace(rec, ma.clock_hz, ma.pes, ma.multipliers_per_pe, None, None, tu, tw)
