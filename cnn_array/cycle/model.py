"""The cycle model's public face: ``CycleModel`` (two run paths over one schedule) and its trace.

``CycleModel(prog, ma).advance(...)`` runs the compiled path, ``.interpret(...)`` the stepped
interpreter (optionally writing a VCD). Both take and update the same ``CycleState`` and return a
``CycleTrace``: per step the cycle record (``FIELDS``: total, compute, template_stall, fill,
halo, barrier, host_io, imbalance, macs, host_words, events) and, when asked, the state words
after the step.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cnn_array.cycle.compiled import FIELDS, walker
from cnn_array.cycle.schedule import TAP_INPUT, Schedule, build_schedule, macs_per_step, template_words
from cnn_array.cycle.system import interpret
from cnn_array.cycle.trace import CycleTrace
from cnn_array.microarch import MicroArch
from cnn_array.models.fixed import load_arrays, trace_buffers
from templates.program import Program

__all__ = ["CycleModel", "CycleState"]


@dataclass
class CycleState:
    """Chip state between calls: state words, input memory, host's last force words, event counters.

    x (u or x) and w (L, n) int64 raw words; force (L, n) the input memory (force words F);
    last_words (n_loads, L) the force words the host wrote last (zeros before the first write).
    """

    x: np.ndarray
    w: np.ndarray
    force: np.ndarray
    last_words: np.ndarray | None = None
    steps: int = 0
    events_per_cell: np.ndarray | None = None
    events_per_step: list = field(default_factory=list)
    e: np.ndarray | None = None          # (2, L, n) error-feedback remainders (zeros without it)

    def __post_init__(self) -> None:
        if self.e is None:
            self.e = np.zeros((2,) + self.x.shape, np.int64)


class CycleModel:
    """Cycle-level model of ``prog`` on the reference micro-architecture ``ma`` (docs/cycle_model.md)."""

    def __init__(self, prog: Program, ma: MicroArch, pruned: bool = True):
        self.prog = prog
        self.ma = ma
        self.schedule: Schedule = build_schedule(prog, ma, pruned)
        s = self.schedule
        self._sched = (s.n_taps, s.tap_kind, s.tap_q, s.tap_s, prog.nbr, prog.fixed, s.pe_ptr, s.pe_cell)

    def initial(self, x0: np.ndarray | None = None, w0: np.ndarray | None = None) -> CycleState:
        """State at rest (zeros) or given raw words; empty input memory."""
        L, n = self.prog.n_layers, self.prog.n_cells
        x = np.zeros((L, n), np.int64) if x0 is None else np.array(x0, dtype=np.int64).reshape(L, n)
        w = np.zeros((L, n), np.int64) if w0 is None else np.array(w0, dtype=np.int64).reshape(L, n)
        return CycleState(x, w, np.zeros((L, n), np.int64), None, 0, np.zeros(n, np.int64), [])

    def force_words(self, forces: np.ndarray) -> np.ndarray:
        """Quantize forces (..., L) in newtons into input words (``Program.force_words``)."""
        return self.prog.force_words(forces)

    def _loads(self, state: CycleState, steps: int, load_cells, load_words) -> tuple[np.ndarray, np.ndarray]:
        """Validated (cells, words) of a call, the host's view of the input memory set up.

        A call's forces act on its cells only: a cell whose input word is non-zero from earlier
        calls and is not listed now is written back to zero (it joins this call's writes with zero
        words). ``state.last_words`` is what the input memory holds at the listed cells, so the host
        writes a step's words exactly when one of them differs from the memory.
        """
        L = self.prog.n_layers
        lc, lw = load_arrays(load_cells, load_words, steps, L, self.prog.n_cells)
        stale = np.setdiff1d(np.flatnonzero(state.force.any(axis=0)), lc)
        if stale.size:
            lc = np.concatenate([lc, stale])
            lw = np.concatenate([lw, np.zeros((steps, stale.size, L), np.int64)], axis=1)
        state.last_words = np.ascontiguousarray(state.force[:, lc].T)
        return lc, np.ascontiguousarray(lw)

    def advance(self, state: CycleState, steps: int, load_cells: np.ndarray | None = None,
                load_words: np.ndarray | None = None, record_states: bool = False, trace_every: int = 0,
                trace_cells: np.ndarray | None = None) -> CycleTrace:
        """Run ``steps`` steps on the compiled path, in place on ``state``.

        ``load_words`` (steps, n_loads, L) raw force words for ``load_cells``. ``record_states``
        keeps x and w after every step; ``trace_every``/``trace_cells`` sample a few cells instead.
        """
        s, p, ma = self.schedule, self.prog, self.ma
        lc, lw = self._loads(state, steps, load_cells, load_words)
        L, n = p.n_layers, p.n_cells
        tc, tu, tw = trace_buffers(trace_cells, trace_every, steps, L)
        rec = np.zeros((steps, len(FIELDS)), np.int64)
        rx = np.zeros((steps if record_states else 0, L, n), np.int64)
        rw = np.zeros_like(rx)
        walker(s.dp, int(ma.multipliers_per_pe), int(ma.template_words_per_cycle), bool(s.streamed))(
            steps, int(state.steps), self._sched, (s.coef_words, p.input_coef, p.bias),
            (state.x, state.w, state.force, state.last_words, state.e),
            (lc, lw), (s.halo_cycles, s.fill_cycles, ma.barrier_cycles, ma.bus_latency_cycles,
                       float(ma.bus_words_per_cycle)),
            (rec, rx, rw), (int(trace_every), tc, tu, tw), state.events_per_cell)
        state.steps += steps
        state.events_per_step.extend(rec[:, FIELDS.index("events")].tolist())
        return CycleTrace(rec, ma.clock_hz, ma.pes, ma.multipliers_per_pe,
                          rx if record_states else None, rw if record_states else None, tu, tw)

    def interpret(self, state: CycleState, steps: int, load_cells: np.ndarray | None = None,
                  load_words: np.ndarray | None = None, vcd: str | None = None,
                  record_states: bool = True) -> CycleTrace:
        """Run ``steps`` steps on the stepped interpreter (clock by clock), optionally writing a VCD."""
        lc, lw = self._loads(state, steps, load_cells, load_words)
        return interpret(self.schedule, state, steps, lc, lw, vcd=vcd, record_states=record_states)

    def pruning_report(self, state: CycleState | None = None, load_cells: np.ndarray | None = None,
                       load_words: np.ndarray | None = None) -> dict:
        """What pruning (zero taps, fixed cells) saved, measured: one step of the pruned and of the unpruned schedule.

        Both run from a copy of ``state`` (default: at rest) with the same host traffic
        (``load_words`` (1, n_loads, L)); their state words must agree bit for bit (checked).
        """
        other = CycleModel(self.prog, self.ma, pruned=not self.schedule.pruned)
        pr, un = (self, other) if self.schedule.pruned else (other, self)
        out = []
        for m in (pr, un):
            st = m.initial() if state is None else CycleState(state.x.copy(), state.w.copy(), state.force.copy(),
                                                              None if state.last_words is None else
                                                              state.last_words.copy(), 0,
                                                              np.zeros(self.prog.n_cells, np.int64), [],
                                                              state.e.copy())
            tr = m.advance(st, 1, load_cells, load_words)
            out.append((tr, st))
        (ta, sa), (tb, sb) = out
        if not (np.array_equal(sa.x, sb.x) and np.array_equal(sa.w, sb.w) and np.array_equal(sa.e, sb.e)):
            raise RuntimeError("pruned and unpruned schedules gave different state words")
        a, b = pr.schedule, un.schedule
        bits = self.prog.formats.coef.word_bits
        wa, wb = template_words(a), template_words(b)
        left = [f"{int((b.n_taps - a.n_taps).sum())} of {int(b.n_taps.sum())} taps per cell update (summed over "
                "layers) are zero for every cell: not issued, no multiply, no template word",
                f"{int(self.prog.fixed.sum())} fixed cells skipped (0 cycles)"]
        if a.second_order and not (a.tap_kind == TAP_INPUT).any():
            left.append("no input path (b = 0 everywhere)")
        return {"cycles_per_step": int(ta["total"][0]), "cycles_per_step_unpruned": int(tb["total"][0]),
                "cycles_saved_per_step": int(tb["total"][0] - ta["total"][0]),
                "macs_per_step": macs_per_step(a), "macs_per_step_unpruned": macs_per_step(b),
                "macs_saved_per_step": macs_per_step(b) - macs_per_step(a),
                "multiplier_lanes_one_cycle": int(a.n_taps.max()),
                "multiplier_lanes_one_cycle_unpruned": int(b.n_taps.max()),
                "template_words": wa, "template_words_unpruned": wb, "template_bits_saved": (wb - wa) * bits,
                "coefficients": "template memory (space-variant)" if a.streamed else "registers (space-invariant)",
                "left_out": left}
