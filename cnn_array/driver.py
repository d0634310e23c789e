"""The one run driver: any level, stepped in checked chunks, with its trace.

``cnnchip run``, the studies and the haptic bridge all step levels through a ``Driver``:

- **chunks**: ``advance`` runs one chunk (a haptic tick, or up to ``CHUNK`` steps of a run) and
  checks it; ``run`` loops chunks to a step count or to steady state. With a trace every
  ``every`` steps the chunk length is a multiple of ``every`` (at least ``every``), so trace rows
  fall on the same steps however a run is split;
- **saturation storm**: a digital level whose events in a chunk exceed ``storm_fraction`` of the
  chunk's cell updates (saturation hides divergence in fixed point) is stopped;
- **divergence**: a non-digital level whose state is not finite, or exceeds ``growth_limit``
  (SI), is stopped, naming the first bad cell and layer;
- **steady state**: with ``steady_tol`` (m/s) a second-order run is steady ("reached") once it
  has stopped moving *and* the state is at the equilibrium of the continuous problem: the
  residual F - K u (float operator, dequantized state) displaces by at most ``static_tol`` of the
  static solution (``cnn_array.models.exact.Statics``; that displacement is the state's error
  against the exact static solution). Stopped moving: every velocity below ``steady_tol``, or on
  a digital level words that did not change over a chunk, or that moved over it by less than
  ``steady_tol`` x its duration or ``FLICKER_LSB`` state LSBs (words that flicker in a limit cycle
  or under dither never get an instantaneous speed of 0). Digital words that stop changing
  away from the equilibrium are "frozen" (the run stops; the residual is kept); at the step
  limit without either it is "not reached". A level with a closed-form steady state (the exact level) jumps to it ("closed form");
- **trace**: the recorded states (``Record``) converted to SI, with their times, per-step events
  and cycles, gathered into an ``Outcome``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from cnn_array.levels.base import NOTHING, Level, Record, State, Trace
from cnn_array.loads import Loads
from cnn_array.models.exact import Statics
from cnn_array.precision import DEFAULT_TOL
from cnn_array.problem import Problem

__all__ = ["Checks", "CHUNK", "chunk_length", "Driver", "FLICKER_LSB", "growth_limit", "Outcome", "STORM_FRACTION"]

FLICKER_LSB = 4            # digital words moving by at most this many state LSBs over a chunk are still

CHUNK = 500                 # steps between run-time checks
STORM_FRACTION = 0.1        # saturation events per cell update in a chunk that stop a run


@dataclass(frozen=True)
class Checks:
    """The run-time checks of a driver (see the module docstring); None switches one off."""

    storm_fraction: float | None = STORM_FRACTION
    growth_limit: float | None = None      # SI: |u| (m) or |x| beyond which a run diverged
    steady_tol: float | None = None        # m/s
    static_tol: float = DEFAULT_TOL        # steady: residual displacement over the static solution


@dataclass
class Outcome:
    """What a driven run produced: the final state, the trace in SI, and how the run ended.

    ``t`` (rows,) s (or tau) of the trace rows; ``u`` (rows, L, n_rec) SI states at the recorded
    ``cells``; ``events`` / ``cycles`` (steps,) per step where the level has them; ``stopped``:
    why the run stopped early ("" if it did not); ``steady``: None (not asked), "reached",
    "frozen", "not reached" or "closed form"; ``residual``: with ``steady``, how far the final
    state is from equilibrium (``Driver.residual``); ``wall_s``: host time of the stepping.
    """

    state: State
    steps: int
    t: np.ndarray
    u: np.ndarray
    cells: np.ndarray
    events: np.ndarray | None
    cycles: np.ndarray | None
    stopped: str = ""
    steady: str | None = None
    wall_s: float = 0.0
    residual: dict | None = None


def growth_limit(problem: Problem) -> float | None:
    """|u| (m) beyond which a second-order float run has diverged: 10^6 x the program's range."""
    prog = problem.program
    if problem.kind != "second_order" or prog is None:
        return None
    return 1e6 * prog.u_scale * prog.formats.state.max_value


def chunk_length(chunk: int, every: int) -> int:
    """Steps per chunk: ``chunk``, rounded down to a multiple of ``every`` (at least ``every``)."""
    if every <= 0:
        return max(1, chunk)
    return max(every, chunk - chunk % every)


@dataclass
class Driver:
    """One checked run of ``level`` on a problem (or from a given ``state``)."""

    level: Level
    problem: Problem | None = None
    state: State | None = None
    record: Record = NOTHING
    checks: Checks = field(default_factory=Checks)
    keep: bool = True            # keep per-step events and cycles for the Outcome (False: a loop that runs for hours)
    statics: Statics | None = None    # the problem's factorised K for the steady residual (built when first needed)

    def __post_init__(self) -> None:
        if self.state is None:
            self.state = self.level.initial(self.problem)
        self.problem = self.state.problem
        self.stopped = ""
        self.clipped_inputs = 0      # force words saturated at the input (see _book_clipped)
        p = self.problem.program
        # the largest force a host write represents, N (None: no force input)
        self._force_limit = p.f_scale * p.formats.state.max_value if p is not None and p.kind == "second_order" \
            else None
        self.steady: str | None = None
        self.wall_s = 0.0
        self._residual: dict | None = None
        self._t: list[np.ndarray] = []
        self._u: list[np.ndarray] = []
        self._ev: list[np.ndarray] = []
        self._cyc: list[np.ndarray] = []

    # -- one chunk -------------------------------------------------------------------------------
    def advance(self, steps: int, loads: Loads | None = None) -> Trace:
        """Advance ``steps`` steps under ``loads``, record and check them (sets ``stopped``)."""
        t0 = time.perf_counter()
        k0 = self.state.steps
        tr = self.level.advance(self.state, steps, loads, self.record)
        if loads is not None and self.level.digital and len(loads):
            self._book_clipped(loads, k0, steps)
        self.wall_s += time.perf_counter() - t0
        if tr.at.size:
            u, _ = self.level.si(self.problem, tr.x, tr.w)
            self._u.append(u)
            self._t.append(tr.at * self.problem.h)
        if self.keep and tr.events is not None:
            self._ev.append(tr.events)
        if self.keep and tr.cycles is not None:
            self._cyc.append(tr.cycles)
        self._check(tr)
        return tr

    def advance_held(self, steps: int, force: np.ndarray, u: np.ndarray, v: np.ndarray) -> int | None:
        """Advance ``steps`` steps with ``force`` ((n, 3) N, float64, C order) held on its non-zero
        rows, in one call of the level (``Level.advance_held``: a haptic tick), checked as
        ``advance`` checks a chunk; the SI state into u (m), v (m/s). Returns the loaded rows (-1 - i:
        row i is NaN, no step ran), or None when the level has no such path or the driver records
        (then gather the loads and call ``advance``)."""
        if self.record.every > 0 or self._force_limit is None:
            return None
        t0 = time.perf_counter()
        out = self.level.advance_held(self.state, steps, force, self._force_limit, u, v)
        if out is None:
            return None
        tr, rows, clipped = out
        self.clipped_inputs += clipped
        self.wall_s += time.perf_counter() - t0
        if self.keep and tr.steps:
            self._ev.append(tr.events)
        self._check(tr)
        return rows

    def _book_clipped(self, loads: Loads, k0: int, steps: int) -> None:
        """Force words the host write saturates (a force beyond the program's input range, f_scale x
        the state format's largest value) count as saturation events of their cells, and in
        ``clipped_inputs``: the chip saw a smaller force than was asked for."""
        lim = self._force_limit
        if lim is None or not np.abs(loads.force).max(initial=0.0) > lim:     # the common case: one max per chunk
            return
        p = self.problem.program
        over = (np.abs(loads.sample(k0, steps, p.h)) > lim).sum(axis=(0, 2))      # per load
        if self.state.events_per_cell is not None:
            np.add.at(self.state.events_per_cell, loads.cells, over)
        self.clipped_inputs += int(over.sum())

    def _check(self, tr: Trace) -> None:
        st, p, c = self.state, self.problem, self.checks
        if tr.events is not None and c.storm_fraction is not None:
            ev = int(tr.events.sum()) if tr.event_total is None else tr.event_total
            if ev > c.storm_fraction * tr.steps * p.n_layers * p.n_cells:
                worst = int(np.argmax(st.events_per_cell)) if st.events_per_cell is not None else -1
                self.stopped = (f"saturation storm at step {st.steps}: {ev} events in {tr.steps} steps; "
                                f"worst cell {worst}")
        if not self.level.digital:
            x = st.x
            bad = ~np.isfinite(x)
            if c.growth_limit is not None:
                with np.errstate(invalid="ignore"):
                    bad |= np.abs(x) > c.growth_limit
            if bad.any():
                layer, cell = (int(v) for v in np.argwhere(bad)[0])
                lim = f" or |x| > {c.growth_limit:.3g}" if c.growth_limit is not None else ""
                self.stopped = f"divergence at step {st.steps}: cell {cell}, layer {layer} (not finite{lim})"

    def residual(self, loads: Loads | None) -> dict | None:
        """How far the state is from the equilibrium of the continuous problem under the loads of
        this step: max |F - K u| (N), the displacement K^-1 (F - K u) it implies (m) and that over
        the largest static displacement. None for first-order problems."""
        p = self.problem
        if p.kind != "second_order" or p.template is None:
            return None
        if self.statics is None:
            self.statics = Statics(p.template)
        F = np.zeros((p.n_layers, p.n_cells))
        if loads is not None and len(loads):
            np.add.at(F.T, loads.cells, loads.sample(self.state.steps, 1, p.h)[0])
        u, _ = self.level.to_si(self.state)
        r, du, rel = self.statics.error(u, F)
        return {"force_n": r, "displacement_m": du, "relative": rel, "tol": self.checks.static_tol}

    def _words(self) -> tuple[np.ndarray, ...] | None:
        """A copy of a digital state's words (None for float levels)."""
        if not self.level.digital:
            return None
        return tuple(np.array(a) for a in (self.state.x, self.state.w, self.state.e) if a is not None)

    def _lsb_m(self) -> float:
        """One state LSB of a second-order program, in metres (0 without a program)."""
        prog = self.problem.program
        return 0.0 if prog is None or prog.kind != "second_order" else float(prog.formats.state.lsb * prog.u_scale)

    def speed(self) -> float:
        """Largest |v| (m/s) of a second-order state (0 for first-order cells)."""
        _, v = self.level.to_si(self.state)
        return 0.0 if v is None else float(np.abs(v).max(initial=0.0))

    # -- a whole run -----------------------------------------------------------------------------
    def run(self, total: int, loads: Loads | None = None, progress: bool = False, label: str = "") -> Outcome:
        """Advance up to ``total`` steps in checked chunks (stopping early on a failed check or,
        with ``steady_tol``, at steady state) and return the ``Outcome``."""
        tol = self.checks.steady_tol
        if tol is not None and loads is not None and self.level.settle(self.state, loads):
            self.steady = "closed form"
            return self.outcome()
        chunk = chunk_length(self.level.chunk, self.record.every)
        from tqdm import tqdm
        bar = tqdm(total=total, desc=label or self.level.name, unit="step", disable=not progress, leave=False)
        done = 0
        try:
            while done < total and not self.stopped:
                k = min(chunk, total - done)
                before = self._words() if tol is not None else None
                u0 = np.array(self.level.to_si(self.state)[0]) if before is not None else None
                self.advance(k, loads)
                done += k
                bar.update(k)
                if tol is None or self.stopped:
                    continue
                after = self._words()
                frozen = before is not None and all(np.array_equal(a, b) for a, b in zip(before, after))
                still = self.speed() < tol
                if u0 is not None and not still:    # digital words may flicker by LSBs (a limit cycle, dither):
                    drift = np.abs(np.asarray(self.level.to_si(self.state)[0]) - u0).max(initial=0.0)
                    still = drift < max(tol * k * self.problem.h, FLICKER_LSB * self._lsb_m())
                if frozen or still:
                    self._residual = self.residual(loads)
                    if self._residual is None or self._residual["relative"] <= self.checks.static_tol:
                        self.steady = "reached"
                        break
                    if frozen:
                        self.steady = "frozen"
                        break
        finally:
            bar.close()
        if tol is not None and self.steady is None:
            self.steady = "not reached"
            self._residual = self.residual(loads)
        return self.outcome()

    def outcome(self) -> Outcome:
        """The run so far as an ``Outcome``."""
        p = self.problem
        rc = self.record.cells_of(p.n_cells) if self.record.every > 0 else np.zeros(0, np.int64)
        u = np.concatenate(self._u) if self._u else np.zeros((0, p.n_layers, rc.size))
        return Outcome(self.state, self.state.steps, np.concatenate(self._t) if self._t else np.zeros(0), u, rc,
                       np.concatenate(self._ev) if self._ev else None,
                       np.concatenate(self._cyc) if self._cyc else None, self.stopped, self.steady, self.wall_s,
                       self._residual)
