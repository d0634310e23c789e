"""The level interface every model level implements, and the values it trades in.

A level is one way of computing a ``Problem``'s response (exact, float discrete, bit-exact fixed
point, cycle-accurate, analog, RTL). The run driver (``cnn_array.driver``), the commands, the
studies and the haptic bridge talk to levels only through this interface:

- ``supports(problem)``: None, or one line saying why this level cannot run it (and the fix);
- ``initial(problem, x, w)``: the state at rest, or from given words / values;
- ``advance(state, steps, loads, record)``: ``steps`` steps in place, the forces of ``loads``
  (``cnn_array.loads.Loads``, N) acting; returns a ``Trace`` (states at the recorded steps, events
  per step, cycles per step where the level has them);
- ``to_si(state)`` / ``si(problem, x, w)``: state in SI units (u in m and v in m/s for
  deformation cells; x in state units for first-order cells);
- ``output(state)``: the output image of a first-order problem, in [-1, 1];
- ``left_out(state)`` and ``report(state)``: what the level leaves out, and its own figures.

Digital levels (``digital = True``) compute raw integer words: every one of them must give the
same words as the fixed-point functional model at every step (``tests/test_conformance.py``).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from cnn_array.loads import Loads
from cnn_array.problem import Problem

__all__ = ["EVERY_STEP", "Level", "no_program", "NOTHING", "Record", "record_rows", "State", "tile_plan",
           "tile_refusal", "TILINGS", "tiling_options", "Trace", "Unsupported"]

#: ``tiling`` option of the levels that tile: ``auto`` tiles what exceeds the chip (its array or
#: memories); ``off`` runs it untiled, as on a hypothetical chip large enough (docs/tiling.md)
TILINGS = ("auto", "off")


class Unsupported(ValueError):
    """A level refused a problem (``Level.supports``); the message is one line with the fix."""


_NO_CELLS = np.zeros(0, np.int64)


@dataclass(frozen=True)
class Record:
    """What ``advance`` records: the state after every ``every``-th step (0: nothing) of the
    ``cells`` given (None: every cell)."""

    every: int = 0
    cells: np.ndarray | None = None

    def cells_of(self, n_cells: int) -> np.ndarray:
        """The recorded cells as an int64 array (none when nothing is recorded)."""
        if self.every <= 0:
            return _NO_CELLS
        return np.arange(n_cells, dtype=np.int64) if self.cells is None else np.asarray(self.cells, np.int64)


NOTHING = Record()
EVERY_STEP = Record(every=1)


@dataclass
class State:
    """A level's state between ``advance`` calls.

    ``x``, ``w``: (L, n) arrays in the level's own units: raw int64 words for digital levels, float64
    otherwise (u and w = h v in m for deformation cells, x for first-order cells); ``steps``: steps
    done; ``events_per_cell``: saturation / wrap events per cell (digital levels); ``engine`` and
    ``inner``: the level's model object and its own state (private to the level); ``e``: a digital
    level's error-feedback remainders, part of the chip state like x and w.
    """

    problem: Problem
    level: str
    x: np.ndarray
    w: np.ndarray
    steps: int = 0
    events_per_cell: np.ndarray | None = None
    engine: Any = None
    inner: Any = None
    extra: dict = field(default_factory=dict)
    e: np.ndarray | None = None      # digital levels: (2, L, n) error-feedback remainders (zeros without it)


@dataclass
class Trace:
    """What one ``advance`` produced.

    ``at``: (rows,) the state's step count after each recorded step; ``x``, ``w``: (rows, L,
    n_rec) states there (level units; ``w`` None when the level has none); ``cells``: the recorded
    cells; ``events``: (steps,) events per step (digital levels, else None); ``cycles``: (steps,)
    clock cycles per step (levels with cycles, else None); ``event_total``: the sum of ``events``
    when the level counted it on the way (else None: summed when needed).
    """

    steps: int
    at: np.ndarray
    x: np.ndarray
    w: np.ndarray | None
    cells: np.ndarray
    events: np.ndarray | None = None
    cycles: np.ndarray | None = None
    event_total: int | None = None


class Level:
    """Base of the model levels (see the module docstring); subclasses set the class attributes
    and implement ``supports``, ``initial``, ``advance`` and ``si``."""

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    digital: ClassVar[bool] = False      # raw words, word-equal to the fixed-point reference
    has_cycles: ClassVar[bool] = False   # cycle records per step
    slow: ClassVar[bool] = False         # minutes for small nets (simulated HDL)
    chunk: ClassVar[int] = 500           # steps per driver chunk
    _accepted: weakref.ref | None = None  # the problem ``require`` accepted last

    def __init__(self, **options: Any) -> None:
        self.options = options

    @property
    def label(self) -> str:
        """Name plus the options that select a back end (for reports and test ids)."""
        opts = ",".join(f"{v}" for k, v in sorted(self.options.items()) if k in ("backend", "path", "simulator"))
        return f"{self.name}[{opts}]" if opts else self.name

    # -- the interface ------------------------------------------------------------------------
    def supports(self, problem: Problem) -> str | None:
        """None if this level can run ``problem``, else one line saying why not and what to do."""
        raise NotImplementedError

    def initial(self, problem: Problem, x: np.ndarray | None = None, w: np.ndarray | None = None) -> State:
        """The state at rest (or the first-order problem's x0), or from ``x`` / ``w`` (level units)."""
        raise NotImplementedError

    def advance(self, state: State, steps: int, loads: Loads | None = None, record: Record = NOTHING) -> Trace:
        """Run ``steps`` steps in place on ``state`` under ``loads`` (None: no forces)."""
        raise NotImplementedError

    def advance_held(self, state: State, steps: int, force: np.ndarray, force_limit: float,
                     u: np.ndarray, v: np.ndarray) -> tuple[Trace, int, int] | None:
        """A haptic tick in one call, where the level has such a path for ``state``: ``steps`` steps
        (nothing recorded) with ``force`` ((n, 3) N, float64, C order) held on its non-zero rows, the
        same words as ``advance`` with those rows as held loads; a component beyond ``force_limit``
        N saturates its word (an event of its cell each step); the SI state into u (m), v (m/s).
        Returns (trace, loaded rows or -1 - i when row i is NaN and no step ran, clipped words), or
        None: no such path (the caller gathers the loads and calls ``advance``)."""
        return None

    def si(self, problem: Problem, x: np.ndarray, w: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        """Level-unit arrays (..., L, n) to SI: (u m, v m/s) for deformation cells, (x, None) for
        first-order cells."""
        raise NotImplementedError

    # -- shared behaviour ---------------------------------------------------------------------
    def require(self, problem: Problem) -> None:
        """Raise ``Unsupported`` (one line) unless ``supports(problem)`` is None. The problem this
        level last accepted is not checked again (a run checks before it announces itself, then
        ``initial`` checks: at 256 x 256 the check of a chip's memories took 0.3 ms)."""
        if self._accepted is not None and self._accepted() is problem:
            return
        why = self.supports(problem)
        if why:
            raise Unsupported(f"--model {self.name}: {why}")
        self._accepted = weakref.ref(problem)

    def to_si(self, state: State) -> tuple[np.ndarray, np.ndarray | None]:
        """The state in SI units (see ``si``)."""
        return self.si(state.problem, state.x, state.w)

    def output(self, state: State) -> np.ndarray:
        """Output image (M, N) in [-1, 1] of a first-order problem: y = clip(x, -1, 1)."""
        x, _ = self.to_si(state)
        return np.clip(x, -1.0, 1.0).reshape(state.problem.image.shape)

    def settle(self, state: State, loads: Loads) -> bool:
        """Jump to the steady state under constant ``loads`` when the level has it in closed form
        (returns True); the others step to it (False)."""
        return False

    def left_out(self, state: State) -> list[str]:
        """What this level leaves out of the computation, as report lines."""
        return []

    def report(self, state: State) -> dict:
        """The level's own figures for the run report (cycles, timing ...)."""
        return {}


def no_program(problem: Problem, what: str, microarch: bool = False) -> str | None:
    """The refusal of a level that needs a digital chip's program (and, with ``microarch``, the
    chip's micro-architecture section), or None when the problem has them."""
    chip = problem.chip
    name = chip_label(chip)
    if problem.program is None:
        kind = chip.kind if chip is not None else "missing"
        alt = " or --model analog" if problem.kind == "first_order" else ""
        return (f"chip {name} is {kind}: {what} runs a digital chip's program; use a digital chip "
                f"(falcon-fpga, castle-asic, ideal-s28){alt}")
    if microarch and (chip is None or chip.microarch is None):
        return (f"chip {name} has no microarch section; {what} needs a digital chip with one "
                "(shipped: castle-asic, falcon-fpga)")
    return None


def tiling_options(level: str, tiling: str, halo: int | None) -> dict:
    """The validated ``tiling`` and ``halo`` options of a level that tiles (``halo``: cells of
    overlap, None for the level's rule)."""
    if tiling not in TILINGS:
        raise ValueError(f"{level} level: tiling must be one of {', '.join(TILINGS)}, got {tiling!r}")
    if halo is not None and (isinstance(halo, bool) or not isinstance(halo, int) or halo < 0):
        raise ValueError(f"{level} level: halo must be a whole number of cells >= 0, got {halo!r}")
    return {"tiling": tiling, "halo": halo}


def _tiling_args(problem: Problem, options: dict) -> tuple | None:
    """(program, micro-architecture, memories, halo, chip name) the planner needs, None when
    nothing is tiled (the chip has no memory section or ``tiling`` is off); ValueError on halo 0."""
    chip, prog = problem.chip, problem.program
    if options.get("tiling", "auto") == "off" or prog is None or chip is None or chip.memory is None \
            or chip.microarch is None:
        return None
    halo = options.get("halo")
    if halo == 0:
        raise ValueError("halo 0: a digital tile needs a halo of at least one cell per step of a round; give --halo 1 "
                         "or more")
    return prog, chip.microarch, chip.memory, halo, chip_label(chip)


def tile_plan(problem: Problem, options: dict):
    """The ``cnn_array.tiling.TilePlan`` of a digital problem too large for its chip's memories (None
    when it fits, the chip has no memory section or ``tiling`` is off); ValueError (one line) when
    it cannot be tiled."""
    args = _tiling_args(problem, options)
    if args is None:
        return None
    from cnn_array.tiling import plan
    return plan(*args)


def tile_refusal(problem: Problem, options: dict) -> str | None:
    """Why ``tile_plan`` would refuse ``problem`` (one line), or None, without the planner's search
    (``cnn_array.tiling.refusal``)."""
    try:
        args = _tiling_args(problem, options)
    except ValueError as exc:
        return str(exc)
    if args is None:
        return None
    from cnn_array.tiling import refusal
    return refusal(*args)


def chip_label(chip) -> str:
    """A chip as refusals name it: its name, and its file when it is not a shipped chip."""
    if chip is None:
        return "(none)"
    return chip.name if _shipped(chip.source) else f"{chip.name} ({chip.source})"


@lru_cache(maxsize=64)
def _shipped(source: str) -> bool:
    """Whether chip file ``source`` is one of the shipped chips (its path resolved once: 60 us)."""
    from cnn_array.chips import HERE
    return Path(source).resolve().parent == HERE


def record_rows(record: Record, k0: int, steps: int) -> np.ndarray:
    """The state's step counts recorded by an advance of ``steps`` from ``k0``: every
    ``record.every``-th step of the call."""
    if record.every <= 0:
        return _NO_CELLS
    return k0 + np.arange(record.every, steps + 1, record.every, dtype=np.int64)
