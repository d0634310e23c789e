"""How precise a fixed-point deformation program is, before and after a run (docs/precision.md).

Before a run, from the program alone (``predict``): the static error of the chip's equilibrium
against the exact static solution of the continuous problem, split in two parts.

- **coefficient rounding** (computed, not bounded): the static solution of the quantized operator
  (dequantized tap, input and force words) against the float operator's;
- **deadband** (bounded; 0 with error-feedback rounding, whose frozen states sit at the chip's
  equilibrium exactly): a state where the digital words stop changing satisfies, per free cell,
  |w| <= rho q_u (u no longer moves) and |acc - w| <= rho q_w (w no longer moves), so its residual
  |C u + b F| <= rho (q_w + (1 - d) q_u) per cell (q_u, q_w the state and velocity LSB in state
  units, d the self coefficient, rho 1/2 for round-to-nearest and 1 for directed rounding). The
  displacement this residual can cause is at most max_j sum_i |C^-1|_ji Rbar_i (exact up to
  ``DENSE_UNKNOWNS``, a Higham-Tisseur 1-norm estimate beyond).

Their sum is the predicted bound, relative to the largest static displacement. The run is refused
above ``tol`` unless accepted (``cnnchip run --accept-imprecise``). After a run ``Statics`` measures
the residual F - K u of the continuous problem (float operator, dequantized state) and the
displacement it implies (``cnn_array.models.exact.Statics``), which is what "steady" means
(``cnn_array.driver``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cnn_array.models.exact import Statics
from fixedpoint import to_float
from templates.program import Program
from templates.template import Template

__all__ = ["DEFAULT_TOL", "DENSE_UNKNOWNS", "Precision", "predict"]

DEFAULT_TOL = 1e-2          # static error tolerance, relative to the largest static displacement
DENSE_UNKNOWNS = 3000       # free unknowns up to which the deadband bound is computed exactly
_NEAREST = ("half_even", "half_up", "half_down", "half_zero", "half_away")


@dataclass(frozen=True)
class Precision:
    """The predicted static precision of a deformation program under its peak loads (see the module).

    Errors are relative to ``u_ref_m``, the largest static displacement of the exact problem.
    """

    tol: float
    u_ref_m: float
    coefficient_error: float           # static solution of the quantized operator vs the exact one
    deadband_error: float              # bound on what the deadband residual can add
    bound: float                       # coefficient_error + deadband_error
    bound_exact: bool                  # deadband part computed exactly (False: 1-norm estimate)
    deadband_force_max_n: float        # largest per-cell residual a frozen state may keep, N
    deadband_force_median_n: float
    dead_taps: int                     # non-zero float taps that rounded to zero
    taps: int                          # non-zero float taps
    saturated_taps: int = 0            # taps beyond the coefficient range (clipped: another operator)
    state_lsb_m: float = 0.0           # the smallest displacement change a state word can make, m
    zero_loads: list = field(default_factory=list)       # loaded vertices whose force words are all 0
    saturated: bool = False            # the static response exceeds the state range
    chip: str = ""
    tap_scaling: str = "none"          # the chip's settings, so a fix never names one already set
    noise_shaping: str = "none"

    @property
    def dead_tap_share(self) -> float:
        return self.dead_taps / self.taps if self.taps else 0.0

    @property
    def imprecise(self) -> bool:
        return bool(self.bound > self.tol or self.saturated or self.zero_loads or self.saturated_taps)

    def warnings(self) -> list[str]:
        """One line per precision problem (empty when the bound is within ``tol``)."""
        out = []
        if not np.isfinite(self.coefficient_error):
            out.append(f"the quantized operator on {self.chip} is singular ({self.dead_taps} of {self.taps} taps round "
                       "to zero): the chip has no equilibrium to settle to; use wider coefficient words, "
                       "arithmetic.tap_scaling: auto, a larger dt or another chip")
        elif self.bound > self.tol:
            out.append(f"predicted static error {self.bound:.3g} of the largest static displacement exceeds tol "
                       f"{self.tol:g} on {self.chip} (coefficient rounding {self.coefficient_error:.3g}, deadband "
                       f"{self.deadband_error:.3g}; {self.dead_taps} of {self.taps} taps round to zero); "
                       f"{self.fix()}")
        if self.saturated_taps:
            out.append(f"{self.saturated_taps} taps exceed the coefficient range of {self.chip} and are clipped, so the "
                       "chip runs another operator (its step may not even be stable); "
                       + ("set arithmetic.tap_scaling: auto, " if self.tap_scaling != "auto" else "")
                       + "use more integer bits in coef, or a smaller dt")
        if self.saturated:
            out.append(f"the static response exceeds the state range of {self.chip}: its words saturate; "
                       "raise the state scale (more integer bits)")
        if self.zero_loads:
            out.append(f"the loads on vertices {self.zero_loads} quantize to zero force words on {self.chip}: "
                       "the chip does not see them; use a chip with more state bits")
        return out

    def fix(self) -> str:
        """What to change, from the larger part of the bound."""
        if self.coefficient_error >= self.deadband_error:
            scale = "set arithmetic.tap_scaling: auto, " if self.tap_scaling != "auto" else ""
            return f"coefficient rounding dominates: {scale}use wider coefficient words, or another chip"
        shape = "set arithmetic.noise_shaping: error_feedback, " if self.noise_shaping == "none" else ""
        return (f"the deadband dominates: {shape}use more state / velocity fractional bits, a larger dt (the "
                "deadband force grows as 1 / dt^2), or another chip")

    def as_dict(self) -> dict:
        return {"tol": self.tol, "u_ref_m": self.u_ref_m, "coefficient_error": self.coefficient_error,
                "deadband_error": self.deadband_error, "predicted_bound": self.bound,
                "bound_exact": self.bound_exact, "deadband_force_max_n": self.deadband_force_max_n,
                "deadband_force_median_n": self.deadband_force_median_n, "dead_taps": self.dead_taps,
                "state_lsb_m": self.state_lsb_m, "taps": self.taps, "saturated_taps": self.saturated_taps,
                "dead_tap_share": self.dead_tap_share, "zero_loads": list(self.zero_loads),
                "saturated": self.saturated, "imprecise": self.imprecise}


def _deadband_residual(prog: Program) -> np.ndarray:
    """Rbar (L n,) state units: the largest |C u + b F| per cell a frozen state can keep. 0 with
    error feedback: a state whose words and remainders all stop changing has acc = w 2^d exactly
    and w = 0, so C u + b F = 0: it sits at the chip's equilibrium (docs/precision.md). 0 with
    dither too: the offsets change every step, so no state stays inside the deadband (what the
    state's flicker costs is measured after the run, by the residual)."""
    f = prog.formats
    if prog.datapath.ef or prog.datapath.dither:
        return np.zeros(prog.n_layers * prog.n_cells)
    rho = 0.5 if f.rounding in _NEAREST else 1.0
    d = to_float(prog.self_coef, f.coef).ravel()
    q_u = f.state.lsb if f.vel.frac_bits > f.state.frac_bits else 0.0    # coarser w: u moves at any w != 0
    return rho * (f.vel.lsb + np.abs(1.0 - d) * q_u)


def _worst_response(C: sp.csc_matrix, lu, R: np.ndarray) -> tuple[float, bool]:
    """max_j sum_i |C^-1|_ji R_i and whether it is exact (dense inverse) or estimated (onenormest
    of diag(R) C^-T, whose 1-norm is that infinity norm; ``lu`` the factors of C)."""
    n = C.shape[0]
    if not R.any():                     # error feedback, dither: no deadband, nothing to invert
        return 0.0, True
    if n <= DENSE_UNKNOWNS:
        G = np.linalg.inv(C.toarray())
        return float((np.abs(G) @ R).max()), True
    op = spla.LinearOperator((n, n), matvec=lambda x: R * lu.solve(np.ravel(x), trans="T"),
                             rmatvec=lambda x: lu.solve(R * np.ravel(x)), dtype=np.float64)
    return float(spla.onenormest(op, t=4)), False


def predict(prog: Program, t: Template, F: np.ndarray, tol: float = DEFAULT_TOL,
            load_cells: np.ndarray | None = None, statics: Statics | None = None) -> Precision:
    """The static precision of second-order program ``prog`` (of template ``t``) under peak forces
    ``F`` (L, n) N (see the module docstring); ``load_cells``: the loaded cells, for the
    loads-that-vanish check; ``statics``: ``t``'s factorised K when the caller has it."""
    f = prog.formats
    free = np.tile(~prog.fixed, prog.n_layers)
    exact = (statics or Statics(t)).solve(F)
    u_ref = float(np.abs(exact).max())
    C = prog.tap_matrix()[free][:, free].tocsc()
    Fw = prog.force_words(np.asarray(F, np.float64).T).T                  # (L, n) raw force words
    rhs = -(np.tile(to_float(prog.input_coef, prog.tap_format), prog.n_layers) * to_float(Fw, f.state).ravel())
    us = np.zeros(free.size)
    try:
        lu = spla.splu(C)
        us[free] = lu.solve(rhs[free])                                    # chip equilibrium, state units
    except RuntimeError:                                                  # the quantized operator is singular
        lu = None
    if lu is None or not np.all(np.isfinite(us)):
        us[free] = np.inf
    u_chip = us.reshape(prog.n_layers, prog.n_cells) * prog.u_scale
    scale = u_ref if u_ref > 0 else 1.0
    coef_err = float(np.abs(u_chip - exact).max() / scale)
    R = _deadband_residual(prog)[free]
    if np.isfinite(coef_err):
        worst, exact_bound = _worst_response(C, lu, R)
    else:
        worst, exact_bound = np.inf, True
    db_err = float(worst * prog.u_scale / scale)
    m = np.tile(t.mass, prog.n_layers)[free]
    force_db = m * R * prog.u_scale / prog.h ** 2
    cells = np.unique(np.asarray(load_cells if load_cells is not None else np.flatnonzero(np.abs(F).sum(0)), int))
    zero = [int(c) for c in cells if np.abs(F[:, c]).max() > 0 and not np.any(Fw[:, c])]
    rep = prog.report
    return Precision(tol=float(tol), u_ref_m=u_ref, coefficient_error=coef_err, deadband_error=db_err,
                     bound=coef_err + db_err, bound_exact=exact_bound,
                     deadband_force_max_n=float(force_db.max(initial=0.0)),
                     deadband_force_median_n=float(np.median(force_db)) if force_db.size else 0.0,
                     dead_taps=int(rep.dead_taps), taps=int(rep.dead_taps + rep.active_taps),
                     saturated_taps=int(rep.saturated_taps), state_lsb_m=float(f.state.lsb * prog.u_scale),
                     zero_loads=zero,
                     saturated=bool(np.abs(us[free]).max(initial=0.0) > f.state.max_value), chip=f.name,
                     tap_scaling=f.tap_scaling, noise_shaping=f.noise_shaping)
