"""The analog level: an ACE16k-class array, continuous time with the chip's non-idealities.

The template goes onto the coefficient DACs, the image through the input DAC, the transient runs
with mismatch and noise (``cnn_array.analog.AnalogArray``, seeded per die), and the output comes
through the output ADC. A "step" of this level is the card's h of continuous time (tau); the
array integrates it in its own internal steps. First-order (image) problems only.

An image larger than the array runs window by window on the same die (``cnn_array.analog.tiling``;
``halo`` sets the overlap, ``tiling="off"`` refuses such an image); the report's ``tiling`` holds
the windows, the host transfers, the time and the measured tile-border effect (docs/tiling.md).
"""
from __future__ import annotations

import numpy as np

from cnn_array.analog import AnalogArray, AnalogParams, params_from_chip
from cnn_array.analog.tiling import TiledArray, axis_windows, influence_halo
from cnn_array.levels.base import NOTHING, Level, Record, State, Trace, chip_label, record_rows, tiling_options
from cnn_array.loads import Loads
from cnn_array.problem import Problem

__all__ = ["AnalogLevel"]


class AnalogLevel(Level):
    """Mixed-signal CNN array model (options: ``seed``, the die, default the chip YAML's;
    ``params``, an ``AnalogParams`` that replaces the chip's figures, e.g. an ideal array;
    ``tiling``, ``halo`` for images larger than the array)."""

    name = "analog"
    summary = "analog array: DAC-grid template, mismatch, noise, rails and I/O converters, continuous time"

    def __init__(self, seed: int | None = None, params: AnalogParams | None = None, tiling: str = "auto",
                 halo: int | None = None, **options) -> None:
        super().__init__(seed=seed, params=params, **tiling_options("analog", tiling, halo), **options)

    def supports(self, problem: Problem) -> str | None:
        chip = problem.chip
        if self.options["params"] is None and (chip is None or chip.kind != "analog"):
            name = chip_label(chip)
            kind = chip.kind if chip is not None else "missing"
            return f"chip {name} is {kind}: the analog model runs an analog array (shipped: ace16k); add --chip ace16k"
        if problem.kind != "first_order":
            return (f"the analog model runs image scenes (first-order, space-invariant 3 x 3 templates); "
                    f"{problem.name} is a deformation scene (three coupled second-order layers)")
        p = self._params(problem)
        m, n = problem.image.shape
        if np.shape(problem.card.A) != (3, 3):
            return f"only 3 x 3 templates are wired on {p.name}, got {np.shape(problem.card.A)}"
        if self._tiled(problem):
            if self.options["tiling"] == "off":
                return (f"image {m} x {n} does not fit the {p.rows} x {p.cols} array of {p.name}, and tiling is off; "
                        f"use an image of at most {p.rows} x {p.cols}, or tiling auto")
            halo = self.options["halo"]
            try:
                for size, cells in ((m, p.rows), (n, p.cols)):
                    axis_windows(size, cells, influence_halo(problem.card) if halo is None else halo)
            except ValueError as exc:
                return str(exc)
        return None

    def initial(self, problem: Problem, x: np.ndarray | None = None, w: np.ndarray | None = None) -> State:
        self.require(problem)
        arr = AnalogArray(self._params(problem), self.options["seed"])
        if self._tiled(problem):
            arr = TiledArray(arr, self.options["halo"])
        op = arr.prepare(problem.card, problem.image, None if x is None else np.reshape(x, problem.image.shape),
                         image=problem.image)
        L, n = 1, problem.n_cells
        return State(problem, self.name, op.x.reshape(L, n), np.zeros((L, n)), 0, None, arr, op)

    def advance(self, state: State, steps: int, loads: Loads | None = None, record: Record = NOTHING) -> Trace:
        if loads is not None and len(loads):
            raise ValueError("first-order cells have no force input; pass loads=None")
        p, arr, op = state.problem, state.engine, state.inner
        at = record_rows(record, state.steps, steps)
        rc = record.cells_of(p.n_cells)
        prev, rows = state.steps, []
        for k in [*at, state.steps + steps]:
            if k > prev:
                arr.settle(op, (k - prev) * p.h)
            prev = k
            rows.append(state.x[:, rc].copy())
        state.steps += steps
        return Trace(steps, at, np.array(rows[:-1]).reshape(at.size, 1, rc.size), None, rc)

    def _params(self, problem: Problem) -> AnalogParams:
        return self.options["params"] or params_from_chip(problem.chip)

    def _tiled(self, problem: Problem) -> bool:
        """Whether the problem's image is larger than the array (then it runs window by window)."""
        p = self._params(problem)
        m, n = problem.image.shape
        return m > p.rows or n > p.cols

    def si(self, problem, x, w):
        return x, None

    def output(self, state: State) -> np.ndarray:
        """The output image through the array's output ADC."""
        return state.engine.read(state.inner)

    def left_out(self, state: State) -> list[str]:
        prog = state.inner.program
        zero_taps = int(np.count_nonzero(prog["A"] == 0) + np.count_nonzero(prog["B"] == 0))
        left = [f"{zero_taps} zero taps of 18 (no DAC load, no multiplier path)"]
        if not np.any(prog["B"]):
            left.append("no input path (B = 0): the input image is not loaded unless it is x0")
        if state.engine.params.noise_rms == 0:
            left.append("no state noise (noise.state_rms = 0)")
        return left

    def report(self, state: State) -> dict:
        arr, op = state.engine, state.inner
        prog = op.program
        timing = arr.timing(op)
        out = {}
        if isinstance(arr, TiledArray):
            if "tiling" not in state.extra:
                state.extra["tiling"] = arr.report(op)
            out["tiling"] = state.extra["tiling"]
        out["analog"] = {"chip": arr.params.name, "seed": arr.seed, "latency_s": timing.latency_s,
                         "timing_s": timing.stages, "steps": op.steps, "dt_tau": op.dt_tau,
                         "t_end_tau": op.t_tau, "weight_range": prog["weight_range"],
                         "bias_range": prog["bias_range"], "saturated_coefficients": prog["saturated"],
                         "coef_max_abs_error": prog["coef_max_abs_error"],
                         "A": prog["A"].tolist(), "B": prog["B"].tolist(), "z": prog["z"]}
        return out
