"""Run a scene on one level and write its results (result.h5, summary.json, report.md, PNG).

``run_scene`` builds the scene's problem, asks the level whether it can run it, checks the
stability of the step and drives the level (``cnn_array.driver``); ``write_results`` writes the
result folder.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from cnn_array import levels
from cnn_array.driver import Checks, Driver, growth_limit
from cnn_array.levels import NOTHING, Record
from cnn_array.models.exact import Statics
from cnn_array.precision import DEFAULT_TOL, predict
from cnn_array.problem import Problem, run_steps, scene_problem
from cnn_array.provenance import host, versions
from cnn_array.scene import Scene, named, scene_summary
from cnn_array.stability import check_stability
from cnn_array.studies.sweep import clean_json
from templates.atomic import check_result_folder, result_folder

__all__ = ["error", "RESULT_SCHEMA", "run_scene", "RunResult", "TRACE_ROWS", "write_results"]

RESULT_SCHEMA = 1
STOPPED = "stopped"   # the subfolder a stopped run's results go to
TRACE_PNG = "trace.png"
RUN_FILES = ("result.h5", "summary.json", "report.md", "deformed.png", "output.png", TRACE_PNG, STOPPED)
TRACE_ROWS = 200      # trace rows of a run that records the load cells' trajectory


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
    steady: str | None = None          # until-steady runs: "reached", "frozen", "not reached" or "closed form"
    files: list = field(default_factory=list)


def run_scene(sc: Scene, model: str | None = None, force_unstable: bool = False, progress: bool = False,
              vcd: str | None = None, problem: Problem | None = None, announce: Callable[[], None] | None = None,
              tol: float = DEFAULT_TOL, accept_imprecise: bool = False, figures: bool = True,
              **options) -> RunResult:
    """Run ``sc`` on level ``model`` (default: the scene's) and return the result (nothing written).

    ``vcd``: with the cycle model, write the waveform of the first steps to this file;
    ``options``: the level's options (``levels.get``); ``problem``: a problem already built for
    the scene (``cnn_array.problem.scene_problem``); ``announce``: called once the level has
    accepted the problem, before the run starts. A model that cannot run the scene on its chip is
    refused with one line (``Level.supports``).

    A deformation scene on a digital level is checked before it runs (``cnn_array.precision``):
    a predicted static error above ``tol`` (relative to the largest static displacement), loads
    that quantize to zero or a saturating static response are refused in one line, unless
    ``accept_imprecise`` (then they are warnings). ``tol`` is also the residual tolerance of
    ``until: steady``. ``figures=False`` leaves the level's own figures (``Level.report``: the
    tile plan, cycles) out of the report, for callers that want the words only.
    """
    t0 = time.perf_counter()
    model = model or sc.model
    if vcd is not None:
        if model != "cycle":
            raise ValueError("--vcd FILE needs the cycle model: add --model cycle")
        options["vcd"] = vcd
    level = levels.get(model, **options)
    try:
        p = problem or scene_problem(sc)
    except ValueError as exc:
        raise named(sc.source, exc) from None
    level.require(p)
    report: dict = {}
    if p.program is not None:
        report["program"] = p.program.report.__dict__
        report["left_out"] = list(p.program.report.left_out)
    else:
        report["left_out"] = []
    warnings: list[str] = []
    statics = None
    if sc.kind == "deformation":
        report = {"stability": check_stability(p.template, sc, force_unstable), **report}
        if level.digital and p.program is not None:
            statics = Statics(p.template)              # one factorisation for the guard and the steady test
            pr = predict(p.program, p.template, p.loads.peak(p.n_cells), tol, p.loads.cells, statics)
            report["precision"] = pr.as_dict()
            if pr.imprecise and not accept_imprecise:
                raise ValueError(f"{sc.source}: {pr.warnings()[0]}; or pass --accept-imprecise")
            warnings += pr.warnings()
    if announce is not None:
        announce()
    record = NOTHING
    total = run_steps(sc)
    if sc.kind == "deformation" and "trace" in sc.outputs and sc.loads:
        record = Record(every=max(1, total // TRACE_ROWS), cells=p.loads.cells)
    elif sc.kind == "deformation":
        report["left_out"].append("trace not recorded (not in outputs)")
    checks = Checks(growth_limit=growth_limit(p), steady_tol=sc.steady_tol, static_tol=tol)
    drv = Driver(level, p, record=record, checks=checks, keep=False, statics=statics)   # per-step series not reported
    out = drv.run(total, p.loads if sc.kind == "deformation" else None, progress=progress,
                  label=f"{sc.name} [{level.name}]")
    st = out.state
    report["left_out"] += level.left_out(st)
    if figures:
        report.update(level.report(st))
    report["steps"] = out.steps
    if out.stopped:
        report["stopped"] = out.stopped
    if out.steady is not None:
        report["steady_state"] = out.steady
    if out.residual is not None:
        report["residual"] = out.residual
    warnings += steady_warnings(sc, out.steady, out.residual, drv.speed()) if not out.stopped else []
    report["warnings"] = warnings
    sat = int(st.events_per_cell.sum()) if st.events_per_cell is not None else 0
    if st.events_per_cell is not None and sc.kind == "deformation":
        report["saturation_events_per_cell_max"] = int(st.events_per_cell.max(initial=0))
    if sc.kind == "image":
        u, v = level.output(st), None
    else:
        u, v = level.to_si(st)
        u, v = np.array(u), (None if v is None else np.array(v))
    return RunResult(sc, model, u, v, out.steps, time.perf_counter() - t0, out.t, out.u, sat, report,
                     out.stopped, out.steady)


def steady_warnings(sc: Scene, steady: str | None, residual: dict | None, speed: float) -> list[str]:
    """One line for an ``until: steady`` run that did not reach the equilibrium (none otherwise)."""
    r = residual or {}
    off = (f"the residual |F - K u| is {r['force_n']:.3g} N, displacing by {r['displacement_m']:.3g} m = "
           f"{r['relative']:.3g} of the static solution (tol {r['tol']:g})") if r else ""
    if steady == "frozen":
        return [f"frozen, not steady: the chip's words stopped changing away from the equilibrium ({off}); the result "
                "is off by about that much: set arithmetic.noise_shaping: error_feedback, use more state / velocity "
                "fractional bits or another dt"]
    if steady == "not reached":
        why = f"max |v| = {speed:.3g} m/s (tol {sc.steady_tol:g} m/s)" + (f", {off}" if off else "")
        return [f"steady state not reached in max_duration = {sc.max_duration:g} s: {why}; raise max_duration "
                "or tol (the result is the state at max_duration)"]
    return []


def result_target(out: Path, stopped: bool) -> Path:
    """Where a run's files go: ``out``, or ``out/stopped`` for a run a check stopped early (it never
    replaces a complete earlier result)."""
    return Path(out) / STOPPED if stopped else Path(out)


def check_out(out: Path, carry: tuple[str, ...] = ()) -> None:
    """Refuse (one line, before any work) an ``--out`` folder holding files a run does not write."""
    check_result_folder(Path(out), RUN_FILES + carry)


def write_results(res: RunResult, out: Path, compare: dict | None = None) -> list[Path]:
    """Write result.h5, summary.json, report.md and a PNG into ``out`` as one unit
    (``templates.atomic.result_folder``: the folder holds the earlier complete result or this one,
    never a mix). A stopped run goes to ``out/stopped`` with ``status: stopped``. A waveform the
    run wrote inside ``out`` (``--vcd``) is kept in the new folder."""
    sc = res.scene
    target = result_target(out, bool(res.stopped))
    vcd = res.report.get("cycles", {}).get("vcd", {}).get("file")
    carry = (Path(vcd).name,) if vcd and Path(vcd).resolve().parent == target.resolve() else ()
    report = json.loads(json.dumps(res.report, default=str))
    tiling = report.pop("tiling", None)
    summary = {"schema_version": RESULT_SCHEMA, "status": "stopped" if res.stopped else "complete",
               "scene": scene_summary(sc), "model": res.model, "steps": res.steps,
               "wall_time_s": res.wall_s, "saturation_events": res.saturation_events,
               "warnings": list(res.report.get("warnings", [])), "versions": versions(),
               "host": host(), "report": report}
    if tiling is not None:                   # a run that did not need tiling has no such key
        summary["tiling"] = tiling
    if res.steady is not None:
        summary["steady_state"] = res.steady
    synthesis = _synthesis(sc.chip)
    if synthesis is not None:                # cnnchip synth --pnr measured this chip's clock
        summary["synthesis"] = synthesis
    if compare:
        summary["compare"] = compare
    png_name = "output.png" if sc.kind == "image" else "deformed.png"
    with result_folder(target, RUN_FILES + carry, carry) as tmp:
        with h5py.File(tmp / "result.h5", "w") as f:
            f.attrs.update({"format": "cnnchip-result", "schema_version": RESULT_SCHEMA, "scene_hash": sc.hash,
                            "scene": sc.name, "model": res.model, "chip": sc.chip, "steps": res.steps,
                            "status": summary["status"], "saturation_events": res.saturation_events,
                            "wall_time_s": res.wall_s, "versions": json.dumps(versions()),
                            "h": sc.dt if sc.kind == "deformation" else 0.0})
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
        (tmp / "summary.json").write_text(json.dumps(clean_json(summary), indent=2, default=str, allow_nan=False) + "\n")
        _plot(res, tmp / png_name)
        pngs = [png_name]
        if res.trace_t.size:
            from cnn_array.figures import trace_figure
            trace_figure(tmp / TRACE_PNG, res.trace_t, res.trace_u, [ld.vertex for ld in sc.loads],
                         f"{sc.name} ({res.model}): displacement of the loaded cells",
                         weights=[float(np.linalg.norm(ld.force)) for ld in sc.loads])
            pngs.append(TRACE_PNG)
        (tmp / "report.md").write_text(_report_md(res, summary, pngs))
    return [target / n for n in ("result.h5", "summary.json", "report.md", *pngs, *carry)]


def _synthesis(chip_name: str) -> dict | None:
    """The chip's recorded place-and-route Fmax against its clock figure (``cnnchip synth --pnr``)."""
    from cnn_array.chips import load_chip
    from cnn_array.synth import synthesis_record
    chip = load_chip(chip_name)
    return None if chip.microarch is None else synthesis_record(chip.name, chip.microarch.clock_hz)


def _plot(res: RunResult, path: Path) -> None:
    sc = res.scene
    if sc.kind == "image":
        from cnn_array.images import write_image
        write_image(path, res.u)
        return
    from cnn_array.figures import deformation_figure
    deformation_figure(path, sc.net.V, sc.net.F, res.u.T, f"{sc.name} ({res.model} model, {sc.chip})",
                       [ld.vertex for ld in sc.loads], [ld.force for ld in sc.loads], sc.fixed)


def _report_md(res: RunResult, summary: dict, pngs: list[str]) -> str:
    sc = res.scene
    lines = [f"# Run report: {sc.name}", ""]
    warned = [f"> **warning**: {w}" for w in res.report.get("warnings", [])]
    lines += warned + ([""] if warned else []) + [
        sc.description, "", f"- model: **{res.model}**, chip: {sc.chip}, integrator: {sc.integrator}",
        f"- steps: {res.steps}, wall time: {res.wall_s:.3f} s, saturation events: {res.saturation_events}"]
    syn = summary.get("synthesis")
    if syn is not None:
        lines.append(f"- chip clock: {syn['clock_hz'] / 1e6:g} MHz assumed; measured Fmax {syn['fmax_hz'] / 1e6:.1f} MHz on "
                     f"{syn['part']} ({syn['configuration']}, cnnchip synth --pnr): the figure "
                     f"{'holds' if syn['clock_holds'] else 'does not hold'}")
    if sc.kind == "deformation":
        lines.append(f"- max |u|: {np.abs(res.u).max():.4e} m")
        st = res.report.get("stability", {})
        if st:
            lines.append(f"- stability: largest mode {st['omega_max_rad_s']:.4g} rad/s, stable dt < "
                         f"{st['h_stable_max_s']:.4g} s, dt = {st['dt_s']:.4g} s")
        pc = res.report.get("precision")
        if pc:
            lines.append(f"- precision: predicted static error {pc['predicted_bound']:.3g} of the largest static "
                         f"displacement {pc['u_ref_m']:.4g} m (coefficient rounding {pc['coefficient_error']:.3g}, "
                         f"deadband {pc['deadband_error']:.3g}; tol {pc['tol']:g})")
        if res.steady is not None:
            r = res.report.get("residual")
            lines.append(f"- steady state: **{res.steady}**" + (
                f" (residual {r['force_n']:.3g} N, {r['relative']:.3g} of the static solution)" if r else ""))
    if res.stopped:
        lines.append(f"- **stopped early**: {res.stopped}")
    pr = res.report.get("program", {})
    if pr:
        lines += ["", "## Chip program", f"- coefficient error: max abs {pr['coef_max_abs_error']:.3e}, "
                  f"relative {pr['coef_max_rel_error']:.3e}",
                  f"- taps: {pr['active_taps']} active of {pr['slot_taps']} slots; {pr['dead_taps']} dead "
                  f"(rounded to zero), {pr['saturated_taps']} saturated"]
    lines += _tiling_md(res.report.get("tiling"))
    lines += ["", "## Left out (not computed: the scene does not need it)"] + \
        [f"- {x}" for x in res.report.get("left_out", [])]
    cmp_ = summary.get("compare")
    if cmp_:
        lines += ["", "## Error against the exact reference", "", "| part | max abs | relative L2 |", "|---|---|---|"]
        for k in ("discretisation", "quantization", "total"):
            if k in cmp_:
                lines.append(f"| {k} | {cmp_[k]['max_abs']:.3e} | {cmp_[k]['rel_l2']:.3e} |")
    lines += [""] + [f"![{p[:-4]}]({p})" for p in pngs] + [""]
    return "\n".join(lines)


def _tiling_md(t: dict | None) -> list[str]:
    """The report.md section of a tiled run (docs/tiling.md); none for an untiled one."""
    if not t:
        return []
    if "border_diff_pixels" in t:          # an image larger than the analog array
        far = t["border_diff_max_seam_distance"]
        return ["", "## Tiling (image larger than the array)",
                f"- tiled: {t['tiles']} windows ({t['split'][0]} x {t['split'][1]}) of the {t['array'][0]} x "
                f"{t['array'][1]} array for the {t['image'][0]} x {t['image'][1]} image, halo {t['halo']} pixels "
                f"requested, {t['halo_min_achieved']} achieved at the closest seam",
                f"- host transfers: {t['bytes_in']} bytes in, {t['bytes_out']} bytes out; latency "
                f"{t['latency_s'] * 1e6:.1f} us (template loaded once, every window loaded, settled and read)",
                f"- tile-border effect: {t['border_diff_pixels']} pixels differ (max |dy| {t['border_diff_max_abs']:.3g}"
                + (f", up to {far} pixels from a seam" if far is not None else "") + f"); {t['border_reference']}"]
    lines = ["", "## Tiling (net larger than the chip's memories)",
             f"- tiled: {t['tiles']} tiles ({t['split'][0]} x {t['split'][1]}), largest window {t['tile_max'][0]} x "
             f"{t['tile_max'][1]} cells, halo {t['halo']} cells = {t['steps_per_round']} steps per round; untiled it "
             f"needs {'; '.join(t['exceeds'])}",
             f"- host transfers: {t['transfer_words_per_round']['in']} words in and "
             f"{t['transfer_words_per_round']['out']} out per round = {t['transfer_words_per_step']:.1f} words per step "
             f"(templates {'resident, loaded once' if t['templates_resident'] else 'reloaded every round'})",
             f"- cycles per step: {t['cycles_per_step']:.1f} tiled against {t['untiled_cycles_per_step']} untiled "
             f"(+{t['extra_cycles_per_step']:.1f}, of which {t['transfer_cycles_per_step']:.1f} host bus; "
             f"{t['macs_vs_untiled']:.2f} x the untiled multiplies, halos recomputed); "
             f"{t['latency_s_per_step'] * 1e6:.2f} us per step"]
    if "measured_cycles_per_step" in t:
        lines.append(f"- measured by the cycle model: {t['measured_cycles_per_step']:.1f} cycles per step "
                     f"({t['measured_transfer_cycles_per_step']:.1f} on the host bus, force writes included)")
    return lines


def error(a: np.ndarray, ref: np.ndarray) -> dict:
    """max abs and relative L2 of a against ref."""
    d = np.asarray(a) - np.asarray(ref)
    nr = float(np.linalg.norm(ref)) or 1.0
    return {"max_abs": float(np.abs(d).max()), "rel_l2": float(np.linalg.norm(d) / nr)}
