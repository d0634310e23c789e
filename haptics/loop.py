"""The 1 kHz servo loop: read stylus, detect contact, couple, step the model one tick, clamp, record.

Semantics (also in docs/haptics.md):

- Tick k has simulated time ``t_k = k / rate_hz`` exactly; the model is asked to advance exactly one
  tick (``model.step(force, 1 / rate_hz)``) and may run several internal steps (multi-rate).
- The stylus is read at t_k and quantized to the encoder resolution; its velocity is the backward
  difference of the quantized positions (the T/2 velocity-estimate delay of the latency model).
- The contact cell is found on the deformed surface of the previous state; the coupling force F goes
  to that cell (the only non-zero row of the force array); the user gets ``-F``, always clamped and
  quantized by ``Device.clamp`` and held over the tick (zero-order hold).
- A tick is late (a deadline miss) when its compute does not finish within the budget
  (``1 / rate_hz``; in real time: before release + budget). A late tick's new force is not output:
  the device holds the last force it output, and the miss is counted. Simulated time never jumps:
  the next tick is still t_{k+1} = t_k + T (in real time, the schedule is re-anchored at the late
  tick's finish, so late ticks slow simulated time instead of enlarging the step).
"""
from __future__ import annotations

import gc
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from haptics.contact import ContactDetector, ContactTracker
from haptics.coupling import VirtualCoupling
from haptics.devices import Device
from haptics.interface import DeformationModel
from haptics.passivity import PassivityReport, check_passivity, energy_growing
from haptics.stylus import DeviceStylus
from haptics.trajectories import Trajectory

__all__ = ["LoopResult", "ServoLoop", "STAGES"]

STAGES = ("contact_detection", "coupling", "model_step", "reaction")


@dataclass
class LoopResult:
    """Per-tick records of a run (SI units) and their summary.

    Arrays have one entry per tick k: ``t`` (s), ``stylus`` (3, quantized read position, m), ``force``
    (3, device output felt by the user, N), ``coupling_force`` (3, force on the contact cell, N),
    ``contact`` (cell index or -1), ``contact_displacement`` (3, u of the contact cell after the step,
    m), ``energy`` (cumulative work of the device force on the stylus, J), ``model_t`` (model time
    after the step, s), ``compute_s`` (s), ``lateness_s`` (wake-up lateness in real time, s),
    ``missed`` (bool), ``clamped`` (bool), and ``stage_s`` (stage name -> (ticks,) s).
    """

    mode: str
    rate_hz: float
    budget_s: float
    passivity: PassivityReport
    t: np.ndarray
    stylus: np.ndarray
    force: np.ndarray
    coupling_force: np.ndarray
    contact: np.ndarray
    contact_displacement: np.ndarray
    energy: np.ndarray
    model_t: np.ndarray
    compute_s: np.ndarray
    lateness_s: np.ndarray
    missed: np.ndarray
    clamped: np.ndarray
    stage_s: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def ticks(self) -> int:
        """Number of ticks run."""
        return len(self.t)

    @property
    def deadline_misses(self) -> int:
        """Number of late ticks (force held)."""
        return int(np.count_nonzero(self.missed))

    def percentile_s(self, q: float) -> float:
        """Percentile ``q`` (0..100) of the per-tick compute time, s."""
        return float(np.percentile(self.compute_s, q))

    @property
    def energy_growing(self) -> bool:
        """True if the energy injected by the coupling keeps growing (see ``passivity.energy_growing``)."""
        return energy_growing(self.energy, 1.0 / self.rate_hz)

    @property
    def late_wakeup_misses(self) -> int:
        """Deadline misses whose compute fitted the budget: the tick started late (the thread woke
        late or was descheduled), which no saving in the tick's work prevents."""
        return int(np.count_nonzero(self.missed & (self.compute_s <= self.budget_s)))

    def summary(self) -> dict[str, float | int | bool | str]:
        """p50 / p99 / p99.9 / max compute time (s), deadline misses (and how many of them were
        late wake-ups), the largest wake-up lateness (s), ticks, energy flag."""
        return {"mode": self.mode, "ticks": self.ticks, "budget_s": self.budget_s,
                "p50_s": self.percentile_s(50), "p99_s": self.percentile_s(99),
                "p999_s": self.percentile_s(99.9), "max_s": float(self.compute_s.max()),
                "deadline_misses": self.deadline_misses, "late_wakeup_misses": self.late_wakeup_misses,
                "max_lateness_s": float(self.lateness_s.max()) if self.ticks else 0.0,
                "clamped_ticks": int(np.count_nonzero(self.clamped)), "energy_growing": self.energy_growing}

    def host_times(self) -> dict[str, float]:
        """Median measured host stages for ``LatencyModel``: contact detection and force computation, s."""
        return {"contact_detection_s": float(np.median(self.stage_s["contact_detection"])),
                "force_computation_s": float(np.median(self.stage_s["coupling"] + self.stage_s["reaction"]))}


@contextmanager
def _gc_paused(on: bool):
    """Pause Python's cyclic garbage collector (after one collection) while the block runs."""
    was_on = gc.isenabled()
    if on:
        gc.collect()
        gc.disable()
    try:
        yield
    finally:
        if on and was_on:
            gc.enable()


class ServoLoop:
    """Closed haptic loop around a ``DeformationModel``.

    Args:
        model: the deformation model (only ``rest_positions`` and ``step`` are used).
        device: device model (clamping, encoder, damping for the passivity check).
        trajectory: a ``Trajectory`` (kinematic stylus) or a ``DeviceStylus`` (device dynamics).
        coupling: the virtual coupling (k_c, b_c).
        rate_hz: servo rate, Hz.
        capture_radius_m: contact capture radius, m.
        triangles, normals: surface for the contact query (see ``ContactDetector``).
        budget_s: compute budget per tick, s (default ``1 / rate_hz``).

    The passivity of (k_c, b_c) at this rate is checked at construction (``self.passivity``); a
    non-passive setting raises a ``RuntimeWarning`` but may still be run.
    """

    def __init__(self, model: DeformationModel, device: Device, trajectory: Trajectory | DeviceStylus,
                 coupling: VirtualCoupling, rate_hz: float = 1000.0, capture_radius_m: float = 0.005,
                 triangles: np.ndarray | None = None, normals: np.ndarray | None = None,
                 budget_s: float | None = None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"ServoLoop: rate_hz must be > 0 Hz, got {rate_hz!r}")
        self.model = model
        self.device = device
        self.trajectory = trajectory
        self.coupling = coupling
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.budget_s = self.period_s if budget_s is None else float(budget_s)
        self.rest = np.asarray(model.rest_positions(), dtype=float)
        self.detector = ContactDetector(self.rest, capture_radius_m, triangles, normals)
        self.passivity = check_passivity(device, coupling.stiffness_N_per_m, coupling.damping_Ns_per_m, self.period_s)
        if not self.passivity.ok:
            warnings.warn(self.passivity.message, RuntimeWarning, stacklevel=2)

    def run_simulated(self, ticks: int) -> LoopResult:
        """Run ``ticks`` ticks as fast as possible; compute time is measured per tick."""
        return self._run(ticks, realtime=False)

    def run_realtime(self, ticks: int, spin_s: float | None = None, gc_off: bool = True) -> LoopResult:
        """Run ``ticks`` ticks paced at ``rate_hz`` with ``time.perf_counter``: sleep until ``spin_s``
        before each release, then spin (default: spin the whole period, as a servo loop that owns
        its core does; sleeping lets the core idle and the next tick starts cold: p99 350 against
        300 us and occasional ms-long ticks on the default scene, docs/performance.md). Each tick's
        compute time and wake-up lateness are measured. ``gc_off``: Python's cyclic garbage
        collector is paused for the run (collected once before, restored after), so no
        collection lands inside a tick."""
        spin = self.period_s if spin_s is None else float(spin_s)
        with _gc_paused(gc_off):
            return self._run(ticks, realtime=True, spin_s=spin)

    def _run(self, ticks: int, realtime: bool, spin_s: float = 0.0) -> LoopResult:
        if ticks < 1:
            raise ValueError(f"ServoLoop: ticks must be >= 1, got {ticks}")
        T, budget = self.period_s, self.budget_s
        n = len(self.rest)
        dev, model, coupling = self.device, self.model, self.coupling
        t = np.arange(ticks) * T
        dyn = self.trajectory if isinstance(self.trajectory, DeviceStylus) else None
        kind = self.trajectory.kind
        tracker = ContactTracker(self.detector, kind)
        if dyn is None:
            # a scripted stylus: its encoder readings and their backward differences do not depend
            # on the loop, so they are read off arrays made before it (the same elementwise float
            # operations as the per-tick path of a DeviceStylus below)
            true_pos = self.trajectory.position(t)
            read = dev.quantize_position(true_pos)
            read_v = np.zeros((ticks, 3))
            read_v[1:] = (read[1:] - read[:-1]) / T

        rec_xt = np.zeros((ticks, 3))
        rec_f = np.zeros((ticks, 3))
        rec_fc = np.zeros((ticks, 3))
        rec_c = np.full(ticks, -1, dtype=np.intp)
        rec_u = np.zeros((ticks, 3))
        rec_mt = np.zeros(ticks)
        rec_ct = np.zeros(ticks)
        rec_late = np.zeros(ticks)
        rec_miss = np.zeros(ticks, dtype=bool)
        rec_clamp = np.zeros(ticks, dtype=bool)
        st = np.zeros((4, ticks))

        u = np.zeros((n, 3))
        v = np.zeros((n, 3))
        zero3 = np.zeros(3)
        force = np.zeros((n, 3))
        rest = self.rest
        prev_idx = -1
        last_out = zero3
        xq_prev = None
        clock = time.perf_counter
        release = clock()
        for k in range(ticks):
            if realtime:
                wait = release - clock()
                if wait > spin_s:
                    time.sleep(wait - spin_s)
                while clock() < release:
                    pass
            t0 = clock()
            # read stylus (encoder-quantized) and estimate its velocity by backward difference
            if dyn is None:
                x_true, xq, v_s = true_pos[k], read[k], read_v[k]
            else:
                x_true = dyn.position()
                xq = dev.quantize_position(x_true)
                v_s = zero3 if xq_prev is None else (xq - xq_prev) / T
            idx = tracker.update(xq, u)
            t1 = clock()
            if prev_idx >= 0:
                force[prev_idx] = 0.0                # one buffer for all ticks: clear last tick's row
            prev_idx = idx
            # the force on the contact cell, written into its row (f_cell views that row: used
            # and recorded this tick, cleared at the next)
            f_cell = coupling.force_on(xq, v_s, rest, u, v, idx, force) if idx >= 0 else zero3
            t2 = clock()
            state = model.step(force, T)
            t3 = clock()
            out, was_clamped = dev.reaction(f_cell)
            t4 = clock()
            missed = (t4 > release + budget) if realtime else (t4 - t0 > budget)
            if missed:
                out = last_out
            rec_xt[k] = x_true
            if dyn is not None:
                dyn.advance(out)
            u, v = state.u, state.v
            rec_f[k] = out
            rec_fc[k] = f_cell
            rec_c[k] = idx
            if idx >= 0:
                rec_u[k] = u[idx]
            rec_mt[k] = state.t
            rec_ct[k] = t4 - t0
            rec_late[k] = (t0 - release) if realtime else 0.0
            rec_miss[k] = missed
            rec_clamp[k] = was_clamped
            st[0, k], st[1, k], st[2, k], st[3, k] = t1 - t0, t2 - t1, t3 - t2, t4 - t3
            last_out, xq_prev = out, xq
            if realtime:
                release = max(release + T, t4)
        rec_x = read if dyn is None else dev.quantize_position(rec_xt)
        # the work of the device force on the stylus: the force output at tick k - 1 is held while
        # the stylus moves to its tick-k position (summed after the loop: no work in the ticks)
        rec_e = np.zeros(ticks)
        rec_e[1:] = np.cumsum(np.einsum("ij,ij->i", rec_f[:-1], rec_xt[1:] - rec_xt[:-1]))
        return LoopResult("realtime" if realtime else "simulated", self.rate_hz, budget, self.passivity,
                          t, rec_x, rec_f, rec_fc, rec_c, rec_u, rec_e, rec_mt, rec_ct, rec_late,
                          rec_miss, rec_clamp, dict(zip(STAGES, st)))
