"""The cycle level: the reference micro-architecture clock by clock, with the same words.

Two paths over one schedule (``cnn_array.cycle``): ``compiled`` (one numba walk per call: every
cycle accounted to its cause) and ``interpreted`` (the module tree clocked cycle by cycle, with
an optional VCD waveform). Both give the fixed-point level's words and, per step, the cycle
record of ``cnn_array.cycle.FIELDS`` whose total follows the closed form
``cnn_array.microarch.step_cycles``.

With ``vcd=FILE`` the compiled path runs and, on its first call, the interpreter also runs the
first ``vcd_steps`` steps from the same state and writes their waveform; their words and cycle
records must equal the compiled path's (RuntimeError otherwise).

A program larger than its chip's memories runs in tiles (``cnn_array.tiling.TiledCycleModel``, the
compiled path; ``tiling="off"`` runs it whole, ``halo`` fixes the halo): each step's record sums the
tiles' steps, with the tile loads and write-backs over the host bus in ``host_io`` and ``total``;
the report's ``tiling`` holds the plan and the measured cycles (docs/tiling.md).
"""
from __future__ import annotations

from dataclasses import asdict

import numpy as np

from cnn_array.cycle import FIELDS, CycleModel, CycleState, CycleTrace
from cnn_array.levels.base import NOTHING, Level, Record, State, Trace, no_program, record_rows, tile_plan, tiling_options
from cnn_array.levels.fixed import load_words, si_of_words
from cnn_array.loads import Loads
from cnn_array.microarch import readback_cycles
from cnn_array.problem import Problem
from cnn_array.tiling import TiledCycleModel

__all__ = ["CycleLevel", "PATHS"]

PATHS = ("compiled", "interpreted")


class CycleLevel(Level):
    """Cycle-accurate model of a digital chip's micro-architecture (options: ``path``, ``vcd``;
    ``tiling``, ``halo`` for programs larger than the chip's memories)."""

    name = "cycle"
    summary = "cycle-accurate micro-architecture: the fixed-point words plus cycles and stalls per step"
    digital = True
    has_cycles = True

    def __init__(self, path: str = "compiled", vcd: str | None = None, vcd_steps: int = 2, tiling: str = "auto",
                 halo: int | None = None, **options) -> None:
        if path not in PATHS:
            raise ValueError(f"cycle level: path must be one of {', '.join(PATHS)}, got {path!r}")
        super().__init__(path=path, vcd=vcd, vcd_steps=int(vcd_steps), **tiling_options("cycle", tiling, halo),
                         **options)

    def supports(self, problem: Problem) -> str | None:
        why = no_program(problem, "the cycle model", microarch=True)
        if why:
            return why
        chip = problem.chip
        try:
            CycleModel(problem.program, chip.microarch)
            plan = tile_plan(problem, self.options)
        except (ValueError, RuntimeError) as exc:
            return str(exc).splitlines()[0]
        if plan is not None and (self.options["path"] == "interpreted" or self.options["vcd"]):
            what = "--vcd" if self.options["vcd"] else "path interpreted"
            return (f"{what} runs one untiled array, and {problem.name} exceeds the memories of {chip.name} "
                    f"({'; '.join(plan.memory.overflow(plan.need))}), so it runs in tiles: use the compiled path "
                    "without --vcd")
        return None

    def initial(self, problem: Problem, x: np.ndarray | None = None, w: np.ndarray | None = None) -> State:
        self.require(problem)
        plan = tile_plan(problem, self.options)
        cm = CycleModel(problem.program, problem.chip.microarch) if plan is None else TiledCycleModel(plan)
        x = problem.initial_words() if x is None else x
        inner = cm.initial(x, w)
        return State(problem, self.name, inner.x, inner.w, 0, inner.events_per_cell, cm, inner,
                     extra={"records": []}, e=inner.e)

    def advance(self, state: State, steps: int, loads: Loads | None = None, record: Record = NOTHING) -> Trace:
        cm: CycleModel = state.engine
        inner: CycleState = state.inner
        prog = cm.prog
        cells, words = load_words(prog, state.steps, steps, loads)
        rc = record.cells_of(prog.n_cells)
        at = record_rows(record, state.steps, steps)
        vcd = self.options["vcd"] if state.steps == 0 else None
        before = _copy(inner) if vcd else None
        if self.options["path"] == "interpreted":
            tr = cm.interpret(inner, steps, cells, words, record_states=True)
            tx, tw = tr.x[at - state.steps - 1][:, :, rc], tr.w[at - state.steps - 1][:, :, rc]
        else:
            tr = cm.advance(inner, steps, cells, words, record_states=bool(vcd), trace_every=record.every,
                            trace_cells=rc)
            tx, tw = tr.trace_u, tr.trace_w
        if vcd:
            state.extra["vcd"] = _check_vcd(cm, before, vcd, self.options["vcd_steps"], cells, words, tr)
        state.extra["records"].append(tr.rec)
        state.steps += steps
        return Trace(steps, at, tx, tw if prog.kind == "second_order" else None, rc,
                     tr["events"].copy(), tr["total"].copy())

    def si(self, problem, x, w):
        return si_of_words(problem.program, x, w)

    def trace(self, state: State) -> CycleTrace:
        """Every cycle record of the state's run so far, as one ``CycleTrace``."""
        ma = state.engine.ma
        recs = state.extra["records"]
        rec = np.concatenate(recs) if recs else np.zeros((0, len(FIELDS)), np.int64)
        return CycleTrace(rec, ma.clock_hz, ma.pes, ma.multipliers_per_pe)

    def _pruning(self, state: State) -> dict:
        if "pruning" not in state.extra:
            cm: CycleModel = state.engine
            p = state.problem
            start = cm.initial(p.initial_words()) if p.kind == "first_order" else None
            state.extra["pruning"] = cm.pruning_report(start)
        return state.extra["pruning"]

    def report(self, state: State) -> dict:
        cm: CycleModel = state.engine
        ma, prog = cm.ma, cm.prog
        out = {"cycles": self.trace(state).summary() if state.steps else {}, "pruning": self._pruning(state)}
        out["cycles"]["microarch"] = asdict(ma)
        n_probe = len(state.problem.loads)
        out["cycles"]["readback_cycles"] = {"all_states": readback_cycles(ma, prog.n_layers * prog.n_cells),
                                            "load_cells": readback_cycles(ma, prog.n_layers * n_probe)}
        if "vcd" in state.extra:
            out["cycles"]["vcd"] = state.extra["vcd"]
        if isinstance(cm, TiledCycleModel):
            out["tiling"] = cm.report()
            tr = self.trace(state)
            if state.steps:
                out["tiling"]["measured_cycles_per_step"] = float(tr["total"].mean())
                out["tiling"]["measured_transfer_cycles_per_step"] = float(tr["host_io"].mean())
        return out

    def left_out(self, state: State) -> list[str]:
        pr = self._pruning(state)
        return pr["left_out"] + [
            f"cycle model: {pr['cycles_per_step']} cycles per step instead of {pr['cycles_per_step_unpruned']} "
            f"unpruned ({pr['cycles_saved_per_step']} saved), {pr['macs_per_step']} multiplies instead of "
            f"{pr['macs_per_step_unpruned']}, {pr['multiplier_lanes_one_cycle']} multiplier lanes for a one-cycle "
            f"update instead of {pr['multiplier_lanes_one_cycle_unpruned']}, "
            f"{pr['template_bits_saved']} template memory bits saved"]


def _copy(st: CycleState) -> CycleState:
    return CycleState(st.x.copy(), st.w.copy(), st.force.copy(), None, 0, np.zeros_like(st.events_per_cell), [],
                      st.e.copy())


def _check_vcd(cm: CycleModel, start: CycleState, vcd: str, vcd_steps: int, cells, words, ref: CycleTrace) -> dict:
    """Interpreter run of the first steps from ``start`` with a waveform; must match the compiled
    records and words of ``ref``."""
    k = min(vcd_steps, ref.steps)
    tr = cm.interpret(start, k, cells, None if words is None else words[:k], vcd=vcd)
    if not (np.array_equal(tr.rec, ref.rec[:k]) and np.array_equal(tr.x, ref.x[:k]) and np.array_equal(tr.w, ref.w[:k])):
        raise RuntimeError("stepped interpreter and compiled path disagree on the first steps")
    return {"file": str(vcd), "steps": k, "cycles": int(tr["total"].sum())}
