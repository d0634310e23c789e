"""Run a scene with one model and write its results (result.h5, summary.json, report.md, PNG)."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from cnn_array.chips import load_chip
from cnn_array.models.stencil import fixed_model
from cnn_array.models.float_discrete import FloatModel
from cnn_array.provenance import versions
from cnn_array.scene import Scene, scene_summary
from cnn_array.stability import omega_max, stable_step
from fixedpoint import to_float
from templates.atomic import atomic_path, write_text_atomic
from templates.program import ChipFormats, Program, program, program_card
from templates.template import Template, assemble

RESULT_SCHEMA = 1
CHUNK = 500           # steps between run-time checks (NaN, growth, saturation storms)


@dataclass
class RunResult:
    """What a run produced: final state in SI units, traces, counters and the run report."""

    scene: Scene
    model: str
    u: np.ndarray                      # (L, n) m, or (M, N) output y for image scenes
    v: np.ndarray | None
    steps: int
    wall_s: float
    trace_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace_u: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    saturation_events: int = 0
    report: dict = field(default_factory=dict)
    stopped: str = ""


def build_template(sc: Scene) -> Template:
    """Template of a deformation scene."""
    return assemble(sc.net, sc.material, sc.operator, fixed=sc.fixed)


def check_stability(t: Template, sc: Scene, force: bool = False) -> dict:
    """Predicted stable step; refuses an unstable dt (with the bound and the fix) unless forced."""
    om = omega_max(t)
    h_max = stable_step(om, sc.material.damping, sc.integrator)
    info = {"omega_max_rad_s": om, "h_stable_max_s": h_max, "dt_s": sc.dt, "stable": bool(sc.dt < h_max)}
    if sc.dt >= h_max and not force:
        raise ValueError(f"{sc.source}: dt={sc.dt:g} s is unstable for {sc.integrator} (largest mode "
                         f"{om:.4g} rad/s needs dt < {h_max:.4g} s); lower dt or pass --force-unstable")
    return info


def peak_load(loads: list, n_layers: int, n_cells: int) -> np.ndarray:
    """Load vectors summed per cell at full amplitude, (L, n) newtons."""
    F = np.zeros((n_layers, n_cells))
    for ld in loads:
        F[:, ld.vertex] += ld.force
    return F


def load_forces(loads: list, h: float, k0: int, steps: int, n_layers: int) -> tuple[np.ndarray, np.ndarray]:
    """Load cells and forces (steps, n_loads, L) in newtons at times (k0 + k) h (s)."""
    cells = np.array([ld.vertex for ld in loads], np.int64)
    tk = (k0 + np.arange(steps)) * h
    f = np.zeros((steps, cells.size, n_layers))
    for j, ld in enumerate(loads):
        f[:, j, :] = ld.factor(tk)[:, None] * ld.force[None, :]
    return cells, f


def make_program(t: Template, sc: Scene, formats: "ChipFormats | None" = None, h: float | None = None,
                 integrator: str | None = None) -> Program:
    """Chip program of a deformation scene, scaled from the static response to its loads.

    ``formats``, ``h`` and ``integrator`` override the scene's chip arithmetic, dt and integrator
    (studies sweep them); u_max is the largest static displacement under the peak loads (m).
    """
    from cnn_array.models.exact import equilibrium
    if formats is None:
        chip = load_chip(sc.chip)
        if chip.formats is None:
            raise ValueError(f"chip {chip.name} is {chip.kind}; the fixed-point model needs a digital chip")
        formats = chip.formats
    F = peak_load(sc.loads, t.n_layers, t.n_cells)
    f_max = float(np.abs(F).max()) or 1.0
    u_max = (float(np.abs(equilibrium(t, F)).max()) or 1e-3) if np.abs(F).max() > 0 else 1e-3
    return program(t, formats, sc.dt if h is None else h, integrator or sc.integrator, u_max=u_max, f_max=f_max)


def _run_deformation(sc: Scene, model: str, force_unstable: bool, progress: bool) -> RunResult:
    t0 = time.perf_counter()
    tmpl = build_template(sc)
    stab = check_stability(tmpl, sc, force_unstable)
    prog = make_program(tmpl, sc)
    L, n = tmpl.n_layers, tmpl.n_cells
    report = {"stability": stab, "program": prog.report.__dict__, "left_out": list(prog.report.left_out)}
    if "trace" not in sc.outputs:
        report["left_out"].append("trace not recorded (not in outputs)")
    trace_cells = np.array([ld.vertex for ld in sc.loads], np.int64) if "trace" in sc.outputs else np.zeros(0, np.int64)
    if model == "exact":
        from cnn_array.models.exact import ModalSolution, equilibrium
        if sc.steady_tol is not None:
            u = equilibrium(tmpl, peak_load(sc.loads, L, n))
            return RunResult(sc, model, u, np.zeros_like(u), 0, time.perf_counter() - t0, report=report)
        ms = ModalSolution(tmpl, sc.material.damping)
        loads = [(ld.vertex, ld.force, ld.profile) for ld in sc.loads]
        T = sc.duration
        u = ms.displacement(T, loads)
        eps = 1e-6 * T
        v = (ms.displacement(T + eps, loads) - ms.displacement(T - eps, loads)) / (2 * eps)
        tt = np.linspace(T / 200, T, 200) if trace_cells.size else np.zeros(0)
        tu = np.array([ms.displacement(x, loads)[:, trace_cells] for x in tt]) if trace_cells.size else np.zeros((0, L, 0))
        return RunResult(sc, model, u, v, 0, time.perf_counter() - t0, tt, tu, report=report)
    total = int(round(sc.duration / sc.dt)) if sc.duration is not None else int(round(sc.max_duration / sc.dt))
    every = max(1, total // 200) if trace_cells.size else 0
    if model == "fixed":
        fm = fixed_model(prog)
        st = fm.initial()
        report["left_out"] += fm.left_out()
    else:
        fl = FloatModel(prog)
        x, w = fl.initial()
    done, traces, stopped = 0, [], ""
    from tqdm import tqdm
    bar = tqdm(total=total, desc=f"{sc.name} [{model}]", unit="step", disable=not progress, leave=False)
    while done < total:
        k = min(CHUNK - CHUNK % every if every else CHUNK, total - done) if every else min(CHUNK, total - done)
        k = max(k, 1)
        cells, forces = load_forces(sc.loads, sc.dt, done, k, L)
        if model == "fixed":
            tu, _ = fm.advance(st, k, cells, fm.force_words(forces), every, trace_cells)
            traces.append(to_float(tu, prog.formats.state) * prog.u_scale)
            ev = sum(st.events_per_step[-k:])
            if ev > 0.1 * k * L * n:
                stopped = (f"saturation storm at step {done + k}: {ev} events in {k} steps; worst cell "
                           f"{int(np.argmax(st.events_per_cell))}")
            wmax = np.abs(to_float(st.w, prog.formats.vel)).max() * prog.u_scale
        else:
            tu, _ = fl.advance(x, w, k, cells, forces, every, trace_cells)
            traces.append(tu)
            if not np.all(np.isfinite(x)) or np.abs(x).max() > 1e6 * prog.u_scale * prog.formats.state.max_value:
                bad = np.argwhere(~np.isfinite(x) | (np.abs(x) > 1e6))
                p, i = (bad[0] if bad.size else (0, 0))
                stopped = f"divergence at step {done + k}: cell {int(i)}, layer {int(p)} (NaN or growth)"
            wmax = float(np.abs(w).max())
        done += k
        bar.update(k)
        if stopped:
            break
        if sc.steady_tol is not None and wmax / sc.dt < sc.steady_tol:
            break
    bar.close()
    if model == "fixed":
        u = to_float(st.x, prog.formats.state) * prog.u_scale
        v = to_float(st.w, prog.formats.vel) * prog.u_scale / sc.dt
        sat = int(st.events_per_cell.sum())
        report["saturation_events_per_cell_max"] = int(st.events_per_cell.max())
    else:
        u, v, sat = x.copy(), w / sc.dt, 0
    tr = np.concatenate(traces) if traces and traces[0].size else np.zeros((0, L, trace_cells.size))
    tt = (np.arange(1, tr.shape[0] + 1) * every * sc.dt) if every else np.zeros(0)
    report["steps"] = done
    if stopped:
        report["stopped"] = stopped
    return RunResult(sc, model, u, v, done, time.perf_counter() - t0, tt, tr, sat, report, stopped)


def _run_image(sc: Scene, model: str) -> RunResult:
    from cnn_array import library
    from cnn_array.models.firstorder_float import initial_state
    t0 = time.perf_counter()
    card = library.load(sc.template_name)
    x0 = initial_state(card, sc.image, sc.image)
    chip = load_chip(sc.chip)
    if chip.formats is None:
        raise ValueError(f"chip {chip.name} is {chip.kind}: run it with --model analog")
    prog = program_card(card, sc.image, chip.formats, integrator=sc.integrator)
    steps = int(round(card.t_end / card.h))
    report = {"program": prog.report.__dict__, "left_out": list(prog.report.left_out), "steps": steps}
    if model == "exact":
        from cnn_array.models.firstorder_reference import run_reference
        x = run_reference(card, sc.image, x0, card.t_end)
        sat = 0
    elif model == "float":
        fl = FloatModel(prog)
        xs, ws = fl.initial(x0.ravel())
        fl.advance(xs, ws, steps)
        x, sat = xs.reshape(sc.image.shape), 0
    else:
        from fixedpoint import quantize
        fm = fixed_model(prog)
        report["left_out"] += fm.left_out()
        st = fm.initial(quantize(x0.ravel(), chip.formats.state))
        fm.advance(st, steps)
        x, sat = to_float(st.x, chip.formats.state).reshape(sc.image.shape), int(st.events_per_cell.sum())
    y = np.clip(x, -1, 1)
    return RunResult(sc, model, y, None, steps, time.perf_counter() - t0, saturation_events=sat, report=report)


def run_scene(sc: Scene, model: str | None = None, force_unstable: bool = False, progress: bool = False,
              vcd: str | None = None) -> RunResult:
    """Run ``sc`` with ``model`` (default: the scene's) and return the result (nothing written).

    ``vcd``: with the cycle model, write the waveform of the first steps to this file.
    """
    model = model or sc.model
    if model == "cycle":
        from cnn_array.cycle.run import run_cycle
        return run_cycle(sc, vcd=vcd, progress=progress, force_unstable=force_unstable)
    if model == "analog":
        from cnn_array.analog.run import run_analog
        return run_analog(sc, load_chip(sc.chip))
    if sc.kind == "image":
        return _run_image(sc, model)
    return _run_deformation(sc, model, force_unstable, progress)


def write_results(res: RunResult, out: Path, compare: dict | None = None) -> list[Path]:
    """Write result.h5, summary.json, report.md and a PNG into ``out`` (each atomically)."""
    out.mkdir(parents=True, exist_ok=True)
    sc = res.scene
    summary = {"schema_version": RESULT_SCHEMA, "scene": scene_summary(sc), "model": res.model, "steps": res.steps,
               "wall_time_s": res.wall_s, "saturation_events": res.saturation_events, "versions": versions(),
               "report": json.loads(json.dumps(res.report, default=str))}
    if compare:
        summary["compare"] = compare
    with atomic_path(out / "result.h5") as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs.update({"format": "cnnchip-result", "schema_version": RESULT_SCHEMA, "scene_hash": sc.hash,
                            "scene": sc.name, "model": res.model, "chip": sc.chip, "steps": res.steps,
                            "saturation_events": res.saturation_events, "wall_time_s": res.wall_s,
                            "versions": json.dumps(versions()), "h": sc.dt if sc.kind == "deformation" else 0.0})
            if sc.kind == "image":
                f["y"] = res.u
            else:
                if "u" in sc.outputs:
                    f["u"] = res.u
                if "v" in sc.outputs and res.v is not None:
                    f["v"] = res.v
                if res.trace_t.size:
                    g = f.create_group("trace")
                    g["t"] = res.trace_t
                    g["u"] = res.trace_u
                    g.attrs["cells"] = [ld.vertex for ld in sc.loads]
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, default=str) + "\n")
    png = out / ("output.png" if sc.kind == "image" else "deformed.png")
    _plot(res, png)
    write_text_atomic(out / "report.md", _report_md(res, summary, png.name))
    return [out / "result.h5", out / "summary.json", out / "report.md", png]


def _plot(res: RunResult, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sc = res.scene
    if sc.kind == "image":
        from cnn_array.images import write_image
        write_image(path, res.u)
        return
    V = sc.net.V if sc.net.V.shape[1] == 3 else np.column_stack([sc.net.V, np.zeros(len(sc.net.V))])
    U = res.u.T if res.u.shape[0] == 3 else np.column_stack([res.u.T, np.zeros(res.u.shape[1])])
    mag = np.abs(U).max() or 1.0
    scale = 0.2 * np.ptp(V, axis=0).max() / mag
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    P = V + scale * U
    ax.plot_trisurf(P[:, 0], P[:, 1], P[:, 2], triangles=sc.net.F, color="tab:orange", alpha=0.6, linewidth=0.2,
                    edgecolor="k")
    for ld in sc.loads:            # loaded cells and the force direction
        ax.scatter(*P[ld.vertex], color="tab:blue", s=30)
        f = ld.force if ld.force.size == 3 else np.append(ld.force, 0.0)
        ax.quiver(*P[ld.vertex], *(0.15 * np.ptp(V, axis=0).max() * f / (np.linalg.norm(f) or 1.0)), color="tab:blue")
    if sc.fixed.size:
        ax.scatter(*P[sc.fixed].T, color="k", s=4)
    ax.view_init(elev=8, azim=-60)
    ax.set_title(f"{sc.name} ({res.model}), displacement x{scale:.3g}; load blue, fixed black")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _report_md(res: RunResult, summary: dict, png: str) -> str:
    sc = res.scene
    lines = [f"# Run report: {sc.name}", "", sc.description, "",
             f"- model: **{res.model}**, chip: {sc.chip}, integrator: {sc.integrator}",
             f"- steps: {res.steps}, wall time: {res.wall_s:.3f} s, saturation events: {res.saturation_events}"]
    if sc.kind == "deformation":
        lines.append(f"- max |u|: {np.abs(res.u).max():.4e} m")
        st = res.report.get("stability", {})
        if st:
            lines.append(f"- stability: largest mode {st['omega_max_rad_s']:.4g} rad/s, stable dt < "
                         f"{st['h_stable_max_s']:.4g} s, dt = {st['dt_s']:.4g} s")
    if res.stopped:
        lines.append(f"- **stopped early**: {res.stopped}")
    pr = res.report.get("program", {})
    if pr:
        lines += ["", "## Chip program", f"- coefficient error: max abs {pr['coef_max_abs_error']:.3e}, "
                  f"relative {pr['coef_max_rel_error']:.3e}",
                  f"- taps: {pr['active_taps']} active of {pr['slot_taps']} slots; {pr['dead_taps']} dead "
                  f"(rounded to zero), {pr['saturated_taps']} saturated"]
    lines += ["", "## Left out (DESIGN 9)"] + [f"- {x}" for x in res.report.get("left_out", [])]
    cmp_ = summary.get("compare")
    if cmp_:
        lines += ["", "## Error against the exact reference", "", "| part | max abs | relative L2 |", "|---|---|---|"]
        for k in ("discretisation", "quantization", "total"):
            if k in cmp_:
                lines.append(f"| {k} | {cmp_[k]['max_abs']:.3e} | {cmp_[k]['rel_l2']:.3e} |")
    lines += ["", f"![result]({png})", ""]
    return "\n".join(lines)


def error(a: np.ndarray, ref: np.ndarray) -> dict:
    """max abs and relative L2 of a against ref."""
    d = np.asarray(a) - np.asarray(ref)
    nr = float(np.linalg.norm(ref)) or 1.0
    return {"max_abs": float(np.abs(d).max()), "rel_l2": float(np.linalg.norm(d) / nr)}
