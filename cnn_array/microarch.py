"""Reference digital micro-architecture (Falcon / CASTLE lineage, docs/hardware.md) and its closed-form cycle count per step.

The spec every cycle-level implementation follows (the cycle model in ``cnn_array.cycle`` and the
Verilog in ``rtl/``) is docs/microarch.md; this module is its executable closed form.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cnn_array.schema import Doc
from templates.program import Program, known_invariant, space_variant, taps_used

__all__ = ["active_taps", "bus_cycles", "MicroArch", "readback_cycles", "space_variant", "step_cycles", "StepCycles",
           "stripes"]


@dataclass(frozen=True)
class MicroArch:
    """Micro-architecture parameters of a digital chip (the ``microarch:`` section of its YAML)."""

    clock_hz: float                  # Hz
    pes: int                         # P processing elements, each owning a column stripe
    multipliers_per_pe: int          # K
    template_words_per_cycle: int    # coefficient-memory words per cycle per PE (space-variant)
    pipeline_depth: int              # D stages: fetch, multiply, adder tree, accumulate, round/sat, write-back
    barrier_cycles: int              # controller barrier between steps
    halo_words_per_cycle: int        # words per cycle on each PE-to-PE link
    bus_latency_cycles: int          # host bus latency per transfer
    bus_words_per_cycle: float       # host bus bandwidth

    @classmethod
    def from_doc(cls, doc: Doc) -> MicroArch:
        """Parse and validate a ``microarch`` mapping (one-line errors naming the field)."""
        doc.check_keys({"clock_hz", "pes", "multipliers_per_pe", "template_words_per_cycle", "pipeline_depth",
                        "barrier_cycles", "halo_words_per_cycle", "bus"})
        bus = doc.sub("bus")
        bus.check_keys({"latency_cycles", "words_per_cycle"})
        k = int(doc.number("multipliers_per_pe", integer=True, lo=1, hi=64))
        ma = cls(clock_hz=doc.number("clock_hz", positive=True),
                 pes=int(doc.number("pes", integer=True, lo=1, hi=4096)),
                 multipliers_per_pe=k,
                 template_words_per_cycle=int(doc.number("template_words_per_cycle", integer=True, lo=1, hi=1024)),
                 pipeline_depth=int(doc.number("pipeline_depth", integer=True, lo=1, hi=64)),
                 barrier_cycles=int(doc.number("barrier_cycles", 0, integer=True, lo=0, hi=10 ** 6)),
                 halo_words_per_cycle=int(doc.number("halo_words_per_cycle", 1, integer=True, lo=1, hi=1024)),
                 bus_latency_cycles=int(bus.number("latency_cycles", 0, integer=True, lo=0, hi=10 ** 9)),
                 bus_words_per_cycle=bus.number("words_per_cycle", 1, positive=True))
        need = 5 + math.ceil(math.log2(k)) if k > 1 else 5
        if ma.pipeline_depth < need:
            doc.fail("pipeline_depth", f">= {need} (fetch, multiply, {need - 5} adder-tree, accumulate, "
                     "round/saturate, write-back stages for K multipliers)", ma.pipeline_depth)
        return ma


def stripes(cols: int, pes: int) -> list[tuple[int, int]]:
    """Column stripe [c0, c1) of each PE: c_k = floor(k N / P)."""
    return [((k * cols) // pes, ((k + 1) * cols) // pes) for k in range(pes)]


def active_taps(prog: Program) -> np.ndarray:
    """(L,) multiplies per cell update of each layer: taps non-zero for some cell, + self, + input."""
    L = prog.n_layers
    nz = taps_used(prog)                                    # (L, L, S): tap used by some cell
    taps = nz.reshape(L, -1).sum(axis=1)
    self_t = (prog.self_coef != 0).any(axis=1).astype(int)  # (L,)
    inp = int((prog.input_coef != 0).any()) if prog.kind == "second_order" else 0
    return taps + self_t + inp


def window_of(parent: Program, window: Program) -> None:
    """Record that ``window`` holds a window of ``parent``'s cells with the same taps (absent taps
    zeroed): a window of a space-invariant program is space-invariant, so it is not checked again."""
    if not space_variant(parent):
        known_invariant(window)


@dataclass(frozen=True)
class StepCycles:
    """Cycle count of one step and its breakdown (cycles at the chip clock)."""

    total: int
    compute: int          # cycles of the critical (slowest) PE's cell updates
    template_stall: int   # of which: waiting for template memory (critical PE)
    fill: int             # pipeline fill (D - 1)
    halo: int             # halo exchange between PEs
    barrier: int          # controller barrier
    host_io: int          # host bus writes of forces
    imbalance: int        # idle cycles of the least-loaded PE while the critical PE finishes
    macs: int             # multiplies issued by all PEs this step

    def utilisation(self, ma: MicroArch) -> float:
        """Multiplier utilisation over the step: macs / (P K total)."""
        return self.macs / (ma.pes * ma.multipliers_per_pe * self.total) if self.total else 0.0


def step_cycles(prog: Program, ma: MicroArch, force_words: int = 0) -> StepCycles:
    """Closed-form cycles of one step of ``prog`` (grid programs) on ``ma`` (docs/microarch.md).

    ``force_words`` = words the host writes before this step (n_loads x L when forces change).
    """
    if prog.grid is None:
        raise ValueError("the reference micro-architecture maps grid nets only; a general mesh needs the "
                         "neighbour-table mode (not modelled in cycles)")
    rows, cols = prog.grid
    K, W = ma.multipliers_per_pe, ma.template_words_per_cycle
    T = active_taps(prog)                                     # (L,)
    sv = space_variant(prog)
    issue = np.ceil(T / K).astype(int)
    cyc = np.maximum(issue, np.ceil(T / W).astype(int)) if sv else issue
    live = (~prog.fixed).reshape(rows, cols)
    per_pe, stall_pe, macs = [], [], 0
    for c0, c1 in stripes(cols, ma.pes):
        cells = int(live[:, c0:c1].sum())
        per_pe.append(cells * int(cyc.sum()))
        stall_pe.append(cells * int((cyc - issue).sum()))
        macs += cells * int(T.sum())
    crit = int(np.argmax(per_pe))
    halo = math.ceil(2 * rows * prog.n_layers / ma.halo_words_per_cycle) if ma.pes > 1 else 0
    host = bus_cycles(ma, force_words)
    fill = ma.pipeline_depth - 1
    total = host + halo + fill + per_pe[crit] + ma.barrier_cycles
    return StepCycles(total=total, compute=per_pe[crit], template_stall=stall_pe[crit], fill=fill, halo=halo,
                      barrier=ma.barrier_cycles, host_io=host, imbalance=per_pe[crit] - min(per_pe), macs=macs)


def bus_cycles(ma: MicroArch, words: int) -> int:
    """Cycles of one host-bus transfer of ``words`` words (latency + words / bandwidth; 0 if none)."""
    return ma.bus_latency_cycles + math.ceil(words / ma.bus_words_per_cycle) if words else 0


def readback_cycles(ma: MicroArch, words: int) -> int:
    """Cycles to read ``words`` state words back to the host over the bus."""
    return bus_cycles(ma, words)
