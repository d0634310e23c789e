"""The static schedule of the reference micro-architecture for one program (docs/microarch.md).

Both run paths of the cycle model (the stepped interpreter in ``cnn_array.cycle.system`` and the
compiled walk in ``cnn_array.cycle.compiled``) execute this one schedule:

- the tap program of each layer p: the T_p taps a (cell, layer) update issues, in issue order
  (self tap, input tap, then (q, s) with q ascending, s ascending). Pruned: only taps
  non-zero for some cell; unpruned: self + input + all 9 L slots, zero or not;
- the coefficient words the taps multiply: streamed per cell from template memory when the
  program is space-variant, held in registers otherwise (the input coefficient b_i then comes
  from the input memory next to the force word F);
- each PE's column stripe and the cells it sweeps (row by row, columns ascending; fixed cells
  left out when pruned, swept but not written back when unpruned);
- the halo routes (which ghost column each PE receives, over which link) and the fixed phase
  lengths (halo, pipeline fill, barrier) and host bus timing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cnn_array.microarch import MicroArch, bus_cycles, space_variant
from templates.datapath import Datapath
from templates.program import Program, taps_used

__all__ = ["build_schedule", "GRID_SLOTS", "macs_per_step", "Schedule", "TAP_INPUT", "TAP_NBR", "TAP_SELF",
           "template_words"]

TAP_SELF, TAP_INPUT, TAP_NBR = 0, 1, 2
GRID_SLOTS = 9


@dataclass(frozen=True, eq=False)
class Schedule:
    """What a step does, cycle by cycle, for ``prog`` on ``ma`` (arrays are int64 unless noted)."""

    prog: Program
    ma: MicroArch
    pruned: bool
    rows: int                      # M
    cols: int                      # N
    dp: Datapath                   # the program's chip arithmetic (kind, modes, shifts, word ranges)
    second_order: bool
    n_taps: np.ndarray             # (L,) T_p
    tap_kind: np.ndarray           # (L, Tmax) TAP_SELF / TAP_INPUT / TAP_NBR (padding -1)
    tap_q: np.ndarray              # (L, Tmax) source layer of a neighbour tap
    tap_s: np.ndarray              # (L, Tmax) slot of a neighbour tap (offset (s//3-1, s%3-1))
    streamed: bool                 # coefficients stream from template memory (space-variant program)
    coef_words: np.ndarray         # (n or 1, L, Tmax) coefficient word of each tap (per cell if streamed)
    stripes: np.ndarray            # (P, 2) column stripe [c0, c1) of each PE
    pe_ptr: np.ndarray             # (P + 1,) CSR over pe_cell
    pe_cell: np.ndarray            # cells each PE sweeps, in sweep order
    ghosts: tuple                  # per PE: ((side, column, link), ...) ghost columns it receives
    halo_cycles: int
    fill_cycles: int               # D - 1

    @property
    def n_layers(self) -> int:
        """L."""
        return self.prog.n_layers

    @property
    def n_cells(self) -> int:
        """M N."""
        return self.prog.n_cells

    def cell_cycles(self) -> np.ndarray:
        """(L,) cycles of one (cell, layer) update: max(ceil(T/K), ceil(T/W)) streamed, ceil(T/K) not."""
        K, W = self.ma.multipliers_per_pe, self.ma.template_words_per_cycle
        issue = -(-self.n_taps // K)
        return np.maximum(issue, -(-self.n_taps // W)) if self.streamed else issue

    def host_cycles(self, words: int) -> int:
        """Cycles of a host bus transfer of ``words`` words (0 words: no transfer)."""
        return bus_cycles(self.ma, words)


def _tap_program(prog: Program, pruned: bool) -> list[list[tuple[int, int, int]]]:
    """Per layer, the (kind, q, s) taps in issue order."""
    L = prog.n_layers
    second = prog.kind == "second_order"
    has_input = second and (not pruned or bool((prog.input_coef != 0).any()))
    used = np.ones((L, L, GRID_SLOTS), bool) if not pruned else taps_used(prog)
    out = []
    for p in range(L):
        taps = []
        if not pruned or (prog.self_coef[p] != 0).any():
            taps.append((TAP_SELF, 0, 0))
        if has_input:
            taps.append((TAP_INPUT, 0, 0))
        taps += [(TAP_NBR, q, s) for q in range(L) for s in range(GRID_SLOTS) if used[p, q, s]]
        out.append(taps)
    return out


def _check_grid(prog: Program) -> None:
    """Every present tap must read a cell within one row and one column (mod M, N): a 3 x 3 grid program."""
    if prog.grid is None:
        raise ValueError("the reference micro-architecture maps grid nets only; a general mesh needs the "
                         "neighbour-table mode (not modelled in cycles)")
    rows, cols = prog.grid
    if prog.nbr.shape != (rows * cols, GRID_SLOTS):
        raise ValueError(f"grid program has a tap table of shape {prog.nbr.shape}, expected "
                         f"({rows * cols}, {GRID_SLOTS}); rebuild the program from a grid net")
    r, c = np.divmod(np.arange(rows * cols), cols)
    rr, cc = np.divmod(np.maximum(prog.nbr, 0), cols)
    dr = (rr - r[:, None]) % rows
    dc = (cc - c[:, None]) % cols
    near = np.isin(dr, (0, 1, rows - 1)) & np.isin(dc, (0, 1, cols - 1))
    bad = np.argwhere((prog.nbr >= 0) & ~near)
    if bad.size:
        i, s = (int(v) for v in bad[0])
        raise ValueError(f"grid program: cell {i} tap slot {s} reads cell {int(prog.nbr[i, s])}, more than one "
                         "row or column away; the micro-architecture's line buffers hold 3 x 3 neighbourhoods only")


def _coef_words(prog: Program, taps: list, streamed: bool, tmax: int) -> np.ndarray:
    """Coefficient word of every tap: per cell (template memory) or one row (coefficient registers)."""
    L, n = prog.n_layers, prog.n_cells
    words = np.zeros((n, L, tmax), np.int64)
    for p, tp in enumerate(taps):
        for t, (k, q, s) in enumerate(tp):
            if k == TAP_SELF:
                words[:, p, t] = prog.self_coef[p]
            elif k == TAP_INPUT:
                words[:, p, t] = prog.input_coef
            else:
                words[:, p, t] = prog.coef[p, q, :, s]
    if streamed:
        return words
    # registers: one word per tap, valid for every cell where the tap is present (checked, so a
    # register-mode run can never multiply a word that differs from the cell's own coefficient)
    present = np.ones((n, L, tmax), bool)
    for p, tp in enumerate(taps):
        for t, (k, _, s) in enumerate(tp):
            if k == TAP_NBR:
                present[:, p, t] = prog.nbr[:, s] >= 0
            elif k == TAP_INPUT:
                present[:, p, t] = False          # b_i comes from the input memory
    first = np.argmax(present, axis=0)            # (L, tmax) first cell where each tap is present
    reg = np.take_along_axis(words, first[None], axis=0)
    if ((words != reg) & present).any():
        raise RuntimeError("space-invariant program with differing tap words; coefficient registers cannot hold it")
    return reg


def build_schedule(prog: Program, ma: MicroArch, pruned: bool = True) -> Schedule:
    """Schedule of ``prog`` (a grid program) on ``ma``; ``pruned=False`` gives the baseline that multiplies every tap slot."""
    _check_grid(prog)
    rows, cols = prog.grid
    L, P = prog.n_layers, ma.pes
    taps = _tap_program(prog, pruned)
    n_taps = np.array([len(t) for t in taps], np.int64)
    empty = np.flatnonzero(n_taps == 0)
    if empty.size and not prog.fixed.all():
        raise ValueError(f"layer {int(empty[0])} has no non-zero tap, self or input coefficient; a (cell, layer) "
                         "update of the micro-architecture needs at least one multiply (docs/microarch.md)")
    tmax = max(1, int(n_taps.max()))
    kind = np.full((L, tmax), -1, np.int64)
    tq = np.zeros((L, tmax), np.int64)
    ts = np.zeros((L, tmax), np.int64)
    for p, tp in enumerate(taps):
        for t, (k, q, s) in enumerate(tp):
            kind[p, t], tq[p, t], ts[p, t] = k, q, s
    streamed = space_variant(prog)
    stripes = np.array([((k * cols) // P, ((k + 1) * cols) // P) for k in range(P)], np.int64)
    sweep = []
    live = ~prog.fixed.reshape(rows, cols)
    for c0, c1 in stripes:
        rr, cc = np.meshgrid(np.arange(rows), np.arange(c0, c1), indexing="ij")
        keep = live[rr, cc] if pruned else np.ones(rr.shape, bool)
        sweep.append((rr * cols + cc)[keep])
    pe_ptr = np.concatenate([[0], np.cumsum([s.size for s in sweep])]).astype(np.int64)
    return Schedule(
        prog=prog, ma=ma, pruned=pruned, rows=rows, cols=cols, dp=prog.datapath,
        second_order=prog.kind == "second_order", n_taps=n_taps, tap_kind=kind, tap_q=tq, tap_s=ts,
        streamed=streamed, coef_words=_coef_words(prog, taps, streamed, tmax), stripes=stripes, pe_ptr=pe_ptr,
        pe_cell=np.concatenate(sweep).astype(np.int64) if sweep else np.zeros(0, np.int64),
        ghosts=_ghost_routes(prog, stripes, P),
        halo_cycles=math.ceil(2 * rows * L / ma.halo_words_per_cycle) if P > 1 else 0,
        fill_cycles=ma.pipeline_depth - 1)


def _ghost_routes(prog: Program, stripes: np.ndarray, P: int) -> tuple:
    """Per PE, the ghost columns it needs and the link they arrive on.

    PE k's left ghost column c0 - 1 (mod N) arrives on link (k - 1) mod P, its right ghost column
    c1 (mod N) on link k; link k joins PE k and PE (k + 1) mod P. A ghost column is needed when a
    present tap of a cell in the stripe reads it.
    """
    rows, cols = prog.grid
    src_col = np.where(prog.nbr >= 0, prog.nbr % cols, -1)
    own_col = np.arange(rows * cols) % cols
    out = []
    for k, (c0, c1) in enumerate(stripes):
        mine = (own_col >= c0) & (own_col < c1)
        need = set(np.unique(src_col[mine]).tolist()) - {-1} - set(range(c0, c1))
        routes = []
        for side, col, link in (("left", (c0 - 1) % cols, (k - 1) % P), ("right", c1 % cols, k)):
            if col in need:
                routes.append((side, int(col), int(link)))
                need.discard(col)
        if need:
            raise RuntimeError(f"PE {k} needs columns {sorted(need)} beyond its ghost columns")
        out.append(tuple(routes))
    return tuple(out)


def macs_per_step(s: Schedule) -> int:
    """Multiplies all PEs issue per step: swept cells x sum_p T_p."""
    return int(s.pe_ptr[-1]) * int(s.n_taps.sum())


def template_words(s: Schedule) -> int:
    """Coefficient words held: per swept cell and tap when streamed, one per tap in registers."""
    return (int(s.pe_ptr[-1]) if s.streamed else 1) * int(s.n_taps.sum())
