"""The chip model in the haptic loop: bit-exact against FixedModel run directly, multi-rate ticks of
exactly dt, chip stages equal to the closed-form cycles / clock, the passivity flag with energy that
grows when ignored, the model-side coupling check, the net scaling, and the CLI."""
from __future__ import annotations

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest

from cnn_array.chips import load_chip
from cnn_array.cli import main
from cnn_array.driver import Checks
from cnn_array.haptic_bridge import (ChipDeformationModel, EllipsoidFamily, chip_timing, coupling_growth,
                                     largest_stable_coupling, model_timing, readback_words, scene_trajectory,
                                     vertex_normals)
from cnn_array.microarch import active_taps, readback_cycles, step_cycles
from cnn_array.models.fixed import FixedModel, gather_rows, si_rows
from cnn_array.models.float_discrete import FloatModel
from cnn_array.scene import load_scene
from cnn_array.stability import omega_max, stable_step
from fixedpoint import to_float
from fixedpoint.modes import ROUNDING
from haptics.coupling import VirtualCoupling
from haptics.devices import load_device
from haptics.interface import DeformationModel
from haptics.latency import LatencyModel
from haptics.loop import ServoLoop
from haptics.stylus import DeviceStylus

OMNI = load_device("omni")
T = 1e-3
HOST = {"contact_detection_s": 2e-5, "force_computation_s": 1e-5}


@pytest.fixture(scope="module")
def fixed_model():
    return ChipDeformationModel.from_scene()


@pytest.fixture(scope="module")
def float_model():
    return ChipDeformationModel.from_scene(arithmetic="float")


def _moving_forces(n: int, ticks: int, seed: int = 0) -> list[np.ndarray]:
    """Per-tick (n, 3) forces whose loaded cells move between ticks (0, 1 or 2 rows), some ticks unloaded."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(ticks):
        f = np.zeros((n, 3))
        rows = rng.choice(np.arange(40, n), size=k % 3, replace=False)
        f[rows] = rng.normal(0.0, 0.3, (rows.size, 3))
        out.append(f)
    return out


def _direct_fixed(prog, forces: list[np.ndarray], steps: int):
    """FixedModel run directly: one advance of ticks x steps, every cell ever loaded listed each step."""
    fm = FixedModel(prog)
    st = fm.initial()
    cells = np.unique(np.concatenate([np.flatnonzero(f.any(axis=1)) for f in forces] + [np.zeros(0, int)]))
    words = np.zeros((len(forces) * steps, cells.size, prog.n_layers), np.int64)
    for k, f in enumerate(forces):
        words[k * steps:(k + 1) * steps] = fm.force_words(f[cells, :prog.n_layers])[None]
    fm.advance(st, len(forces) * steps, cells, words)
    return st


def test_is_a_deformation_model_and_rest_is_the_template(fixed_model):
    assert isinstance(fixed_model, DeformationModel)
    assert np.array_equal(fixed_model.rest_positions(), fixed_model.template.rest)
    assert fixed_model.rest_positions().shape == (400, 3)


def test_bit_exact_against_fixed_model_run_directly(fixed_model):
    m = fixed_model
    m.reset()
    forces = _moving_forces(400, 60)
    for f in forces:
        state = m.step(f, T)
    st = _direct_fixed(m.prog, forces, 5)
    x, w = m.raw_state()
    assert np.array_equal(x, st.x) and np.array_equal(w, st.w)
    assert np.abs(st.x).max() > 0                                  # the forces did something
    u_direct = to_float(st.x, m.prog.formats.state).T * m.prog.u_scale
    v_direct = to_float(st.w, m.prog.formats.vel).T * m.prog.u_scale / m.prog.h
    assert np.array_equal(state.u, u_direct) and np.array_equal(state.v, v_direct)
    # the bridge also counts the force words the host write saturates (forces beyond the input range)
    assert m.clipped_inputs > 0
    assert m.saturation_events == int(st.events_per_cell.sum()) + m.clipped_inputs


def test_bit_exact_inside_the_servo_loop_with_a_moving_contact(fixed_model):
    m = fixed_model
    m.reset()
    traj = scene_trajectory(m, "push", vertex=210)         # free space, then contact re-detected every tick
    loop = ServoLoop(m, OMNI, traj, VirtualCoupling(5.0), triangles=m.faces)
    r = loop.run_simulated(300)
    assert (r.contact < 0).any() and (r.contact >= 0).any()
    forces = []
    for k in range(r.ticks):
        f = np.zeros((400, 3))
        if r.contact[k] >= 0:
            f[r.contact[k]] = r.coupling_force[k]
        forces.append(f)
    st = _direct_fixed(m.prog, forces, 5)
    x, w = m.raw_state()
    assert np.array_equal(x, st.x) and np.array_equal(w, st.w)


@pytest.mark.parametrize("rounding", ["half_even", "floor", "half_away"])
def test_the_one_call_tick_equals_the_schedule_path_on_the_csr_back_end(fixed_model, rounding):
    """The stencil back end's one-call tick (gather, force words, steps, clipped words, SI state in
    one kernel call) against the CSR back end, which gathers a held Loads schedule and runs the
    driver's chunk: the same words, SI state, events, clipped words and driver verdict every tick,
    over moving contacts, forces beyond the input range (inf too) and unloaded ticks; a NaN tick
    is refused on both without a step or a counter moved."""
    prog = dataclasses.replace(fixed_model.prog, formats=dataclasses.replace(fixed_model.prog.formats, rounding=rounding))
    fast = ChipDeformationModel(prog, fixed_model.rest_positions())
    ref = ChipDeformationModel(prog, fixed_model.rest_positions(), backend="csr")
    assert fast._driver.advance_held(0, np.zeros((400, 3)), np.zeros((400, 3)), np.zeros((400, 3))) is not None
    assert ref._driver.advance_held(0, np.zeros((400, 3)), np.zeros((400, 3)), np.zeros((400, 3))) is None
    lim = prog.f_scale * prog.formats.state.max_value
    forces = _moving_forces(400, 40, seed=5)
    forces[7][100] = (0.0, 3.0 * lim, -np.inf)               # two words saturate, every step of the tick
    forces[8][[100, 101]] = (-1.5 * lim, 0.0, 0.2)
    for k, f in enumerate(forces):
        a, b = fast.step(f, T), ref.step(f, T)
        assert np.array_equal(a.u, b.u) and np.array_equal(a.v, b.v) and a.t == b.t, f"tick {k}"
        assert (fast.saturation_events, fast.clipped_inputs) == (ref.saturation_events, ref.clipped_inputs), f"tick {k}"
    assert fast.clipped_inputs == 5 * sum(int((np.abs(f) > lim).sum()) for f in forces) > 5 * 4
    assert fast.stopped == ref.stopped == ""
    assert all(np.array_equal(x, y) for x, y in zip(fast.raw_state(), ref.raw_state()))
    before = fast.raw_state(), fast.steps_done, fast.saturation_events
    nan = np.zeros((400, 3))
    nan[50] = (0.1, 0.0, 0.0)
    nan[60] = (0.0, 0.2, np.nan)                 # NaN after a non-zero entry
    for m in (fast, ref):
        with pytest.raises(ValueError, match="vertex 60 is NaN"):
            m.step(nan, T)
    assert all(np.array_equal(x, y) for x, y in zip(fast.raw_state(), before[0]))
    assert (fast.steps_done, fast.saturation_events) == before[1:]
    eng, inner = fast._driver.state.engine, fast._driver.state.inner
    for bad in (np.zeros((399, 3)), np.zeros((400, 2)), np.zeros((400, 3), np.float32), np.zeros((3, 400)).T):
        with pytest.raises(ValueError, match="advance_held needs force as a C-order float64"):
            eng.advance_held(inner, 5, bad, 1.0, np.zeros((400, 3)), np.zeros((400, 3)))
    with pytest.raises(ValueError, match="advance_held needs v as"):
        eng.advance_held(inner, 5, np.zeros((400, 3)), 1.0, np.zeros((400, 3)), np.zeros((40, 3)))
    # the driver's storm check sees the one-call tick's events as it sees a chunk's
    fast, ref = (ChipDeformationModel.from_scene(f_max_N=0.01, backend=b) for b in ("stencil", "csr"))
    for m in (fast, ref):
        m._checks = Checks(storm_fraction=1e-9)
        m.reset()
    big = np.zeros((400, 3))
    big[364] = (0.0, 0.0, -1.0)                 # 100 x f_max: the words clip and the state saturates
    while not fast.stopped and fast.steps_done < 2000:
        fast.step(big, T)
        ref.step(big, T)
    assert fast.stopped.startswith("saturation storm") and fast.stopped == ref.stopped


@pytest.mark.parametrize("rounding", ROUNDING)
def test_input_words_equal_force_words(fixed_model, rounding):
    prog = dataclasses.replace(fixed_model.prog, formats=dataclasses.replace(fixed_model.prog.formats, rounding=rounding))
    m = ChipDeformationModel(prog, fixed_model.rest_positions())
    rng = np.random.default_rng(3)
    lsb = prog.f_scale * 2.0 ** -prog.formats.state.frac_bits
    vals = np.concatenate([rng.normal(0, 1, 200), (np.arange(-40, 41) + 0.5) * lsb,   # ties
                           rng.integers(-50, 50, 60) * lsb, [1e3, -1e3, np.inf, -np.inf, 1e-300, -5e-324]])
    f = np.zeros((400, 3))
    f[:vals.size // 3 + 1].flat[:vals.size] = vals
    rows = np.flatnonzero(f.any(axis=1))
    assert np.array_equal(m.input_words(f), FixedModel(prog).force_words(f[rows]))


def test_a_force_beyond_the_input_range_is_counted_not_silent():
    m = ChipDeformationModel.from_scene(f_max_N=0.01)
    lim = m.prog.f_scale * m.prog.formats.state.max_value
    f = np.zeros((m.prog.n_cells, 3))
    f[364] = (0.0, 0.0, -0.5 * lim)
    m.step(f, T)
    assert m.clipped_inputs == 0
    f[364] = (0.0, 0.0, -3.0 * lim)                              # the z word saturates in every one of 5 steps
    m.step(f, T)
    assert m.clipped_inputs == 5 and m.saturation_events >= 5


def test_float_variant_is_float_model_and_close_to_fixed(float_model):
    fixed_model = ChipDeformationModel.from_scene(f_max_N=0.05)     # scaled for a point force on one cell
    forces = [0.01 * f for f in _moving_forces(400, 40, seed=5)]    # small enough that no word saturates
    for mdl in (fixed_model, float_model):
        mdl.reset()
        for f in forces:
            s = mdl.step(f, T)
        mdl.last = s
    fl = FloatModel(float_model.prog)
    x, w = fl.initial()
    cells = np.unique(np.concatenate([np.flatnonzero(f.any(axis=1)) for f in forces]))
    lf = np.concatenate([np.repeat(f[cells][None], 5, axis=0) for f in forces])
    fl.advance(x, w, 200, cells, lf)
    assert np.array_equal(float_model.last.u, x.T) and np.array_equal(float_model.last.v, w.T / float_model.h)
    # quantization error of the 18-bit chip after 200 steps: a few LSB of u, a few % of the largest u
    assert fixed_model.saturation_events == 0
    du = np.abs(fixed_model.last.u - float_model.last.u).max()
    lsb = fixed_model.prog.u_scale * 2.0 ** -fixed_model.prog.formats.state.frac_bits
    assert du < 16 * lsb and du < 0.03 * np.abs(float_model.last.u).max()


def test_multi_rate_steps_and_bad_dt(fixed_model):
    m = fixed_model
    m.reset()
    zero = np.zeros((400, 3))
    m.step(zero, T)
    assert m.steps_done == 5
    m.step(zero, 3 * m.h)
    assert m.steps_done == 8 and m.t == pytest.approx(8 * 2e-4, rel=1e-15)
    for bad in (3e-4, 1e-4, 0.0):
        with pytest.raises(ValueError, match="not a whole multiple of the chip step") as e:
            m.step(zero, bad)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=r"force must be \(400, 3\)"):
        m.step(np.zeros((399, 3)), T)
    nan = zero.copy()
    nan[7, 1] = np.nan
    with pytest.raises(ValueError, match="vertex 7 is NaN"):
        m.step(nan, T)


def test_realtime_loop_advances_one_ms_per_tick_and_records_compute_times(fixed_model):
    m = fixed_model
    m.reset()
    traj = scene_trajectory(m, "pull")
    loop = ServoLoop(m, OMNI, traj, VirtualCoupling(3.0), triangles=m.faces)
    loop.run_simulated(3)
    m.reset()
    ticks = 1500
    r = loop.run_realtime(ticks)
    assert m.steps_done == 5 * ticks                                    # 5 chip steps of 0.2 ms per tick
    k = np.arange(1, ticks + 1)
    assert np.allclose(r.model_t, k * T, rtol=1e-12, atol=0)
    assert np.allclose(np.diff(r.model_t), T, rtol=1e-9, atol=0)
    assert r.compute_s.shape == (ticks,) and np.all(np.isfinite(r.compute_s)) and np.all(r.compute_s > 0)
    assert np.all(r.stage_s["model_step"] > 0) and np.all(r.stage_s["model_step"] <= r.compute_s)
    assert (r.contact >= 0).all()                                       # attached: every tick steps a load


@pytest.mark.parametrize("chip_name", ["falcon-fpga", "castle-asic"])
def test_chip_compute_stage_is_cycles_over_clock(chip_name):
    m = ChipDeformationModel.from_scene(chip=chip_name)
    chip = load_chip(chip_name)
    ma = chip.microarch
    lat = LatencyModel(OMNI, model_timing(m, chip, T), HOST)
    st = lat.stages()
    assert st["chip_compute"] == 5 * step_cycles(m.prog, ma).total / ma.clock_hz
    # the tick's steps as the cycle model counts them: the first carries the 3 force words (HOST_IN)
    per_step = [step_cycles(m.prog, ma, force_words=3 if k == 0 else 0).total for k in range(5)]
    assert st["host_to_chip"] + st["chip_compute"] == pytest.approx(sum(per_step) / ma.clock_hz, rel=1e-14)
    assert st["read_back"] == readback_cycles(ma, 2 * 3 * 360) / ma.clock_hz
    # closed form of docs/microarch.md by hand: HOST_IN + HALO + (D - 1) + max_k compute_k + B
    T_p = active_taps(m.prog)
    K, D, P = ma.multipliers_per_pe, ma.pipeline_depth, ma.pes
    c_p = np.ceil(T_p / K).astype(int)                    # space-variant, W = K on both chips
    cols_max = -(-20 // P)
    compute = 18 * cols_max * int(c_p.sum())              # 18 live rings in the widest stripe
    halo = math.ceil(2 * 20 * 3 / ma.halo_words_per_cycle)
    assert step_cycles(m.prog, ma).total == halo + (D - 1) + compute + ma.barrier_cycles
    assert st["host_to_chip"] == (ma.bus_latency_cycles + math.ceil(3 / ma.bus_words_per_cycle)) / ma.clock_hz


def test_readback_choice_and_chips_without_timing(fixed_model):
    assert readback_words(fixed_model.prog, "state") == 2 * 3 * 360
    assert readback_words(fixed_model.prog, "contact") == 2 * 3 * 9
    ma = load_chip("falcon-fpga").microarch
    a = chip_timing(fixed_model.prog, ma, 5, readback="state")
    b = chip_timing(fixed_model.prog, ma, 5, readback="contact")
    assert a.read_back_s == (200 + 2160 / 0.5) / 2e8 and b.read_back_s == (200 + 54 / 0.5) / 2e8
    with pytest.raises(ValueError, match="no microarch section"):
        model_timing(fixed_model, load_chip("ideal-s28"), T)


def _stiff_scene(tmp_path):
    """A stiff, heavy 10 x 10 ball (E = 20 MPa, 5 mm, 50 kg/m^2): the model side is stable for any
    coupling an Omni renders, so only the device side (Colgate) can go unstable."""
    p = tmp_path / "stiff.yaml"
    p.write_text("name: stiff-ball\nmesh: {generator: ellipsoid, rows: 10, cols: 10, semi_axes: [0.05, 0.05, 0.05]}\n"
                 "material: {E: 2.0e+7, nu: 0.3, thickness: 5.0e-3, areal_density: 50.0, damping: 40.0}\n"
                 "fixed: {rows: [0, 1]}\nloads:\n  - {vertex: 55, force: [3.3, 0.0, 0.0], profile: step}\n"
                 "chip: falcon-fpga\ndt: 1.0e-4\nduration: 0.1\n")
    return load_scene(p)


def test_unstable_coupling_is_flagged_before_running_and_energy_grows(tmp_path):
    sc = _stiff_scene(tmp_path)
    m = ChipDeformationModel.from_scene(sc)
    tm = m.template
    assert stable_step(omega_max(tm), sc.material.damping, sc.integrator) > 1e-4   # the chip itself is stable
    v = 55
    P, n = m.rest_positions()[v], vertex_normals(m.rest_positions(), m.faces)[v]
    k_pass = 2 * OMNI.physical_damping_Ns_per_m / T                                 # Colgate: 840 N/m
    runs = {}
    for factor in (2.0, 0.5):
        k = factor * k_pass
        assert coupling_growth(m, v, k, 0.0, T) < 1.0                               # model side stable
        m.reset()
        stylus = DeviceStylus(OMNI, 1000.0, x0=P + 0.0005 * n, kind="pull")        # attached, 0.5 mm stretched
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            loop = ServoLoop(m, OMNI, stylus, VirtualCoupling(k), triangles=m.faces)
        flagged = any("NOT passive" in str(c.message) for c in caught)
        runs[factor] = (flagged, loop.passivity.ok, loop.run_simulated(2000))
    flagged, ok, r = runs[2.0]
    assert flagged and not ok
    gap = np.linalg.norm(r.stylus - P, axis=1)
    assert gap[-200:].max() > 4 * gap[:50].max()          # oscillation grows from 0.5 mm until forces clamp
    assert r.clamped.any() and r.energy_growing
    flagged, ok, r = runs[0.5]
    assert not flagged and ok and not r.energy_growing
    gap = np.linalg.norm(r.stylus - P, axis=1)
    assert gap[-200:].max() < gap[:50].max()


def test_model_side_check_catches_what_passivity_misses(float_model):
    m = float_model
    v = 390                                                      # a 11 mg pole-ring cell
    k_dev = 0.5 * 2 * OMNI.physical_damping_Ns_per_m / T         # passive for the Omni (420 N/m)
    k_safe = largest_stable_coupling(m, v, T)
    assert 1.0 < k_safe < 50.0
    assert coupling_growth(m, v, k_dev, 0.0, T) > 1.5
    assert coupling_growth(m, v, 0.5 * k_safe, 0.0, T) < 1.0
    traj = scene_trajectory(m, "pull", vertex=v)
    peak = {}
    for k in (2.0 * k_safe, 0.5 * k_safe):
        m.reset()
        with warnings.catch_warnings():
            warnings.simplefilter("error")                        # neither is flagged by Colgate
            loop = ServoLoop(m, OMNI, traj, VirtualCoupling(k), triangles=m.faces)
        with np.errstate(all="ignore"):
            r = loop.run_simulated(800)
        u = np.linalg.norm(r.contact_displacement, axis=1)
        peak[k] = np.nanmax(np.where(np.isfinite(u), u, np.inf))
    assert peak[0.5 * k_safe] < 0.006                             # follows the 6 mm pull, no further
    assert peak[2.0 * k_safe] > 0.05                              # diverges


def test_net_scaling_reproduces_the_scene_and_keeps_h_stable(fixed_model):
    fam = EllipsoidFamily()
    chip = load_chip("falcon-fpga")
    p = fam.point(20, "falcon-fpga", "scene")
    assert p.timing == dataclasses.replace(model_timing(fixed_model, chip, T), name=p.timing.name)
    for side in (10, 30, 50):
        q = fam.point(side, "falcon-fpga", "stable")
        om = omega_max(fam.template(side))
        assert q.h_s * q.steps_per_tick == pytest.approx(T, rel=1e-12)
        assert q.h_s <= 2e-4 and q.h_s < 0.9 * stable_step(om, 40.0, "symplectic_euler") * (1 + 1e-12)
    res = fam.largest("falcon-fpga", OMNI, HOST, (10, 20, 40, 80), "stable", "state")
    best = res.n_largest
    assert best is not None and 20 <= best < 80
    lat = lambda s: LatencyModel(OMNI, fam.point(s, "falcon-fpga", "stable", "state").timing, HOST).total_s
    assert lat(best) <= T < lat(best + 1)


def test_net_family_refines_the_scene_object_and_its_step_falls_as_one_over_side():
    # the family keeps the scene's pole holes and fixed cap: side 20 is the scene's own net, larger
    # sides have their rims at the same polar angle and fix the rings up to the same angle; refined
    # so, the smallest cells shrink as 1 / side and the stable step with them (a CFL bound: the top
    # mode of an explicit membrane scales as wave speed / smallest cell), not as 1 / side^2
    sc = load_scene("fig3-ellipsoid")
    fam = EllipsoidFamily(sc)
    assert fam.template(20).rest.tobytes() == sc.net.V.tobytes()
    assert np.array_equal(np.flatnonzero(fam.template(20).fixed), sc.fixed)
    c = sc.net.params["semi_axes"][2]
    scene_theta = math.pi * (np.arange(20) + 0.5) / 20   # the scene's cell-centred rings; 0 and 1 fixed
    for side in (40, 80):
        t = fam.template(side)
        theta = np.arccos(t.rest[:, 2].reshape(side, side)[:, 0] / c)
        assert theta[0] == pytest.approx(math.pi / 40, rel=1e-9) and theta[-1] == pytest.approx(math.pi * 39 / 40, rel=1e-9)
        fixed = t.fixed.reshape(side, side)
        assert np.array_equal(fixed.all(axis=1), fixed.any(axis=1))              # whole rings
        # a ring is fixed where the scene ring nearest its polar angle is (ring 0 or 1): theta < the
        # midpoint between the scene's rings 1 and 2
        assert np.array_equal(fixed[:, 0], theta < 0.5 * (scene_theta[1] + scene_theta[2]))
    r = fam.h_stable(40) / fam.h_stable(80)
    assert 1.6 < r < 2.4, f"h_stable(40) / h_stable(80) = {r}"


def test_net_family_keeps_a_clamp_at_the_bottom_at_the_bottom(tmp_path):
    p = tmp_path / "hung-low.yaml"
    p.write_text("name: hung-low\nmesh: {generator: ellipsoid, rows: 12, cols: 12, semi_axes: [0.05, 0.04, 0.03],"
                 " pole_angle: 0.2}\nmaterial: {E: 1.0e+4, nu: 0.3, thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}\n"
                 "fixed: {rows: [10, 11]}\nloads:\n  - {vertex: 5, force: [0.0, 0.0, 0.01], profile: step}\n"
                 "chip: falcon-fpga\ndt: 1.0e-4\nduration: 0.01\n")
    fam = EllipsoidFamily(load_scene(p))
    assert fam.pole_angle == 0.2
    rings = np.unique(fam.fixed_cells(34) // 34)
    assert np.array_equal(rings, np.arange(29, 34))          # ring r is nearest scene ring round(r / 3): 10, 11
    assert fam.template(12).rest[0, 2] == pytest.approx(0.03 * math.cos(0.2), rel=1e-12)


def test_vertex_normals_point_outward(fixed_model):
    P = fixed_model.rest_positions()
    n = vertex_normals(P, fixed_model.faces)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0) and np.all(np.einsum("ij,ij->i", n, P) > 0)


def test_cli_writes_the_latency_report(tmp_path, capsys):
    out = tmp_path / "h"
    assert main(["haptics", "--out", str(out), "--ticks", "150"]) == 0
    doc = json.loads((out / "latency.json").read_text())
    for key in ("budget_s", "modelled_total_s", "stages", "measured_p50_s", "measured_p99_s", "measured_max_s",
                "deadline_misses", "ticks"):
        assert key in doc
    assert doc["budget_s"] == 1e-3 and doc["ticks"] == 150 and doc["steps_per_tick"] == 5 and doc["threads"] == "auto"
    ma = load_chip("falcon-fpga").microarch
    m = ChipDeformationModel.from_scene(f_max_N=OMNI.max_force_N)
    assert doc["stages"]["chip_compute"] == 5 * step_cycles(m.prog, ma).total / ma.clock_hz
    assert doc["modelled_total_s"] == pytest.approx(sum(doc["stages"].values()), rel=1e-12)
    assert doc["simulated_time_s"] == pytest.approx(0.15, rel=1e-12) and doc["passive"]
    for png in ("stage_breakdown.png", "tick_histogram.png", "force_displacement.png"):
        assert (out / png).stat().st_size > 1000
    assert "chip compute" in (out / "latency_report.md").read_text()
    assert not list(out.glob(".*tmp"))
    capsys.readouterr()
    assert main(["haptics", "--out", str(out), "--ticks", "20", "--stiffness", "2000", "--threads", "one"]) == 0
    err = capsys.readouterr().err
    assert "warning: NOT passive" in err and "model side" in err
    assert json.loads((out / "latency.json").read_text())["threads"] == "one"


def test_cli_unknown_threads_choice_is_one_line_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["haptics", "--out", str(tmp_path), "--threads", "two"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1 and "--threads" in err and "'one'" in err


def test_threads_on_the_float_model_is_refused_not_ignored(fixed_model):
    with pytest.raises(ValueError, match="threads='one' chooses the fixed level's kernel"):
        ChipDeformationModel(fixed_model.prog, fixed_model.rest_positions(), "float", threads="one")


def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys):
    unstable = tmp_path / "unstable.yaml"
    unstable.write_text(_stiff_scene(tmp_path).text.replace("dt: 1.0e-4", "dt: 2.0e-4"))   # bound 0.12 ms
    for argv, what in ((["--trajectory", "sideways"], "--trajectory"), (["--chip", "ideal-s28"], "no microarch"),
                       (["--chip", "ace16k"], "space-variant"), (["image-edge"], "deformation scene"),
                       ([str(unstable)], "is unstable")):
        assert main(["haptics", "--out", str(tmp_path), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("n", [1, 63, 64, 65, 200, 8100])
def test_the_tick_gather_and_si_rows_equal_numpy(n):
    """The tick's gather (rows tested 64 at a time, negative zeros too) and SI conversion (an interleaved loop for
    three layers, int32 conversions for narrow words) against numpy: the loaded rows, their
    components and the first NaN row in row order; u = x cu and v = (w cw) / h bit for bit, narrow
    and 64-bit words, three layers and two (the generic loop)."""
    rng = np.random.default_rng(n)
    for m in (3, 4):                                      # a fourth column is not a load (L = 3)
        for _ in range(6):
            f = np.zeros((n, m))
            rows = rng.choice(n, size=min(n, int(rng.integers(0, 6))), replace=False)
            f[rows, rng.integers(0, m, rows.size)] = rng.normal(size=rows.size)
            if m == 4:
                f[rng.integers(0, n), 3] = np.nan          # outside the first L columns: ignored
            if _ % 2:
                f[f == 0] = -0.0                           # a negative zero is no load
            cells, vals = np.zeros(n, np.int64), np.zeros((n, 3))
            got = gather_rows(f, 3, cells, vals)
            want = np.flatnonzero((f[:, :3] != 0).any(axis=1))
            assert got == want.size and np.array_equal(cells[:got], want) and np.array_equal(vals[:got], f[want, :3])
        f[n // 2, 1] = np.nan
        f[n - 1, 2] = np.nan
        assert gather_rows(f, 3, cells, vals) == -1 - n // 2
    cu, cw, h = 1.234567e-7, 3.3e-6, 1.0 / 17999
    for layers, big in ((3, 2 ** 31 - 1), (3, 2 ** 50), (2, 2 ** 31 - 1)):
        x = rng.integers(-big, big + 1, (layers, n))
        w = rng.integers(-big, big + 1, (layers, n))
        x[0, 0], w[-1, -1] = -big, big
        u, v = np.full((n, 3), 7.0), np.full((n, 3), 7.0)
        si_rows(x, w, cu, cw, h, u, v, big < 2 ** 31)
        assert np.array_equal(u[:, :layers], x.T.astype(np.float64) * cu)
        assert np.array_equal(v[:, :layers], (w.T.astype(np.float64) * cw) / h)
        assert (u[:, layers:] == 7.0).all() and (v[:, layers:] == 7.0).all()
