"""``cnnchip haptics [SCENE] --out DIR``: close the 1 kHz servo loop around the chip model and report
its latency against the budget.

    cnnchip haptics [SCENE] --out DIR [--device NAME] [--chip NAME] [--model fixed|float]
                    [--trajectory push|pull|drag|FILE] [--ticks N] [--realtime]
                    [--stiffness K] [--damping B] [--readback state|contact] [--threads auto|one]
                    [--scaling]

Checks the coupling before running (Colgate-Schenkel passivity on the device side, and the held
coupling's growth on the model side), runs the loop (as fast as possible, or paced in real time),
and writes latency_report.md, latency.json, stage_breakdown.png, tick_histogram.png and
force_displacement.png (and with ``--scaling``: scaling.json, scaling.png, the largest ellipsoid net
each digital chip runs within the budget). Every file is written atomically. SI units.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cnn_array.chips import load_chip, names as chip_names
from cnn_array.haptic_bridge import (ARITHMETICS, H_POLICIES, READBACKS, ChipDeformationModel, EllipsoidFamily,
                                     coupling_growth, default_stiffness, digital_microarch, largest_stable_coupling,
                                     model_timing,
                                     readback_words, scene_trajectory)
from cnn_array.levels.fixed import THREADS
from cnn_array.provenance import versions
from cnn_array.scene import load_scene
from haptics.coupling import VirtualCoupling
from haptics.devices import available_devices, load_device
from haptics.latency import LatencyModel, latency_json, latency_report_md
from haptics.loop import ServoLoop
from haptics.passivity import check_passivity
from haptics.plots import plot_force_displacement, plot_stage_breakdown, plot_tick_histogram
from haptics.trajectories import KINDS, load_trajectory
from templates.atomic import atomic_path, check_result_folder, result_folder, write_text_atomic

__all__ = ["add_parser", "run", "SCALING_SIDES"]

SCALING_SIDES = tuple(range(10, 201, 10))


def add_parser(sub: argparse._SubParsersAction, name: str, summary: str) -> None:
    p = sub.add_parser(name, help=summary)
    p.add_argument("scene", nargs="?", help="deformation scene YAML path or shipped name (default: fig3-ellipsoid)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--device", default="omni", help=f"haptic device: {', '.join(available_devices())} or a YAML path "
                   "(default omni)")
    p.add_argument("--chip", help="override the scene's chip (digital, with a microarch section)")
    p.add_argument("--model", choices=ARITHMETICS, default="fixed", help="chip arithmetic (default fixed)")
    p.add_argument("--trajectory", default="pull", metavar="push|pull|drag|FILE",
                   help="scripted stylus motion at the scene's largest load cell, or a YAML/CSV/HDF5 file (default pull)")
    p.add_argument("--ticks", type=int, help="ticks to run (default: the trajectory's duration)")
    p.add_argument("--realtime", action="store_true", help="pace the loop at the rate on this machine")
    p.add_argument("--rate", type=float, default=1000.0, metavar="HZ", help="servo rate, Hz (default 1000)")
    p.add_argument("--stiffness", type=float, metavar="K",
                   help="coupling stiffness, N/m (default: half the smallest of the device limit, the passive "
                        "limit and the model-side stable limit)")
    p.add_argument("--damping", type=float, default=0.0, metavar="B", help="coupling damping, N s/m (default 0)")
    p.add_argument("--readback", choices=READBACKS, default="state",
                   help="chip read-back per tick: state = u, w of every live cell (default); contact = 3x3 "
                        "neighbourhood of the contact cell")
    p.add_argument("--threads", choices=THREADS, default="auto",
                   help="fixed point: 'one' runs every tick on this thread (a tighter tail on a shared machine), "
                        "'auto' splits nets of 4096 cells or more over the cores (default auto)")
    p.add_argument("--force-unstable", action="store_true", help="run even if the scene's dt exceeds the stable bound")
    p.add_argument("--scaling", action="store_true",
                   help="also find the largest ellipsoid net (10..200 per side) each digital chip runs in the budget")
    p.set_defaults(func=run)


def _trajectory(spec: str, model: ChipDeformationModel):
    if spec in KINDS:
        return scene_trajectory(model, spec)
    if not Path(spec).is_file():
        raise ValueError(f"--trajectory {spec!r}: expected push, pull, drag or a trajectory file (.yaml, .csv, .h5)")
    return load_trajectory(spec)


def _contact_vertex(model: ChipDeformationModel, traj) -> int:
    d = np.linalg.norm(model.rest_positions() - traj.position(0.0), axis=1)
    return int(np.argmin(np.where(model.prog.fixed, np.inf, d)))


HAPTICS_FILES = ("latency.json", "latency_report.md", "stage_breakdown.png", "tick_histogram.png",
                 "force_displacement.png", "scaling.json", "scaling.png")


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ValueError(f"--rate {args.rate!r}: expected a rate > 0 Hz")
    if args.ticks is not None and args.ticks < 1:
        raise ValueError(f"--ticks {args.ticks}: expected at least 1 tick")
    T = 1.0 / args.rate
    device = load_device(args.device)
    sc = load_scene(args.scene)
    if sc.kind != "deformation":
        raise ValueError(f"{sc.source}: the haptic loop needs a deformation scene, got an image scene")
    chip = load_chip(args.chip or sc.chip)
    digital_microarch(chip)
    model = ChipDeformationModel.from_scene(sc, args.chip, args.model, f_max_N=device.max_force_N,
                                            force_unstable=args.force_unstable, threads=args.threads)
    steps = model.steps_for(T)
    traj = _trajectory(args.trajectory, model)
    vertex = _contact_vertex(model, traj)
    check_result_folder(out, HAPTICS_FILES)            # before the loop runs: refuse a folder of someone else's files

    # checks before running: device side (Colgate-Schenkel) and model side (held coupling growth)
    k_model = largest_stable_coupling(model, vertex, T, args.damping, k_max=device.max_stiffness_N_per_m)
    k_c = args.stiffness
    if k_c is None:
        k_c = default_stiffness(device, args.damping, T, k_model, vertex)
    coupling = VirtualCoupling(k_c, args.damping)
    passivity = check_passivity(device, k_c, args.damping, T)
    growth = coupling_growth(model, vertex, k_c, args.damping, T)
    print(f"passivity: {passivity.message}")
    if not passivity.ok:
        print(f"warning: {passivity.message}", file=sys.stderr)
    model_msg = (f"model side: held coupling k_c = {k_c:.4g} N/m on cell {vertex} grows x{growth:.4f} per tick "
                 f"(stable below about {k_model:.4g} N/m)")
    print(model_msg)
    if growth > 1.0:
        print(f"warning: {model_msg}; the chip model will diverge or saturate", file=sys.stderr)

    ticks = args.ticks if args.ticks is not None else max(1, int(math.ceil(traj.end_time * args.rate)))
    if ticks < 1:
        raise ValueError(f"--ticks {ticks}: expected at least 1 tick")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # the passivity warning was printed above
        loop = ServoLoop(model, device, traj, coupling, rate_hz=args.rate, triangles=model.faces)
    loop.run_simulated(min(3, ticks))           # load the compiled kernels before timing
    model.reset()
    result = loop.run_realtime(ticks) if args.realtime else loop.run_simulated(ticks)

    timing = model_timing(model, chip, T, args.readback)
    lat = LatencyModel(device, timing, result.host_times(), args.rate)
    doc = latency_json(lat, result)
    doc.update({
        "scene": sc.name, "scene_hash": sc.hash, "arithmetic": args.model, "h_s": model.h, "steps_per_tick": steps,
        "simulated_time_s": model.t, "readback": args.readback, "readback_words": readback_words(model.prog, args.readback),
        "threads": args.threads,
        "trajectory": args.trajectory, "coupling_stiffness_N_per_m": k_c, "coupling_damping_Ns_per_m": args.damping,
        "passive": passivity.ok, "passivity_message": passivity.message, "contact_vertex": vertex,
        "coupling_growth_per_tick": growth, "largest_stable_coupling_N_per_m": k_model,
        "energy_growing": result.energy_growing, "saturation_events": model.saturation_events,
        "clamped_ticks": int(np.count_nonzero(result.clamped)), "model_stopped": model.stopped,
        "versions": versions(),
    })
    if model.stopped:
        print(f"warning: the chip model is not to be trusted: {model.stopped}", file=sys.stderr)
    figs = {"stage_breakdown.png": lambda p: plot_stage_breakdown(lat, p),
            "tick_histogram.png": lambda p: plot_tick_histogram(result, p),
            "force_displacement.png": lambda p: plot_force_displacement(result, p)}
    names = [*(["scaling.json", "scaling.png"] if args.scaling else []), *figs, "latency.json", "latency_report.md"]
    with result_folder(out, HAPTICS_FILES) as tmp:        # the folder holds the earlier report or this one, whole
        if args.scaling:
            doc["scaling"] = _scaling(sc, device, result.host_times(), args.rate, tmp)
        for name, fn in figs.items():
            fn(tmp / name)
        (tmp / "latency.json").write_text(json.dumps(doc, indent=2) + "\n")
        (tmp / "latency_report.md").write_text(_report(doc, lat, result, model_msg, list(figs)))
    written = [out / name for name in names]
    s = result.summary()
    print(f"{sc.name} on {chip.name} ({args.model}), {device.name}: {ticks} ticks ({result.mode}), {steps} chip steps "
          f"per tick; modelled tick {lat.total_s * 1e6:.1f} us of {lat.budget_s * 1e6:.0f} us; measured p50 "
          f"{s['p50_s'] * 1e6:.1f} us, p99 {s['p99_s'] * 1e6:.1f} us, {s['deadline_misses']} deadline misses")
    for f in written:
        print(f"  wrote {f}")
    return 0


def _report(doc: dict, lat: LatencyModel, result, model_msg: str, pngs: list[str]) -> str:
    lines = [f"# Haptic loop: {doc['scene']} on {lat.chip.name}", "",
             f"- device: {lat.device.name}; trajectory: {doc['trajectory']}; contact cell {doc['contact_vertex']}",
             f"- chip step h = {doc['h_s'] * 1e6:.4g} us, {doc['steps_per_tick']} steps per tick; simulated "
             f"{doc['simulated_time_s']:.6g} s in {doc['ticks']} ticks",
             f"- read-back: {doc['readback']} ({doc['readback_words']} words per tick)",
             f"- coupling: k_c = {doc['coupling_stiffness_N_per_m']:.4g} N/m, b_c = {doc['coupling_damping_Ns_per_m']:.4g} N s/m",
             f"- passivity: {doc['passivity_message']}",
             f"- {model_msg}",
             f"- energy growing: {doc['energy_growing']}; clamped ticks: {doc['clamped_ticks']}; "
             f"saturation events: {doc['saturation_events']}", "",
             latency_report_md(lat, result)]
    if "scaling" in doc:
        lines += ["## Largest ellipsoid net within the budget", "",
                  "| chip | h policy | read-back | largest side | cells |", "|---|---|---|---:|---:|"]
        top = max(SCALING_SIDES)
        for row in doc["scaling"]["largest"]:
            side = row["side"] or 0
            shown = f">= {top}" if side == top else (str(side) if side else "none")
            lines.append(f"| {row['chip']} | {row['h_policy']} | {row['readback']} | {shown} | {side * side} |")
        lines += ["", "h policy `stable`: h <= 0.9 x the net's stable bound (more steps per tick as the net "
                  "grows); `scene`: the scene's h for every size (unstable where h exceeds the bound, see "
                  "scaling.json). Host stages held at their measured values.", "", "![scaling](scaling.png)", ""]
    lines += [f"![{p[:-4]}]({p})" for p in pngs] + [""]
    return "\n".join(lines)


def _digital_chips() -> list[str]:
    return [n for n in chip_names() if load_chip(n).kind == "digital" and load_chip(n).microarch is not None]


def _scaling(sc, device, host_times: dict, rate_hz: float, out: Path) -> dict:
    """Largest net per digital chip, h policy and read-back; writes scaling.json and scaling.png."""
    fam = EllipsoidFamily(sc if sc.net.params.get("generator") == "ellipsoid" else None, rate_hz)
    largest, curves = [], {}
    for chip in _digital_chips():
        for pol in H_POLICIES:
            for rb in READBACKS:
                res = fam.largest(chip, device, host_times, SCALING_SIDES, pol, rb)
                largest.append({"chip": chip, "h_policy": pol, "readback": rb, "side": res.n_largest})
                curves[f"{chip}/{pol}/{rb}"] = [[n, tot] for n, tot in res.curve]
    steps = {pol: {s: fam.steps(s, pol) for s in SCALING_SIDES} for pol in H_POLICIES}
    doc = {"budget_s": 1.0 / rate_hz, "host_times_s": host_times, "sides": list(SCALING_SIDES),
           "steps_per_tick": steps, "h_stable_s": {s: fam.h_stable(s) for s in SCALING_SIDES},
           "largest": largest, "curves_total_s": curves}
    write_text_atomic(out / "scaling.json", json.dumps(doc, indent=2) + "\n")
    with atomic_path(out / "scaling.png") as tmp:
        _plot_scaling(curves, 1.0 / rate_hz, tmp)
    return {k: doc[k] for k in ("largest", "steps_per_tick")}


def _plot_scaling(curves: dict, budget_s: float, path: Path) -> None:
    chips = sorted({k.split("/")[0] for k in curves})
    fig = Figure(figsize=(6 * len(chips), 4.5))
    FigureCanvasAgg(fig)
    for j, chip in enumerate(chips):
        ax = fig.add_subplot(1, len(chips), j + 1)
        for key, pts in curves.items():
            c, pol, rb = key.split("/")
            if c != chip:
                continue
            arr = np.array(pts, dtype=float)
            ax.loglog(arr[:, 0] ** 2, arr[:, 1] * 1e6, "o-" if rb == "state" else "s--", ms=3,
                      label=f"h {pol}, read-back {rb}")
        ax.axhline(budget_s * 1e6, color="C3", lw=1, label="budget")
        ax.set_xlabel("cells (side x side ellipsoid net)")
        ax.set_ylabel("modelled tick (us)")
        ax.set_title(chip, fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=110)
