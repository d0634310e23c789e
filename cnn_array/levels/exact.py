"""The exact level: the continuous-time reference (closed form where there is one).

- Deformation cells: M u'' + C u' + K u = F(t) solved mode by mode in closed form for step, ramp
  and sine load profiles from rest (``cnn_array.models.exact.ModalSolution``; dense, up to
  ``MAX_EXACT_DOFS`` unknowns), and the static solution K u = F for steady-state runs (sparse).
- First-order cells: the continuous Chua-Yang array integrated by scipy's DOP853 at rtol 1e-9
  (``cnn_array.models.firstorder_reference``), piece by piece between recorded steps.

A "step" of this level is the problem's h of continuous time; nothing is discretised.
"""
from __future__ import annotations

import numpy as np

from cnn_array.levels.base import NOTHING, Level, Record, State, Trace, record_rows
from cnn_array.loads import CLOSED_FORM, Loads
from cnn_array.models.exact import MAX_EXACT_DOFS, ModalSolution, equilibrium
from cnn_array.models.firstorder_reference import run_reference
from cnn_array.problem import Problem

__all__ = ["ExactLevel"]


class ExactLevel(Level):
    """Continuous-time reference solution (closed form / high-order adaptive integration)."""

    name = "exact"
    summary = "continuous-time reference: modal closed form, statics, or DOP853 for first-order cells"

    def supports(self, problem: Problem) -> str | None:
        if problem.kind == "first_order":
            return None if problem.card is not None else \
                "the exact model of a first-order problem needs its template card (an image scene)"
        if problem.template is None:
            return "the exact model needs the physical operator (a deformation scene's template), not a program alone"
        if problem.steady:
            return None
        free = int((~problem.template.fixed).sum()) * problem.n_layers
        if free > MAX_EXACT_DOFS:
            return (f"{free} unknowns exceed the {MAX_EXACT_DOFS} of the dense modal solution; "
                    "use --model float, or until: steady (sparse statics)")
        bad = [p["kind"] for p in problem.loads.profiles if p["kind"] not in CLOSED_FORM]
        if bad:
            return f"load profile {bad[0]!r} has no closed form here; the exact model evaluates {', '.join(CLOSED_FORM)}"
        return None

    def initial(self, problem: Problem, x: np.ndarray | None = None, w: np.ndarray | None = None) -> State:
        self.require(problem)
        L, n = problem.n_layers, problem.n_cells
        if problem.kind == "first_order":
            x0 = problem.x0 if x is None else x
            return State(problem, self.name, np.array(x0, np.float64).reshape(L, n), np.zeros((L, n)))
        if x is not None or w is not None:
            raise ValueError("exact level: deformation runs start from rest (the closed form is from rest)")
        return State(problem, self.name, np.zeros((L, n)), np.zeros((L, n)), extra={"loads": None})

    def advance(self, state: State, steps: int, loads: Loads | None = None, record: Record = NOTHING) -> Trace:
        p = state.problem
        at = record_rows(record, state.steps, steps)
        rc = record.cells_of(p.n_cells)
        if p.kind == "first_order":
            if loads is not None and len(loads):
                raise ValueError("first-order cells have no force input; pass loads=None")
            prev, rows = state.steps, []
            for k in [*at, state.steps + steps]:
                if k > prev:
                    x = run_reference(p.card, p.image, state.x.reshape(p.image.shape), (k - prev) * p.h)
                    state.x[:] = x.reshape(state.x.shape)
                prev = k
                rows.append(state.x[:, rc].copy())
            state.steps += steps
            return Trace(steps, at, np.array(rows[:-1]).reshape(at.size, 1, rc.size), None, rc)
        loads = loads if loads is not None else Loads.none(p.n_layers)
        if state.extra["loads"] is None:
            state.extra["loads"] = loads
        elif not state.extra["loads"].same_as(loads):
            raise ValueError("exact level: a run evaluates one load schedule from rest (closed form); "
                             "pass the same Loads to every advance")
        if state.engine is None:
            state.engine = ModalSolution(p.template, p.damping)
        ms = state.engine
        mf = ms.modal_forces([(int(c), f, prof) for c, f, prof in zip(loads.cells, loads.force, loads.profiles)])
        tu = np.array([ms.response(k * p.h, mf)[:, rc] for k in at]).reshape(at.size, p.n_layers, rc.size)
        state.steps += steps
        T = state.steps * p.h
        eps = 1e-6 * T
        state.x[:] = ms.response(T, mf)
        state.w[:] = p.h * (ms.response(T + eps, mf) - ms.response(T - eps, mf)) / (2 * eps)
        return Trace(steps, at, tu, None, rc)

    def settle(self, state: State, loads: Loads) -> bool:
        p = state.problem
        if p.kind == "first_order":
            return False
        state.x[:] = equilibrium(p.template, loads.peak(p.n_cells))
        state.w[:] = 0.0
        return True

    def si(self, problem, x, w):
        if problem.kind == "first_order":
            return x, None
        return x, None if w is None else w / problem.h
