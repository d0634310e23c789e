"""Servo loop: exact 1 ms ticks, multi-rate stepping, late ticks hold the force, clamping on every path,
and a real-time run at 1 kHz (structural checks only: this machine is noisy)."""
from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptics.coupling import VirtualCoupling
from haptics.devices import load_device
from haptics.interface import ModelState
from haptics.loop import ServoLoop
from haptics.mass_spring import LinearMassSpringModel
from haptics.stylus import DeviceStylus
from haptics.trajectories import WaypointTrajectory, push

OMNI = load_device("omni")
T = 1e-3
UP = np.tile([0.0, 0.0, 1.0], (400, 1))


def _net():
    return LinearMassSpringModel.plane_grid(20, 20, 0.005, k_spring=200.0, k_anchor=20.0, mass=1e-3,
                                            damping=0.05, fix_border=True)


def _push():
    return push([0.05, 0.05, 0.002], [0, 0, -1], depth=0.008, ramp_s=0.2, hold_s=0.3)


class Recorder:
    """Wraps a model; records every dt; sleeps ``delay_s`` inside chosen ticks (an artificially slow chip)."""

    def __init__(self, inner, slow_ticks=(), delay_s=0.0):
        self.inner, self.slow, self.delay, self.dts = inner, set(slow_ticks), delay_s, []

    def rest_positions(self):
        return self.inner.rest_positions()

    def step(self, force, dt):
        if len(self.dts) in self.slow:
            time.sleep(self.delay)
        self.dts.append(dt)
        return self.inner.step(force, dt)


def test_each_tick_advances_the_model_exactly_one_period():
    model = Recorder(_net())
    r = ServoLoop(model, OMNI, _push(), VirtualCoupling(300.0), normals=UP).run_simulated(400)
    assert np.array_equal(r.t, np.arange(400) * T)
    assert model.dts == [T] * 400
    assert np.allclose(r.model_t, (np.arange(400) + 1) * T, rtol=0, atol=1e-12)
    assert r.ticks == 400


def test_contact_records_and_force_direction():
    model = _net()
    r = ServoLoop(model, OMNI, _push(), VirtualCoupling(300.0), normals=UP).run_simulated(400)
    on = r.contact >= 0
    assert not on[:30].any() and on[-100:].all()     # 2 mm above: contact after about 50 ms
    assert np.all(r.force[on, 2] >= 0)               # the user is pushed back out (+z)
    assert np.all(r.coupling_force[on, 2] <= 0)      # the cell is pushed in (-z)
    assert np.array_equal(r.contact_displacement[-1], model.u[r.contact[-1]])
    assert r.contact_displacement[-1, 2] < -1e-3


def test_records_follow_the_tick_semantics_tick_by_tick():
    """Recomputed per tick in plain Python from the definitions (docs/haptics.md, one tick): the
    stylus reading, its backward-difference velocity, the coupling force on the contact cell from
    the previous state, and the energy (work of the held output on the true stylus motion)."""
    states = []

    class Keep(Recorder):
        def step(self, force, dt):
            st_ = super().step(force, dt)
            states.append((st_.u.copy(), st_.v.copy()))
            return st_

    model, traj, c = Keep(_net()), _push(), VirtualCoupling(300.0, 0.1)
    r = ServoLoop(model, OMNI, traj, c, normals=UP).run_simulated(300)
    rest = model.rest_positions()
    true = traj.position(np.arange(300) * T)
    res = OMNI.encoder_resolution_m
    work, prev_u, prev_v = 0.0, np.zeros_like(rest), np.zeros_like(rest)
    for k in range(300):
        xq = np.array([round(float(a) / res) * res for a in true[k]])
        assert np.allclose(r.stylus[k], xq, rtol=0, atol=1e-12)
        v_s = np.zeros(3) if k == 0 else (r.stylus[k] - r.stylus[k - 1]) / T
        i = r.contact[k]
        if i >= 0:
            want = 300.0 * (r.stylus[k] - (rest[i] + prev_u[i])) + 0.1 * (v_s - prev_v[i])
            assert np.array_equal(r.coupling_force[k], want)
        if k:
            work += float(np.dot(r.force[k - 1], true[k] - true[k - 1]))
        assert r.energy[k] == pytest.approx(work, rel=1e-12, abs=1e-18)
        prev_u, prev_v = states[k]
    assert (r.contact >= 0).sum() > 100


def test_late_ticks_hold_the_last_force_and_are_counted():
    slow = {150, 151, 220, 300}
    model = Recorder(_net(), slow_ticks=slow, delay_s=3e-3)
    r = ServoLoop(model, OMNI, _push(), VirtualCoupling(300.0), normals=UP).run_simulated(350)
    assert all(r.missed[k] for k in slow)
    assert r.deadline_misses == int(r.missed.sum()) >= len(slow)
    for k in np.flatnonzero(r.missed):               # planted, or late on a busy host (tick 0 among them)
        held = r.force[k - 1] if k else np.zeros(3)  # device output held (0 before the first tick)
        assert np.array_equal(r.force[k], held)
        assert r.compute_s[k] > T
    # a new force comes on the next on-time tick after the planted late ones
    after = [k + 1 for k in sorted(slow) if not r.missed[k + 1]]
    assert after and any(np.any(r.force[k] != r.force[k - 1]) for k in after)
    # simulated time did not jump: still 1 ms per tick, the model advanced exactly once per tick
    assert np.array_equal(r.t, np.arange(350) * T) and model.dts == [T] * 350
    assert r.summary()["deadline_misses"] == r.deadline_misses
    # simulated: no wake-ups, so every miss is the compute's (each planted tick took 3 ms)
    assert r.summary()["late_wakeup_misses"] == 0 and r.summary()["max_lateness_s"] == 0.0


def test_a_miss_whose_compute_fitted_is_counted_as_a_late_wakeup():
    # the tick's compute fitted the 1 ms budget, but it started 0.95 ms late: a miss the tick's
    # work could not have prevented, told apart from one whose compute overran
    r = ServoLoop(Recorder(_net()), OMNI, _push(), VirtualCoupling(300.0), normals=UP).run_simulated(4)
    r.compute_s[:] = (2e-3, 1e-4, 1e-4, 1e-4)
    r.lateness_s[:] = (0.0, 9.5e-4, 0.0, 0.0)
    r.missed[:] = (True, True, False, False)
    s = r.summary()
    assert s["deadline_misses"] == 2 and s["late_wakeup_misses"] == 1 and s["max_lateness_s"] == 9.5e-4


class Wild:
    """A (broken) model whose cells fly off randomly: the loop must still clamp what the user gets."""

    def __init__(self, n, scale, seed):
        self.rest, self.t, self.scale = np.zeros((n, 3)), 0.0, scale
        self.rng = np.random.default_rng(seed)

    def rest_positions(self):
        return self.rest

    def step(self, force, dt):
        self.t += dt
        u = self.rng.normal(scale=self.scale, size=self.rest.shape)
        return ModelState(self.t, u, self.rng.normal(scale=self.scale * 1e3, size=self.rest.shape))


@settings(max_examples=25, deadline=None)
@given(scale=st.floats(1e-6, 1e3), k=st.floats(1.0, 1e6), b=st.floats(0.0, 1e3),
       seed=st.integers(0, 1000), name=st.sampled_from(["omni", "touch", "desktop", "premium_1_5"]))
def test_user_force_is_clamped_on_every_path(scale, k, b, seed, name):
    dev = load_device(name)
    tr = WaypointTrajectory("pull", [0.0, 0.05], [[0, 0, 0], [0, 0, 0.05]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        loop = ServoLoop(Wild(8, scale, seed), dev, tr, VirtualCoupling(k, b), capture_radius_m=1e9)
        dyn = ServoLoop(Wild(8, scale, seed), dev, DeviceStylus(dev, 1000.0, [0, 0, 0]), VirtualCoupling(k, b),
                        capture_radius_m=1e9)
    for r in (loop.run_simulated(60), dyn.run_simulated(60)):
        assert np.all(np.linalg.norm(r.force, axis=1) <= dev.max_force_N)
        big = np.linalg.norm(r.coupling_force, axis=1) > dev.max_force_N
        assert np.all(r.clamped[big & ~r.missed])


def test_realtime_400_vertices_at_1khz():
    model = Recorder(_net())
    loop = ServoLoop(model, OMNI, _push(), VirtualCoupling(300.0), normals=UP)
    ticks = 300
    r = loop.run_realtime(ticks)
    s = r.summary()
    assert s["mode"] == "realtime" and s["ticks"] == ticks
    assert 0 < s["p50_s"] <= s["p99_s"] <= s["p999_s"] <= s["max_s"]
    assert 0 <= s["deadline_misses"] <= ticks and s["deadline_misses"] == int(r.missed.sum())
    assert np.all(r.lateness_s >= 0)
    assert np.all(np.linalg.norm(r.force, axis=1) <= OMNI.max_force_N)
    assert np.array_equal(r.t, np.arange(ticks) * T) and model.dts == [T] * ticks
    assert np.allclose(r.model_t, (np.arange(ticks) + 1) * T, rtol=0, atol=1e-12)
    assert set(r.stage_s) == {"contact_detection", "coupling", "model_step", "reaction"}
    stage_sum = sum(r.stage_s.values())
    assert np.allclose(stage_sum, r.compute_s, rtol=0, atol=1e-9)
    h = r.host_times()
    assert set(h) == {"contact_detection_s", "force_computation_s"} and all(v > 0 for v in h.values())


def test_bad_arguments():
    with pytest.raises(ValueError, match="ticks"):
        ServoLoop(_net(), OMNI, _push(), VirtualCoupling(300.0)).run_simulated(0)
    with pytest.raises(ValueError, match="rate_hz"):
        ServoLoop(_net(), OMNI, _push(), VirtualCoupling(300.0), rate_hz=0)
