"""The chip around the PEs, and the stepped interpreter that clocks it (docs/cycle_model.md).

- ``Controller``: the step FSM HOST_IN -> HALO -> COMPUTE -> BARRIER (phases of zero length are
  skipped), the bank select swapped at the end of every step, and the phase performance counters.
- ``HostBus``: writes the host's force words into the input memory; word m (1-based) of a
  transfer of F words lands in cycle ``latency + ceil(m / words_per_cycle) - 1`` of HOST_IN.
- ``Halo``: during HALO each link moves ``halo_words_per_cycle`` words per cycle from the owners'
  boundary columns into the neighbours' ghost columns (link k joins PE k and PE k + 1 mod P).
- ``InputMemory``: force words F (L, n), written by the host bus, and input coefficients b (n).
- ``Chip``: the module tree (``ctl``, ``bus``, ``halo``, ``inmem``, ``pe0`` ...).

``interpret`` is the testbench: it posts the host's writes (the n_loads x L force words of every
step in which one of them changed), clocks the chip step by step, reads the performance counters
and (backdoor, no cycles) the state banks after every step.
"""
from __future__ import annotations

import math

import numpy as np

from cnn_array.cycle.compiled import FIELDS
from cnn_array.cycle.datapath import COMPUTE, PE
from cnn_array.cycle.hdl import Module, Simulator
from cnn_array.cycle.schedule import Schedule
from cnn_array.cycle.trace import CycleTrace
from cnn_array.cycle.vcd import VcdWriter
from templates.atomic import atomic_path

__all__ = ["BARRIER", "Chip", "Controller", "DONE", "HALO", "Halo", "HOST_IN", "host_writes", "HostBus",
           "InputMemory", "interpret", "PHASES"]

DONE, HOST_IN, HALO, BARRIER = 0, 1, 2, 4
PHASES = {HOST_IN: "host", HALO: "halo", COMPUTE: "compute", BARRIER: "barrier"}


class InputMemory(Module):
    """Force words F (L, n) and input coefficients b (n)."""

    def __init__(self, s: Schedule):
        super().__init__("inmem")
        self.force = self.mem("force_mem", (s.n_layers, s.n_cells))
        self.b = self.mem("b_mem", (s.n_cells,))
        self.b.data[:] = s.prog.input_coef


class HostBus(Module):
    """Host-to-chip bus: latency, then ``words_per_cycle`` words per cycle (may be fractional)."""

    def __init__(self, s: Schedule, chip: Chip, writes: list):
        super().__init__("bus")
        self.s, self.chip, self.writes = s, chip, writes
        self.we = self.wire("bus_we", 1)
        self.addr = self.wire("bus_addr", 32)
        self.data = self.wire("bus_data", 64)
        self.words = self.reg("bus_words", 32)

    def length(self, step: int) -> int:
        """Cycles of the HOST_IN phase of ``step``."""
        return self.s.host_cycles(len(self.writes[step])) if step < len(self.writes) else 0

    def comb(self) -> None:
        ctl = self.chip.ctl
        if ctl.state.q != HOST_IN:
            self.words.d = 0
            return
        c = ctl.cycle.q
        ma = self.s.ma
        got = self.words.q
        for m, (layer, cell, word) in enumerate(self.writes[ctl.step.q][got:], start=got + 1):
            if ma.bus_latency_cycles + math.ceil(m / ma.bus_words_per_cycle) - 1 != c:
                break
            self.chip.inmem.force.write((layer, cell), word)
            self.we.v, self.addr.v, self.data.v = 1, layer * self.s.n_cells + cell, word
            got = m
        self.words.d = got


class Halo(Module):
    """Boundary-column exchange between neighbouring PEs over P links of Hw words per cycle each."""

    def __init__(self, s: Schedule, pes: list[PE], chip: Chip):
        super().__init__("halo")
        self.s, self.pes, self.chip = s, pes, chip
        owner = np.zeros(s.cols, np.int64)
        for k, (c0, c1) in enumerate(s.stripes):
            owner[c0:c1] = k
        self.links = [[] for _ in range(s.ma.pes)]
        for k, routes in enumerate(s.ghosts):
            for _, col, link in routes:
                src = pes[int(owner[col])]
                for layer in range(s.n_layers):
                    for row in range(s.rows):
                        self.links[link].append((k, layer, row, pes[k].lcol(col), src, src.lcol(col)))
        cap = 2 * s.rows * s.n_layers
        if any(len(q) > cap for q in self.links):
            raise RuntimeError(f"a halo link carries more than 2 M L = {cap} words")
        self.moved = self.wire("halo_words", 16)

    def comb(self) -> None:
        ctl = self.chip.ctl
        if ctl.state.q != HALO:
            return
        hw = self.s.ma.halo_words_per_cycle
        c, rsel = ctl.cycle.q, ctl.bank_sel.q
        n = 0
        for q in self.links:
            for dst, layer, row, dcol, src, scol in q[c * hw:(c + 1) * hw]:
                self.pes[dst].x_bank.write((rsel, layer, row, dcol), src.x_bank.read((rsel, layer, row, scol)))
                n += 1
        self.moved.v = n


class Controller(Module):
    """Step FSM and bank select; latches the finished step's phase lengths into ``rep_*``."""

    def __init__(self, s: Schedule, chip: Chip, steps: int):
        super().__init__("ctl")
        self.s, self.chip, self.steps = s, chip, steps
        self.state = self.reg("ctl_state", 3)
        self.cycle = self.reg("ctl_cycle", 32)
        self.drain = self.reg("ctl_drain", 8)
        self.step = self.reg("ctl_step", 32)
        self.bank_sel = self.reg("bank_sel", 1)
        self.perf = {ph: self.reg(f"perf_{nm}", 32) for ph, nm in PHASES.items()}
        self.rep = {ph: self.reg(f"rep_{nm}", 32) for ph, nm in PHASES.items()}

    def first_phase(self, step: int) -> int:
        """First non-empty phase of ``step`` (DONE after the last step)."""
        if step >= self.steps:
            return DONE
        if self.chip.bus.length(step):
            return HOST_IN
        return HALO if self.s.halo_cycles else COMPUTE

    def reset(self) -> None:
        """Power-on: the FSM enters the first phase of step 0."""
        self.state.q = self.state.d = self.first_phase(0)

    def comb(self) -> None:
        st, c = self.state.q, self.cycle.q
        if st == DONE:
            return
        s, B = self.s, self.s.ma.barrier_cycles
        end, step_end = False, False
        if st == HOST_IN:
            end = c == self.chip.bus.length(self.step.q) - 1
            nxt = HALO if s.halo_cycles else COMPUTE
        elif st == HALO:
            end, nxt = c == s.halo_cycles - 1, COMPUTE
        elif st == COMPUTE:
            done = all(pe.done(c == 0) for pe in self.chip.pes)
            end = done and self.drain.q == s.fill_cycles - 1
            self.drain.d = self.drain.q + 1 if done else 0
            nxt, step_end = (BARRIER, False) if B else (None, True)
            if end and any(pe.in_flight() for pe in self.chip.pes):
                raise RuntimeError("pipeline not drained D - 1 cycles after the last issue")
        else:
            end, nxt, step_end = c == B - 1, None, True
        step_end = step_end and end
        self.perf[st].d = self.perf[st].q + 1
        if not end:
            self.cycle.d = c + 1
            return
        self.cycle.d, self.drain.d = 0, 0
        if step_end:
            for ph in PHASES:
                self.rep[ph].d = self.perf[ph].q + (1 if ph == st else 0)
                self.perf[ph].d = 0
            self.bank_sel.d = 1 - self.bank_sel.q
            self.step.d = self.step.q + 1
            nxt = self.first_phase(self.step.q + 1)
        self.state.d = nxt


class Chip(Module):
    """The whole chip: controller, host bus, halo network, input memory and P processing elements."""

    def __init__(self, s: Schedule, x: np.ndarray, w: np.ndarray, force: np.ndarray, writes: list, steps: int,
                 e: np.ndarray | None = None, k0: int = 0):
        super().__init__("chip")
        self.k0 = k0                  # steps done before this run (the dither's step index)
        self.inmem = self.add(InputMemory(s))
        self.inmem.force.data[:] = force
        self.ctl = self.add(Controller(s, self, steps))
        self.bus = self.add(HostBus(s, self, writes))
        self.pes = [PE(k, s, self) for k in range(s.ma.pes)]
        self.halo = self.add(Halo(s, self.pes, self))
        for pe in self.pes:
            self.add(pe)
            pe.load_state(x, w)
            if e is not None:
                pe.load_ef(e)
        self.ctl.reset()

    def step_index(self) -> int:
        """The step being computed, counted from the state's start (the dither's step index)."""
        return self.k0 + int(self.ctl.step.q)


def host_writes(load_cells: np.ndarray, load_words: np.ndarray, last: np.ndarray) -> list:
    """Per step, the host's (layer, cell, word) writes: all n_loads x L words when any changed.

    ``last`` (n_loads, L) is updated in place to the words last written.
    """
    out = []
    for k in range(load_words.shape[0]):
        if (load_words[k] != last).any():
            last[:] = load_words[k]
            out.append([(p, int(c), int(load_words[k, t, p])) for t, c in enumerate(load_cells)
                        for p in range(load_words.shape[2])])
        else:
            out.append([])
    return out


def interpret(s: Schedule, state, steps: int, load_cells: np.ndarray, load_words: np.ndarray,
              vcd: str | None = None, record_states: bool = True):
    """Clock the chip through ``steps`` steps in place on ``state``; returns a ``CycleTrace``."""
    L, n = s.n_layers, s.n_cells
    writes = host_writes(load_cells, load_words, state.last_words)
    chip = Chip(s, state.x, state.w, state.force, writes, steps, state.e, state.steps)
    rec = np.zeros((steps, len(FIELDS)), np.int64)
    xs = np.zeros((steps if record_states else 0, L, n), np.int64)
    ws = np.zeros_like(xs)
    x, w = state.x.copy(), state.w.copy()
    limit = 10 * (int(s.pe_ptr[-1]) * int(s.cell_cycles().sum()) + s.host_cycles(load_cells.size * L)
                  + s.halo_cycles + s.fill_cycles + s.ma.barrier_cycles + 10)

    def run(sim: Simulator) -> None:
        for k in range(steps):
            for _ in range(limit):
                if chip.ctl.step.q != k:
                    break
                sim.clock()
            else:
                raise RuntimeError(f"step {k} did not finish within {limit} cycles")
            rec[k] = _record(chip, len(writes[k]))
            for pe in chip.pes:
                pe.peek_state(chip.ctl.bank_sel.q, x, w)
            if record_states:
                xs[k], ws[k] = x, w
        sim.finish()

    if vcd is None:
        run(Simulator(chip))
    else:
        with atomic_path(vcd) as tmp, open(tmp, "w") as fh:
            run(Simulator(chip, VcdWriter(fh, chip, s.ma.clock_hz, f"{steps} steps, {s.ma.pes} PEs")))
    state.x[:], state.w[:] = x, w
    state.force[:] = chip.inmem.force.data
    for pe in chip.pes:
        pe.peek_ef(state.e)
        state.events_per_cell += pe.events.data
    state.steps += steps
    state.events_per_step.extend(rec[:, FIELDS.index("events")].tolist())
    return CycleTrace(rec, s.ma.clock_hz, s.ma.pes, s.ma.multipliers_per_pe,
                      xs if record_states else None, ws if record_states else None)


def _record(chip: Chip, host_words: int) -> np.ndarray:
    """The finished step's record from the performance counters (FIELDS order)."""
    busy = np.array([pe.cnt_busy.q for pe in chip.pes])
    stall = np.array([pe.cnt_stall.q for pe in chip.pes])
    crit = int(np.argmax(busy))
    rep = {PHASES[ph]: r.q for ph, r in chip.ctl.rep.items()}
    r = {"total": sum(rep.values()), "compute": int(busy[crit]), "template_stall": int(stall[crit]),
         "fill": rep["compute"] - int(busy[crit]), "halo": rep["halo"], "barrier": rep["barrier"],
         "host_io": rep["host"], "imbalance": int(busy.max() - busy.min()),
         "macs": sum(pe.cnt_macs.q for pe in chip.pes), "host_words": host_words,
         "events": sum(pe.cnt_events.q for pe in chip.pes)}
    return np.array([r[f] for f in FIELDS], np.int64)
