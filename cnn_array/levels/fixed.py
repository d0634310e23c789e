"""The fixed-point functional level: the chip's integer words, bit-exact, as fast as the host allows.

Two back ends compute the same words (``tests/test_conformance.py`` holds them equal step by
step): ``csr`` (``cnn_array.models.fixed.FixedModel``: any net, pruned taps in CSR per cell) and
``stencil`` (``cnn_array.models.stencil.StencilModel``: grid programs as streamed 3 x 3 planes).
``backend="auto"`` (default) takes the stencil path whenever the program allows it; ``threads="one"``
runs the stencil kernel on the calling thread at every size ("auto": nets of ``PARALLEL_CELLS``
cells or more time the one-thread and the split kernel and run the faster, ``StencilModel.choice``),
which a real-time loop may prefer for its tail (docs/haptics.md).
This level is the reference every other digital level is compared against.

A program larger than its chip's memories (the chip YAML's ``memory`` section) runs in tiles
streamed through the chip (``cnn_array.tiling``; ``tiling="off"`` runs it whole, ``halo`` fixes the
halo); the words are those of the untiled run, and the report's ``tiling`` holds the plan, the host
transfers and the closed-form cycles per step (docs/tiling.md).
"""
from __future__ import annotations

import numpy as np

from cnn_array.levels.base import (NOTHING, Level, Record, State, Trace, no_program, record_rows, tile_plan,
                                   tile_refusal, tiling_options)
from cnn_array.loads import Loads
from cnn_array.memory import footprint
from cnn_array.models.fixed import FixedModel, FixedState
from cnn_array.models.stencil import StencilModel
from cnn_array.problem import Problem
from cnn_array.tiling import K_MAX, TiledModel
from fixedpoint import to_float
from templates.program import Program, space_variant

__all__ = ["BACKENDS", "FixedLevel", "THREADS", "load_words", "si_of_words"]

BACKENDS = ("auto", "csr", "stencil")
THREADS = ("auto", "one")


def si_of_words(prog: Program, x: np.ndarray, w: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """SI values of raw words: (u m, v m/s) for second-order programs, (x, None) for first order."""
    f = prog.formats
    if prog.kind == "first_order":
        return to_float(x, f.state), None
    return to_float(x, f.state) * prog.u_scale, to_float(w, f.vel) * prog.u_scale / prog.h


class FixedLevel(Level):
    """Bit-exact fixed-point words of a chip program (options: ``backend``, ``threads``; ``tiling``,
    ``halo`` for programs larger than the chip's memories)."""

    name = "fixed"
    summary = "bit-exact fixed-point functional model (CSR or stencil back end)"
    digital = True

    def __init__(self, backend: str = "auto", tiling: str = "auto", halo: int | None = None, threads: str = "auto",
                 **options) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"fixed level: backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if threads not in THREADS:
            raise ValueError(f"fixed level: threads must be one of {', '.join(THREADS)}, got {threads!r}")
        super().__init__(backend=backend, threads=threads, **tiling_options("fixed", tiling, halo), **options)

    def supports(self, problem: Problem) -> str | None:
        why = no_program(problem, "the fixed-point model")
        if why:
            return why
        if self.options["backend"] == "stencil" and not StencilModel.applicable(problem.program):
            return ("the stencil back end needs a grid program with per-axis boundary rules; "
                    "use backend csr (any net)")
        if self._untiled(problem):
            return tile_refusal(problem, self.options)
        try:
            tile_plan(problem, self.options)
        except ValueError as exc:
            return str(exc)
        return None

    def _untiled(self, problem: Problem) -> bool:
        """Whether this level runs ``problem`` whole on the host even when the chip runs it in
        tiles: a space-invariant program (one register set, ``space_variant``), whose tiles give
        the untiled run's words; its plan is then made only for the report (cycles, transfers)."""
        return problem.program is not None and problem.program.grid is not None and not space_variant(problem.program)

    def engine(self, prog: Program) -> FixedModel | StencilModel:
        """The back end that runs ``prog``."""
        b = self.options["backend"]
        if b == "stencil" or (b == "auto" and StencilModel.applicable(prog)):
            return StencilModel(prog, parallel=False if self.options["threads"] == "one" else None)
        return FixedModel(prog)

    def initial(self, problem: Problem, x: np.ndarray | None = None, w: np.ndarray | None = None) -> State:
        self.require(problem)
        prog = problem.program
        plan = None if self._untiled(problem) else tile_plan(problem, self.options)
        eng = self.engine(prog) if plan is None else TiledModel(plan, self.engine)
        x = problem.initial_words() if x is None else x
        inner = eng.initial(x, w)
        inner.events_per_step = None            # the trace carries per-step events
        extra = {}
        if self._untiled(problem) and _needs_tiles(problem, self.options):
            # rounds of every halo the planner may pick, counted as the advances come (the plan
            # itself is made only if the report asks for it)
            halo = self.options.get("halo")
            ks = np.array([halo] if halo else range(1, K_MAX + 1), np.int64)
            extra["rounds"] = (ks, np.zeros(ks.size, np.int64))
        return State(problem, self.name, inner.x, inner.w, 0, inner.events_per_cell, eng, inner, e=inner.e,
                     extra=extra)

    def advance(self, state: State, steps: int, loads: Loads | None = None, record: Record = NOTHING) -> Trace:
        prog: Program = state.problem.program
        inner: FixedState = state.inner
        cells, words = load_words(prog, state.steps, steps, loads)
        rc = record.cells_of(prog.n_cells)
        tu, tw = state.engine.advance(inner, steps, cells, words, record.every, rc)
        self._count_rounds(state, steps)
        at = record_rows(record, state.steps, steps)
        state.steps += steps
        return Trace(steps, at, tu, tw if prog.kind == "second_order" else None, rc, inner.last_events)

    def advance_held(self, state: State, steps: int, force: np.ndarray, force_limit: float,
                     u: np.ndarray, v: np.ndarray) -> tuple[Trace, int, int] | None:
        """The stencil back end's one-call tick (``StencilModel.advance_held``); None on the others."""
        eng = state.engine
        if not isinstance(eng, StencilModel):
            return None
        ev, rows, clipped, total = eng.advance_held(state.inner, steps, force, force_limit, u, v)
        tc, tu, tw = eng.no_trace
        if rows < 0:
            return Trace(0, _NO_ROWS, tu, tw, tc, ev[:0], event_total=0), rows, 0
        self._count_rounds(state, steps)
        state.steps += steps
        return Trace(steps, _NO_ROWS, tu, tw, tc, ev, event_total=total), rows, clipped

    @staticmethod
    def _count_rounds(state: State, steps: int) -> None:
        """The rounds of every candidate halo an advance of ``steps`` makes (``TilePlan.rounds``: one
        per multiple of k crossed, + 1), for a program the chip would tile but the host runs whole."""
        if "rounds" in state.extra and steps > 0:
            ks, counts = state.extra["rounds"]
            counts += (state.steps + steps - 1) // ks - state.steps // ks + 1

    def si(self, problem, x, w):
        return si_of_words(problem.program, x, w)

    def left_out(self, state: State) -> list[str]:
        return state.engine.left_out()

    def report(self, state: State) -> dict:
        """The tile plan and what it moved (``tiling``) when the chip runs the program in tiles; a
        program run whole on the host (``_untiled``) gets the plan its chip would run, and the rounds
        of the advances made (``run``: how the words were computed)."""
        eng = state.engine
        if isinstance(eng, TiledModel):
            return {"tiling": eng.report()}
        if "rounds" not in state.extra:
            return {}
        plan = tile_plan(state.problem, self.options)
        ks, counts = state.extra["rounds"]
        rounds = int(counts[np.flatnonzero(ks == plan.steps_per_round)[0]])
        return {"tiling": {**plan.summary(), **plan.moved(rounds),
                           "run": "whole on the host: the tiles' words are the untiled run's (space-invariant taps)"}}


_NO_ROWS = np.zeros(0, np.int64)


def _needs_tiles(problem: Problem, options: dict) -> bool:
    """Whether the problem's chip has memories its program exceeds, so that the chip runs it in
    tiles (not with ``tiling`` off)."""
    chip = problem.chip
    if options.get("tiling", "auto") == "off" or chip is None or chip.memory is None or chip.microarch is None:
        return False
    return not chip.memory.fits(footprint(problem.program, chip.microarch))


def load_words(prog: Program, k0: int, steps: int, loads: Loads | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(cells, input words (steps, n_loads, L)) of the forces of ``loads`` over steps k0 .. k0 +
    steps - 1: sampled at the start of each step, quantized by ``Program.force_words``."""
    if loads is None or len(loads) == 0:
        return None, None
    if prog.kind != "second_order":
        raise ValueError("first-order cells have no force input; pass loads=None")
    return loads.cells, prog.force_words(loads.sample(k0, steps, prog.h))
