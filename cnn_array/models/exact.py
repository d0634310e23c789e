"""Exact reference for linear second-order scenes: modal closed form and statics.

M u'' + C u' + K u = F(t) with M lumped, C = alpha M (mass-proportional damping) and fixed cells
removed (Dirichlet u = 0), so the generalised eigenvectors of (K, M) decouple every mode:
q'' + alpha q' + w^2 q = f_k(t). Each mode is solved in closed form for the load profiles
scenes use (step, ramp-and-hold, sine), with the roots lambda = -alpha/2 +- sqrt(alpha^2/4 - w^2)
(complex arithmetic covers under-, over-damped and unstable modes). Dense eigen-decomposition:
meant for nets up to a few thousand unknowns.
"""
from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from templates.template import Template

__all__ = ["equilibrium", "MAX_EXACT_DOFS", "ModalSolution", "Statics"]

MAX_EXACT_DOFS = 6000


def _free(t: Template) -> np.ndarray:
    return np.tile(~t.fixed, t.n_layers)


_SINGULAR = "equilibrium: K is singular on the free cells; the net is not held, add fixed cells"


class Statics:
    """The equilibrium K u = F of a template's free cells (one sparse LU, reused for every solve)."""

    def __init__(self, t: Template) -> None:
        self.t = t
        self.free = _free(t)
        self.K = t.stiffness_matrix().tocsr()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.lu = spla.splu(self.K[self.free][:, self.free].tocsc())
        except RuntimeError:
            raise ValueError(_SINGULAR) from None

    def solve(self, F: np.ndarray) -> np.ndarray:
        """Static displacement (L, n) m under forces F (L, n) N (fixed cells at 0)."""
        u = np.zeros(self.free.size)
        u[self.free] = self.lu.solve(np.asarray(F, np.float64).ravel()[self.free])
        if not np.all(np.isfinite(u)):
            raise ValueError(_SINGULAR)
        return u.reshape(self.t.n_layers, self.t.n_cells)

    def residual(self, u: np.ndarray, F: np.ndarray) -> np.ndarray:
        """F - K u (L, n) N on the free cells (0 on fixed cells): the unbalanced force of state u (m)."""
        r = np.asarray(F, np.float64).ravel() - self.K @ np.asarray(u, np.float64).ravel()
        r[~self.free] = 0.0
        return r.reshape(self.t.n_layers, self.t.n_cells)

    def error(self, u: np.ndarray, F: np.ndarray) -> tuple[float, float, float]:
        """(max |F - K u| N, max |K^-1 (F - K u)| m, the latter over max |K^-1 F|): how far state u
        is from the equilibrium under F, as a force and as a displacement."""
        r = self.residual(u, F)
        du = self.solve(r)
        ref = float(np.abs(self.solve(F)).max())
        return float(np.abs(r).max()), float(np.abs(du).max()), float(np.abs(du).max() / ref) if ref > 0 else 0.0


def equilibrium(t: Template, F: np.ndarray) -> np.ndarray:
    """Static displacement (L, n) m solving K u = F on the free cells (sparse direct solve)."""
    return Statics(t).solve(F)


class ModalSolution:
    """Closed-form response of a template to loads with step / ramp / sine time profiles."""

    def __init__(self, t: Template, alpha: float):
        free = _free(t)
        nf = int(free.sum())
        if nf > MAX_EXACT_DOFS:
            raise ValueError(f"exact model: {nf} unknowns exceed {MAX_EXACT_DOFS}; use --model float for this net")
        K = t.stiffness_matrix().toarray()[np.ix_(free, free)]
        m = t.mass_vector()[free]
        Ks = (K + K.T) / 2 / np.sqrt(np.outer(m, m))        # M^-1/2 K M^-1/2 (symmetric)
        w2, Q = sla.eigh(Ks)
        if np.min(np.abs(w2)) < 1e-9 * np.max(np.abs(w2)):
            raise ValueError("exact model: K has a zero mode on the free cells; the net is not held, add fixed cells")
        self.t, self.free, self.alpha = t, free, float(alpha)
        self.phi = Q / np.sqrt(m)[:, None]                   # M-orthonormal modes
        self.w2 = w2
        disc = np.sqrt((alpha * alpha / 4 - w2).astype(complex))
        self.l1, self.l2 = -alpha / 2 + disc, -alpha / 2 - disc

    def _unit_step(self, t: float) -> np.ndarray:
        l1, l2 = self.l1, self.l2
        return np.real((1 + (l2 * np.exp(l1 * t) - l1 * np.exp(l2 * t)) / (l1 - l2)) / self.w2)

    def _unit_ramp(self, t: float) -> np.ndarray:
        """Response to f = t (the integral of the step response)."""
        if t <= 0:
            return np.zeros_like(self.w2)
        l1, l2 = self.l1, self.l2
        v = t + (l2 / l1 * (np.exp(l1 * t) - 1) - l1 / l2 * (np.exp(l2 * t) - 1)) / (l1 - l2)
        return np.real(v / self.w2)

    def _unit_sine(self, t: float, om: float) -> np.ndarray:
        """Response to f = sin(om t) from rest."""
        l1, l2 = self.l1, self.l2
        H = 1.0 / (self.w2 - om * om + 1j * self.alpha * om)    # steady complex gain
        qp0, dqp0 = np.imag(H), om * np.real(H)                  # particular Im(H e^{i om t}) at 0
        c1 = (-dqp0 + l2 * qp0) / (l1 - l2)
        c2 = -qp0 - c1
        return np.real(np.imag(H * np.exp(1j * om * t)) + c1 * np.exp(l1 * t) + c2 * np.exp(l2 * t))

    def modal_forces(self, loads: list) -> list[tuple[np.ndarray, dict]]:
        """(modal force (modes,) N, profile) of ``loads`` [(cell, force (L,), profile dict)], loads
        with the same profile summed: a load enters through the mode-shape rows of its own cell's
        free layers only. Build once per load schedule and pass to ``response``."""
        L, n = self.t.n_layers, self.t.n_cells
        row = np.cumsum(self.free) - 1                      # flat (layer, cell) index -> free row
        groups: dict[tuple, tuple[np.ndarray, dict]] = {}
        for cell, force, prof in loads:
            idx = np.arange(L) * n + cell
            keep = self.free[idx]
            fk = np.asarray(force, np.float64)[keep] @ self.phi[row[idx[keep]]]
            key = tuple(sorted((k, str(v)) for k, v in prof.items()))
            if key in groups:
                groups[key] = (groups[key][0] + fk, prof)
            else:
                groups[key] = (fk, prof)
        return list(groups.values())

    def displacement(self, t: float, loads: list) -> np.ndarray:
        """u(t) (L, n) m for loads [(cell, force (L,), profile dict)] starting from rest at t = 0."""
        return self.response(t, self.modal_forces(loads))

    def response(self, t: float, forces: list[tuple[np.ndarray, dict]]) -> np.ndarray:
        """u(t) (L, n) m from rest at t = 0 under ``forces`` = ``modal_forces(loads)``."""
        L, n = self.t.n_layers, self.t.n_cells
        q = np.zeros_like(self.w2)
        for fk, prof in forces:
            kind = prof.get("kind", "step")
            if kind == "step":
                q += fk * self._unit_step(t)
            elif kind == "ramp":
                T = float(prof["t_ramp"])
                q += fk / T * (self._unit_ramp(t) - self._unit_ramp(t - T))
            elif kind == "sine":
                q += fk * self._unit_sine(t, 2 * np.pi * float(prof["freq"]))
            else:
                raise ValueError(f"exact model: unknown load profile {kind!r}")
        u = np.zeros(L * n)
        u[self.free] = self.phi @ q
        return u.reshape(L, n)
