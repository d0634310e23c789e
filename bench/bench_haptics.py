"""The chip model inside the 1 kHz haptic loop: measured tick times, fixed point against float.

Loop: the default scene (fig3-ellipsoid, 400 cells, h = 0.2 ms, 5 chip steps per 1 ms tick), a
PHANToM Omni, the scripted pull at the scene's largest load cell (attached, so every tick steps a load),
the virtual coupling at half the model-side stable stiffness. ``ServoLoop.run_realtime`` paces it at
1 kHz on one core here: per-tick compute time p50 / p99 / p99.9 / max and deadline misses, for the
fixed-point bridge model and, side by side in the same run, the float discrete model (the baseline),
with their ratio. Also: the model step alone (median), the loop run as fast as possible, the
modelled tick on each digital chip, and the largest ellipsoid net each chip fits in the budget.
"""
from __future__ import annotations

import time

import numpy as np

from .common import Results, cpu_hog, median_time
from cnn_array.chips import load_chip, names as chip_names
from cnn_array.haptic_bridge import (H_POLICIES, READBACKS, ChipDeformationModel, EllipsoidFamily, contact_vertex,
                                     largest_stable_coupling, model_timing, scene_trajectory)
from cnn_array.models.fixed import FixedModel
from cnn_array.models.stencil import StencilModel
from haptics.coupling import VirtualCoupling
from haptics.devices import load_device
from haptics.latency import LatencyModel
from haptics.loop import ServoLoop

NAME = "haptics"
T = 1e-3


def _loop(model: ChipDeformationModel, device, k_c: float) -> ServoLoop:
    loop = ServoLoop(model, device, scene_trajectory(model, "pull"), VirtualCoupling(k_c), triangles=model.faces)
    loop.run_simulated(5)            # load compiled kernels
    model.reset()
    return loop


def run(quick: bool = False) -> Results:
    res = Results(NAME)
    ticks = 1000 if quick else 5000
    device = load_device("omni")
    # scaled as `cnnchip haptics` scales them: the device's largest force at half the input range
    models = {a: ChipDeformationModel.from_scene(arithmetic=a, f_max_N=device.max_force_N) for a in ("fixed", "float")}
    n = models["fixed"].prog.n_cells
    vertex = contact_vertex(models["fixed"])
    k_c = 0.5 * largest_stable_coupling(models["float"], vertex, T)
    res.say(f"fig3-ellipsoid: {n} cells, {models['fixed'].steps_for(T)} chip steps per tick, Omni, pull at cell "
            f"{vertex}, k_c = {k_c:.3g} N/m; {ticks} ticks per run")
    loops = {a: _loop(m, device, k_c) for a, m in models.items()}

    summaries, host = {}, None
    for a in ("fixed", "float"):
        r = loops[a].run_realtime(ticks)
        if models[a].steps_done != 5 * ticks:
            raise RuntimeError(f"{a}: {models[a].steps_done} chip steps in {ticks} ticks, expected {5 * ticks}")
        summaries[a] = r.summary()
        summaries[a]["saturation_events"] = models[a].saturation_events     # clipped force words included
        host = r.host_times() if a == "fixed" else host
        models[a].reset()
    with cpu_hog():                                   # the same fixed-point loop beside a CPU-bound neighbour
        busy = loops["fixed"].run_realtime(ticks).summary()
    models["fixed"].reset()
    for a, tag in (("fixed", ""), ("float", "float.")):
        s = summaries[a]
        note = "fixed point (bridge)" if a == "fixed" else "baseline: float discrete"
        res.add(f"{tag}p50_tick_s.{n}", s["p50_s"], "s", f"run_realtime, {note}")
        res.add(f"{tag}p99_tick_s.{n}", s["p99_s"], "s", note)
        res.add(f"{tag}p999_tick_s.{n}", s["p999_s"], "s", note)
        res.add(f"{tag}max_tick_s.{n}", s["max_s"], "s", note)
        res.add(f"{tag}deadline_misses", s["deadline_misses"], "", f"of {ticks} ticks, {note}")
        res.add(f"{tag}deadline_misses.late_wakeup", s["late_wakeup_misses"], "",
                "of those, ticks whose compute fitted the budget but started late (woken late or descheduled)")
        res.add(f"{tag}max_lateness_s.{n}", s["max_lateness_s"], "s", f"largest wake-up lateness, {note}")
        res.add(f"{tag}saturation_events", s["saturation_events"], "", f"{note} (0: no word saturated)")
    res.add(f"p99_tick_s.{n}.contended", busy["p99_s"], "s", "fixed point, CPU-bound neighbour (target <= 5e-4)")
    res.add(f"max_tick_s.{n}.contended", busy["max_s"], "s", "fixed point, CPU-bound neighbour")
    res.add("deadline_misses.contended", busy["deadline_misses"], "", f"of {ticks} ticks, CPU-bound neighbour")
    res.add("deadline_misses.contended.late_wakeup", busy["late_wakeup_misses"], "",
            "of those, ticks whose compute fitted the budget but started late")
    res.add(f"max_lateness_s.{n}.contended", busy["max_lateness_s"], "s", "largest wake-up lateness, CPU-bound neighbour")
    res.add(f"fixed_vs_float_p50_ratio.{n}", summaries["fixed"]["p50_s"] / summaries["float"]["p50_s"], "x")
    res.add(f"fixed_vs_float_p99_ratio.{n}", summaries["fixed"]["p99_s"] / summaries["float"]["p99_s"], "x")

    force = np.zeros((n, 3))
    force[vertex] = (0.0, 0.0, -0.02)
    step = {a: median_time(lambda m=m: m.step(force, T), repeat=9, min_time=0.05) for a, m in models.items()}
    res.add(f"step_s.{n}", step["fixed"], "s", "model.step alone (5 chip steps), fixed point")
    res.add(f"float.step_s.{n}", step["float"], "s", "baseline: float discrete")
    res.add(f"fixed_vs_float_step_ratio.{n}", step["fixed"] / step["float"], "x")
    # the model the bridge runs (the stencil path on this grid) alone, and the CSR model beside it
    words = np.repeat(FixedModel(models["fixed"].prog).force_words(force[[vertex]])[None], 5, axis=0)
    cells = np.array([vertex], np.int64)
    direct = {}
    for tag, raw in (("", StencilModel(models["fixed"].prog)), ("csr_", FixedModel(models["fixed"].prog))):
        st = raw.initial()
        direct[tag] = median_time(lambda raw=raw, st=st: raw.advance(st, 5, cells, words), repeat=9, min_time=0.05)
        res.add(f"{tag}advance_s.{n}", direct[tag], "s", f"{type(raw).__name__}.advance alone, same 5 steps and words")
    res.add(f"stencil_vs_csr_advance_ratio.{n}", direct["csr_"] / direct[""], "x", "CSR time / stencil time")
    res.add(f"bridge_overhead_s.{n}", step["fixed"] - direct[""], "s",
            "step() - advance(): < 0 when the one-call tick (gather, force words, SI state in the kernel) "
            "beats advance() fed words")
    sim = loops["fixed"].run_simulated(ticks).summary()
    res.add(f"simulated_p99_tick_s.{n}", sim["p99_s"], "s", "run_simulated (not paced), fixed point")

    digital = [c for c in chip_names() if load_chip(c).microarch is not None]
    for c in digital:
        lat = LatencyModel(device, model_timing(models["fixed"], load_chip(c), T), host)
        st = lat.stages()
        res.add(f"chip_s.{c}.{n}", st["host_to_chip"] + st["chip_compute"] + st["read_back"], "s",
                "modelled chip stages of one tick (state read-back)")
        res.add(f"modelled_total_s.{c}.{n}", lat.total_s, "s", "modelled compute path of one tick")

    _largest_host_net(res, quick)

    sides = (10, 20, 40, 80, 160) if quick else tuple(range(10, 201, 10))
    fam = EllipsoidFamily()
    for c in digital:
        for pol in H_POLICIES:
            for rb in READBACKS:
                best = fam.largest(c, device, host, sides, pol, rb).n_largest or 0
                res.add(f"largest_net_side.{c}.{pol}.{rb}", best, "", f"rows = cols; {best * best} cells")
    return res


def _largest_host_net(res: Results, quick: bool) -> None:
    """The largest side x side ellipsoid net (the scene's object refined: ``EllipsoidFamily``, its
    pole holes and fixed cap kept, h stable, so the steps per tick grow with the side) whose
    fixed-point tick (``model.step`` over 1 ms simulated, 5 mN held on one cell of the free rim)
    has its p99 under 1 ms on this host, on one thread or (nets of 4096 cells or more) with threads
    auto (the model times its one-thread and split kernels and runs the faster), whichever has the
    lower p99: sides in steps of 10, then bisected to one side."""
    from cnn_array.models.stencil import PARALLEL_CELLS
    fam = EllipsoidFamily()
    ticks = 50 if quick else 1000         # p99: the 10th-slowest tick (of 200 it was the 2nd: one burst decided it)
    how = {}

    def p99_of(m: ChipDeformationModel, side: int) -> float:
        f = np.zeros((m.prog.n_cells, 3))
        f[m.prog.n_cells - side // 2] = (0.0, 0.0, -0.005)      # no word saturates (0.01 N: the onset does)
        for _ in range(3):
            m.step(f, T)
        times = np.empty(ticks)
        for k in range(ticks):
            t0 = time.perf_counter()
            m.step(f, T)
            times[k] = time.perf_counter() - t0
        return float(np.percentile(times, 99))

    def under_budget(side: int) -> bool:
        threads = ("one", "auto") if side * side >= PARALLEL_CELLS else ("one",)
        p99 = {}
        for th in threads:
            m = fam.model(side, threads=th)
            p99[th] = p99_of(m, side)
            tag = "" if th == "one" else ".pool"
            res.add(f"host_tick_p99_s.{side}x{side}{tag}", p99[th], "s", f"{m.steps_for(T)} chip steps per tick, "
                    f"{'one thread' if th == 'one' else 'threads auto (the faster of one thread and split, timed)'}, "
                    f"{m.saturation_events} saturation events")
        best = min(p99, key=p99.get)
        how[side] = "one thread" if best == "one" else "threads auto"
        return p99[best] < T

    best, over = 0, None
    for side in range(20, 201, 10):
        if not under_budget(side):
            over = side
            break
        best = side
    while over is not None and over - best > 1:
        mid = (best + over) // 2
        best, over = (mid, over) if under_budget(mid) else (best, mid)
    res.add("largest_net_cells_1khz", best * best, "", f"{best} x {best}, {how.get(best, '-')}: p99 tick under 1 ms "
            "(target >= 10000)")
    _steps_only(res, fam, 50 if quick else 100)


def _steps_only(res: Results, fam: EllipsoidFamily, side: int) -> None:
    """The chip steps of one tick of the side x side net alone (``StencilModel.advance``, many
    ticks' steps per call: no gather, force words, packing or SI state), median, on one thread
    and split: a floor under the tick no per-tick saving goes below. Also the kernel's rate in
    multiply-accumulates per second, to set beside ``cnnchip bench array``'s ``limit.mac_per_s``."""
    steps = fam.steps(side, "stable")
    prog = fam.model(side, threads="one").prog
    best = {}
    for th, parallel in (("one", False), ("split", True)):
        m = StencilModel(prog, parallel=parallel)
        st = m.initial()
        best[th] = median_time(lambda m=m, st=st: m.advance(st, 10 * steps), repeat=9) / 10
        res.add(f"steps_only_tick_s.{side}x{side}.{th}", best[th], "s",
                f"{steps} chip steps, {'one thread' if th == 'one' else 'split over the cores'}, no per-tick work")
        res.add(f"step_macs_per_s.{side}x{side}.{th}", m.macs_per_step() * steps / best[th], "MAC/s",
                f"{m.macs_per_step() / np.count_nonzero(~prog.fixed):.0f} MAC per live cell and step")
    res.add(f"steps_only_tick_s.{side}x{side}", min(best.values()), "s",
            "the faster of the two: over 1 ms, no saving outside the step loop brings this net to 1 kHz")
    # the other part of a tick: a held call of no steps (gather the force, pack, unpack, SI state;
    # split: on the model's team of threads, whose job post and wait come on top)
    n = prog.n_cells
    f = np.zeros((n, 3))
    f[n - side // 2] = (0.0, 0.0, -0.005)
    u, v = np.empty((n, 3)), np.empty((n, 3))
    for th, parallel in (("one", False), ("split", True)):
        m = StencilModel(prog, parallel=parallel)
        st = m.initial()
        m.advance_held(st, steps, f, 1.0, u, v)                 # (starts the team)
        t = median_time(lambda m=m, st=st: m.advance_held(st, 0, f, 1.0, u, v), repeat=15, min_time=0.01)
        res.add(f"tick_fixed_s.{side}x{side}.{th}", t, "s", "a held tick of no steps: force gathered, state in and out "
                f"of the padded layout, SI state ({'one thread' if th == 'one' else 'on the team of threads'})")
