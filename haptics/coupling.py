"""Virtual coupling: a spring-damper between the stylus and the contact cell (docs/haptics.md).

The force on the cell is ``F = k_c (x_stylus - x_cell) + b_c (v_stylus - v_cell)`` (N); it is the
cell's current source. The user gets ``-F``, clamped by the device.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["felt_stiffness_bound", "VirtualCoupling"]


@dataclass(frozen=True)
class VirtualCoupling:
    """Spring ``stiffness_N_per_m`` (k_c) and damper ``damping_Ns_per_m`` (b_c) in parallel."""

    stiffness_N_per_m: float
    damping_Ns_per_m: float = 0.0

    def __post_init__(self) -> None:
        k, b = self.stiffness_N_per_m, self.damping_Ns_per_m
        if not (math.isfinite(k) and k > 0 and math.isfinite(b) and b >= 0):
            raise ValueError(f"VirtualCoupling: expected stiffness > 0 N/m and damping >= 0 N s/m, got {k!r}, {b!r}")

    def force(self, x_stylus: np.ndarray, v_stylus: np.ndarray, x_cell: np.ndarray, v_cell: np.ndarray) -> np.ndarray:
        """Force on the cell, N: k_c (x_stylus - x_cell) + b_c (v_stylus - v_cell) (positions m, velocities m/s)."""
        return self.stiffness_N_per_m * (x_stylus - x_cell) + self.damping_Ns_per_m * (v_stylus - v_cell)

    def force_on(self, x_stylus: np.ndarray, v_stylus: np.ndarray, rest: np.ndarray, u: np.ndarray, v: np.ndarray,
                 cell: int, out: np.ndarray) -> np.ndarray:
        """``force`` on cell ``cell`` of a net at rest positions ``rest`` displaced by ``u`` ((n, 3) m)
        moving at ``v`` ((n, 3) m/s), written into row ``cell`` of ``out`` ((n, 3) N), which is
        returned as a view: the same float operations as ``force``, in one compiled call (the
        per-tick path of the servo loop)."""
        _force_on(float(self.stiffness_N_per_m), float(self.damping_Ns_per_m), x_stylus, v_stylus, rest, u, v,
                  int(cell), out)
        return out[cell]


@njit(cache=True)
def _force_on(k, b, xs, vs, rest, u, v, i, out):
    """out[i] = k (xs - (rest[i] + u[i])) + b (vs - v[i]), component by component."""
    for a in range(3):
        out[i, a] = k * (xs[a] - (rest[i, a] + u[i, a])) + b * (vs[a] - v[i, a])


def felt_stiffness_bound(k_coupling: float, k_env: float) -> float:
    """Largest stiffness the user can feel through the coupling: k_c k_env / (k_c + k_env), N/m.

    Springs in series; ``k_env = inf`` gives ``k_c``.
    """
    if not (k_coupling > 0 and k_env > 0):
        raise ValueError(f"felt_stiffness_bound: expected k_coupling > 0 and k_env > 0 N/m, got {k_coupling!r}, {k_env!r}")
    if math.isinf(k_env):
        return float(k_coupling)
    return k_coupling * k_env / (k_coupling + k_env)
