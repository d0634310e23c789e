"""Energy of a chip run: per-action energies (cited data) times action counts from the cycle model.

A digital chip's ``energy:`` section names a technology table (``chips/technology/<name>.yaml``:
energies per add, multiply, SRAM bit, register bit, neighbour-link bit and off-chip bit, each with
its source) and a ``fabric_factor`` for on-chip actions (an FPGA spends about 14 times the dynamic
energy of an ASIC at one node, Kuon & Rose 2007). The cycle model runs the scene and counts, per
step, the multiplies and the host-bus words; the schedule it walks gives the rest per multiply and
per (cell, layer) update (docs/energy.md):

========================  ==============  =====================================================
action                    module          count per step (energy each)
========================  ==============  =====================================================
multiply                  pe              multiplies (CB x OPW-bit multiply)
accumulate                pe              multiplies, + updates with a bias (AW-bit add)
update                    pe              2 per update: cast and u += w (OPW-bit adds)
registers                 pe              accumulator bits per multiply, result-word bits per
                                          update (pipeline flip-flops are in the op energies)
template_read             template_memory coefficient bits per multiply, from an SRAM of the
                                          template memory's size (registers when invariant)
line_buffer_read          state_memory    operand bits of neighbour taps, from the line buffer
state_read / state_write  state_memory    u (and w, and error-feedback remainders) per update
halo                      interconnect    ghost-column words between PEs (link bits + latch)
host_bus                  host            force words the host writes (off-chip bits)
readback                  host            per haptic tick: u and w of every live cell
========================  ==============  =====================================================

An analog chip's section gives its published peak throughput and efficiency; an operation costs
its peak power over each stage of its timing model (an upper bound). Static (leakage) power and
the clock tree are not modelled; the report says so.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cnn_array.chips.energy_table import ChipEnergy, technology

__all__ = ["Action", "closed_form_counts", "cycle_counts", "digital_actions", "EnergyReport",
           "problem_energy", "scene_energy", "StepCounts", "steps_per_tick", "tick_latency"]

PJ = 1e-12


@dataclass(frozen=True)
class Action:
    """One kind of action: how many per step (or per tick), what one costs (pJ) and why."""

    name: str
    module: str
    count: float            # actions (bits for bit-priced actions) per step, or per tick
    pj_each: float          # pJ per action or bit, the fabric factor included
    unit: str               # what one action is ("18 x 18-bit multiply", "bit from a 92 KB SRAM")
    source: str             # the table entries it comes from

    @property
    def joules(self) -> float:
        """Energy of ``count`` actions (J)."""
        return self.count * self.pj_each * PJ


def _kb(nbytes: float) -> str:
    return f"{nbytes / 1024:.3g} KB"


@dataclass(frozen=True)
class StepCounts:
    """What the energy model prices from a run of ``steps`` steps: per-step means of multiplies,
    host words and cycles, and where they come from ("cycle model" or "closed form")."""

    macs: float
    host_words: float
    cycles: float
    steps: int
    source: str


def cycle_counts(problem, chip, steps: int) -> StepCounts:
    """Counts from a run of the cycle level (``cnn_array.cycle``): every multiply and host word issued."""
    from cnn_array import levels
    from cnn_array.cycle.compiled import F_HWORDS, F_MACS, F_TOTAL
    lv = levels.get("cycle")
    why = lv.supports(problem)
    if why:
        raise ValueError(f"cnnchip energy: the cycle model cannot run {problem.name} on {chip.name}: {why}")
    st = lv.initial(problem)
    lv.advance(st, steps, problem.loads if len(problem.loads) else None)
    rec = lv.trace(st).rec
    return StepCounts(float(rec[:, F_MACS].mean()), float(rec[:, F_HWORDS].mean()), float(rec[:, F_TOTAL].mean()),
                      int(rec.shape[0]), "cycle model")


def closed_form_counts(problem, chip, steps: int) -> StepCounts:
    """The same counts without running the cycle model: the closed-form step (``microarch.step_cycles``)
    and the host's write rule (``rtl_verify.RtlCase.host_words``). Equal to ``cycle_counts`` for an
    untiled grid program (``tests/test_energy.py``); a sweep over many arithmetics uses it because the
    cycle model compiles once per arithmetic."""
    from cnn_array.microarch import step_cycles
    from cnn_array.rtl_verify import case_from_problem
    prog, ma = problem.program, chip.microarch
    hw = case_from_problem(problem, ma, steps, problem.name).host_words()
    cyc = {int(k): step_cycles(prog, ma, int(k)).total for k in np.unique(hw)}
    return StepCounts(float(step_cycles(prog, ma).macs), float(hw.mean()),
                      float(np.mean([cyc[int(k)] for k in hw])), int(steps), "closed form")


def digital_actions(prog, ma, memory, counts: StepCounts, spec: ChipEnergy) -> list[Action]:
    """Per-step actions of ``prog`` on ``ma``: the counted multiplies and host words of ``counts``;
    the other counts follow from the schedule per multiply and per update (module docstring)."""
    from cnn_array.cycle.schedule import TAP_INPUT, TAP_NBR, build_schedule, macs_per_step
    from cnn_array.memory import footprint
    tech = technology(spec.technology)
    f = spec.fabric_factor
    s = build_schedule(prog, ma)
    fm = prog.formats
    SB, VB, CB, AW = fm.state.word_bits, fm.vel.word_bits, fm.coef.word_bits, fm.acc_bits
    second = prog.kind == "second_order"
    OPW = max(SB, VB) if second else SB
    macs = counts.macs
    # updates from the multiplies (tiled runs recompute halo cells: both scale together)
    ratio = macs / max(macs_per_step(s), 1)
    updates = float(s.pe_ptr[-1]) * prog.n_layers * ratio
    nbr = float(sum(int((s.tap_kind[p] == TAP_NBR).sum()) for p in range(prog.n_layers))) * s.pe_ptr[-1] * ratio
    inp = float(sum(int((s.tap_kind[p] == TAP_INPUT).sum()) for p in range(prog.n_layers))) * s.pe_ptr[-1] * ratio
    host_words = counts.host_words
    need = footprint(prog, ma)
    word_bytes = SB / 8.0

    def mem_bytes(kind: str) -> float:
        words = getattr(memory, f"{kind}_words_per_pe") if memory is not None else getattr(need, kind)
        return max(words, 1) * word_bytes
    has_bias = bool((prog.bias != 0).any())
    state_bits = (SB + VB if second else SB) + sum(prog.datapath.remainder_bits)
    reg = tech.register_bit() * f
    halo_words = sum(len(g) for g in s.ghosts) * s.rows * prog.n_layers if ma.pes > 1 else 0
    acts = [
        Action("multiply", "pe", macs, tech.multiply(CB, OPW) * f, f"{CB} x {OPW}-bit multiply", "H14 multiply"),
        Action("accumulate", "pe", macs + (updates if has_bias else 0.0), tech.add(AW) * f, f"{AW}-bit add",
               "H14 add"),
        Action("update", "pe", 2.0 * updates, tech.add(OPW) * f, f"{OPW}-bit add (cast, state update)", "H14 add"),
        Action("registers", "pe", macs * AW + updates * state_bits, reg,
               "bit written to the accumulator or a result register", "C16 register access"),
    ]
    if s.streamed:
        tb = mem_bytes("template")
        acts.append(Action("template_read", "template_memory", macs * CB, tech.sram_bit(tb) * f,
                           f"bit read from a {_kb(tb)} SRAM", "H14 SRAM read"))
    else:
        acts.append(Action("template_read", "template_memory", macs * CB, reg,
                           "bit read from a coefficient register (space-invariant program)", "C16 register access"))
    lb, sm = mem_bytes("line_buffer"), mem_bytes("state")
    acts += [
        Action("line_buffer_read", "state_memory", (nbr + inp) * SB, tech.sram_bit(lb) * f,
               f"bit read from a {_kb(lb)} line buffer (neighbour and input operands)", "H14 SRAM read"),
        Action("state_read", "state_memory", updates * state_bits, tech.sram_bit(sm) * f,
               f"bit read from a {_kb(sm)} state memory", "H14 SRAM read"),
        Action("state_write", "state_memory", updates * state_bits, tech.sram_bit(sm, write=True) * f,
               f"bit written to a {_kb(sm)} state memory", "H14 SRAM read, write = read"),
        Action("halo", "interconnect", float(halo_words * SB), tech.link_bit() * f + reg,
               "bit moved to a neighbouring PE and latched", "C16 PE-to-PE transfer"),
        Action("host_bus", "host", host_words * SB, tech.offchip_bit(), "bit over the host bus (off-chip)",
               "H14 DRAM"),
    ]
    return acts


@dataclass
class EnergyReport:
    """Energy of a scene on a chip: actions per step and per tick, totals and the sources used."""

    scene: str
    chip: str
    kind: str                         # "digital" | "analog"
    per_step: list[Action]
    per_tick: list[Action]
    steps_per_tick: float
    step_latency_s: float
    tick_latency_s: float
    sources: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    @staticmethod
    def total(actions: list[Action]) -> float:
        """Sum of the actions' energies (J)."""
        return float(sum(a.joules for a in actions))

    def by(self, actions: list[Action], what: str) -> dict[str, float]:
        """Energy (J) per action name or per module (``what`` = "action" | "module")."""
        out: dict[str, float] = {}
        for a in actions:
            k = a.name if what == "action" else a.module
            out[k] = out.get(k, 0.0) + float(a.joules)
        return out

    def as_dict(self) -> dict:
        """Flat ``energy.*`` keys (J, W) of the results file."""
        step, tick = self.total(self.per_step), self.total(self.per_tick)
        d = {"energy.per_step_j": step, "energy.per_tick_j": tick, "energy.power_at_1khz_w": tick * 1e3,
             "energy.steps_per_tick": float(self.steps_per_tick), "energy.step_latency_s": float(self.step_latency_s),
             "energy.tick_latency_s": float(self.tick_latency_s)}
        d.update({f"energy.by_action.{k}": v for k, v in self.by(self.per_step, "action").items()})
        d.update({f"energy.by_module.{k}": v for k, v in self.by(self.per_step, "module").items()})
        d.update({f"energy.per_tick.by_action.{k}": v for k, v in self.by(self.per_tick, "action").items()})
        d.update({f"energy.per_tick.by_module.{k}": v for k, v in self.by(self.per_tick, "module").items()})
        return d


def steps_per_tick(h: float, tick_s: float = 1e-3) -> tuple[int, str | None]:
    """Whole chip steps of ``h`` s in one haptic tick, and a note when h does not divide the tick
    (then the steps a loop stepping whole steps would run: the ceiling)."""
    ratio = tick_s / h
    n = int(round(ratio))
    if abs(ratio - n) <= 1e-9 * ratio and n >= 1:
        return n, None
    n = max(1, math.ceil(ratio))
    return n, (f"h = {h:g} s does not divide the {tick_s * 1e3:g} ms tick ({ratio:.4g} steps): priced as {n} steps "
               "per tick, as a loop stepping whole steps would run")


def tick_latency(problem, chip) -> float:
    """Chip time of one haptic tick of a deformation problem (s): the force words in, the tick's
    steps and the read-back of every live cell's u and w (``haptic_bridge.chip_timing``)."""
    from cnn_array.haptic_bridge import chip_timing
    prog = problem.program
    ct = chip_timing(prog, chip.microarch, steps_per_tick(prog.h)[0], max(len(problem.loads), 1), "state", chip.name,
                     chip.memory)
    return ct.host_to_chip_s + ct.compute_s + ct.read_back_s


def _repeated(acts: list[Action], n: float) -> list[Action]:
    """The on-chip actions of ``n`` steps (a tick replaces the per-step host-bus words with its own)."""
    return [dataclasses.replace(a, count=a.count * n) for a in acts if a.name != "host_bus"]


def _digital_report(problem, chip, counts: StepCounts) -> EnergyReport:
    """Price the actions of ``counts`` steps of the problem, per step and per tick."""
    from cnn_array.microarch import bus_cycles
    prog, ma, spec = problem.program, chip.microarch, chip.energy
    steps = counts.steps
    acts = digital_actions(prog, ma, chip.memory, counts, spec)
    tech = technology(spec.technology)
    SB, VB = prog.formats.state.word_bits, prog.formats.vel.word_bits
    step_s = counts.cycles / ma.clock_hz
    notes = [f"action counts: {counts.source}, mean of {steps} steps"]
    if prog.kind == "second_order":
        per_tick, note = steps_per_tick(prog.h)
        notes += [note] if note else []
        per_tick_steps = float(per_tick)
        live = int(np.count_nonzero(~prog.fixed))
        loads = max(len(problem.loads), 1)
        tick = _repeated(acts, per_tick) + [Action("host_bus", "host", float(loads * prog.n_layers * SB), tech.offchip_bit(),
                        "bit over the host bus (off-chip): the tick's force words", "H14 DRAM"),
                 Action("readback", "host", float(live * prog.n_layers * (SB + VB)), tech.offchip_bit(),
                        "bit read back over the host bus: u and w of every live cell", "H14 DRAM")]
        tick_s = tick_latency(problem, chip)
    else:
        per_tick_steps = float(steps)
        tick = _repeated(acts, steps) + [Action("host_bus", "host", float(prog.n_cells * SB), tech.offchip_bit(),
                        "bit over the host bus (off-chip): the initial state words", "H14 DRAM"),
                 Action("readback", "host", float(prog.n_cells * SB), tech.offchip_bit(),
                        "bit read back over the host bus: the output image", "H14 DRAM")]
        tick_s = (counts.cycles * steps + 2 * bus_cycles(ma, prog.n_cells)) / ma.clock_hz
        notes.append("an image scene: a tick is one whole template run (the initial-state words in, its steps, the "
                     "output read back)")
    src = dict(tech.sources)
    if spec.fabric_factor != 1.0:
        src["fabric"] = f"on-chip actions x {spec.fabric_factor:g}: {spec.fabric_source}"
        notes.append(f"on-chip actions carry the fabric factor {spec.fabric_factor:g}; host-bus bits do not (the "
                     "off-chip link is not FPGA fabric)")
    notes.append("dynamic energy only: static (leakage) power and the clock tree are not modelled, nor data-dependent "
                 "switching activity (every action is priced at its table energy)")
    return EnergyReport(problem.name, chip.name, "digital", acts, tick, per_tick_steps, step_s, tick_s, src, notes)


def _analog_report(problem, chip, steps: int) -> EnergyReport:
    """Price one analog operation: its peak power over each stage of its timing model."""
    from cnn_array import levels
    spec = chip.energy
    lv = levels.get("analog")
    why = lv.supports(problem)
    if why:
        raise ValueError(f"cnnchip energy: the analog model cannot run {problem.name} on {chip.name}: {why}")
    st = lv.initial(problem)
    lv.advance(st, steps)
    timing = lv.report(st)["analog"]["timing_s"]
    p = spec.peak_power_w
    acts = [Action(k, "analog_array", float(t), p * 1e12, "s of the array at its peak power", "peak_gops / gops_per_w")
            for k, t in timing.items() if t > 0]
    total_s = float(sum(timing.values()))
    notes = [f"peak power {p:.3g} W = {spec.peak_gops:g} GOPS / {spec.gops_per_w:g} GOPS/W ({spec.pj_per_op:.3g} pJ per "
             "8-bit-equivalent operation), applied over every stage of the operation: an upper bound",
             "a step of an analog chip is the whole operation (load, settle, read out); a tick is one operation"]
    if total_s > 1e-3:
        notes.append(f"one operation takes {total_s * 1e3:.3g} ms, longer than a 1 kHz tick: the 1 kHz power is what "
                     "the chip would need, not what it can do")
    return EnergyReport(problem.name, chip.name, "analog", acts, list(acts), 1.0, total_s, total_s,
                        {"chip": spec.source}, notes)


def scene_energy(scene, chip=None, steps: int | None = None) -> EnergyReport:
    """Energy report of ``scene`` (a Scene or name/path) on its chip or ``chip`` (a name, path or
    ``Chip``): the cycle model (digital) or the analog model run for ``steps`` steps (default: the
    scene's run, at most 2000)."""
    from cnn_array.chips import Chip, load_chip
    from cnn_array.problem import run_steps, scene_problem
    from cnn_array.scene import load_scene
    sc = load_scene(scene) if isinstance(scene, (str, Path)) or scene is None else scene
    chip = chip if isinstance(chip, Chip) else load_chip(chip or sc.chip)
    if chip.energy is None:
        raise ValueError(f"chip {chip.name} ({chip.source}) has no energy section: add one (technology and "
                         "fabric_factor for a digital chip, peak_gops and gops_per_w for an analog one; docs/energy.md)")
    if chip.kind == "digital" and chip.microarch is None:
        raise ValueError(f"chip {chip.name} has no microarch section: the action counts come from its cycle model")
    n = min(run_steps(sc), 2000) if steps is None else int(steps)
    if n < 1:
        raise ValueError(f"--steps {n}: give at least 1 step")
    return problem_energy(scene_problem(sc, chip), chip, n)


def problem_energy(problem, chip, steps: int, counts: str = "cycle") -> EnergyReport:
    """Energy report of a built problem on ``chip`` (with an energy section) over ``steps`` steps;
    ``counts``: "cycle" (run the cycle model) or "closed_form" (``closed_form_counts``) for a digital chip."""
    if chip.kind == "analog":
        return _analog_report(problem, chip, steps)
    if counts not in ("cycle", "closed_form"):
        raise ValueError(f"counts {counts!r}: expected cycle or closed_form")
    return _digital_report(problem, chip, (cycle_counts if counts == "cycle" else closed_form_counts)(problem, chip,
                                                                                                       steps))
