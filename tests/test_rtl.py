"""The Verilog reference design (rtl/) against the models, bit for bit and cycle for cycle.

Every case runs the RTL (Icarus and/or Verilator) and checks it three ways: against the cycle
model (``cnn_array.cycle``, the reference verify-rtl uses), against the fixed-point functional
model's state words (an independent implementation of the step), and against the closed-form
cycle count ``microarch.step_cycles``. Tolerance: none (integer words and cycle counts).
"""
from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cnn_array import rtl_verify as rv
from cnn_array.chips import load_chip
from cnn_array.microarch import step_cycles
from cnn_array.models.fixed import FixedModel

pytestmark = [pytest.mark.rtl,
              pytest.mark.skipif(shutil.which("iverilog") is None or shutil.which("verilator") is None,
                                 reason="needs iverilog and verilator")]

PLANE = """\
name: rtl-test-plane
mesh: {{generator: plane, rows: {rows}, cols: {cols}, size: [0.05, 0.05], dim: {dim}}}
material: {{E: 1.0e4, nu: 0.3, thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}}
operator: navier
fixed: {{rows: [0]}}
loads:
  - {{vertex: {corner}, force: {force}, profile: {{kind: ramp, t_ramp: 0.001}}}}
chip: {chip}
integrator: {integrator}
dt: 2.0e-4
duration: 0.01
"""
EDGE = """\
name: rtl-test-edge
template: {template}
input: {{pattern: shapes, size: [{rows}, {cols}]}}
chip: falcon-fpga
integrator: {integrator}
"""


def plane_scene(tmp: Path, rows: int, cols: int, dim: int, chip: str = "falcon-fpga",
                integrator: str = "symplectic_euler") -> str:
    force = [0.0, 0.2, 0.05][:dim]
    path = tmp / f"plane-{rows}x{cols}x{dim}-{chip}-{integrator}.yaml"
    path.write_text(PLANE.format(rows=rows, cols=cols, dim=dim, corner=rows * cols - 1, force=force, chip=chip,
                                 integrator=integrator))
    return str(path)


def edge_scene(tmp: Path, rows: int, cols: int, template: str = "EDGE", integrator: str = "chua_yang") -> str:
    path = tmp / f"{template}-{rows}x{cols}-{integrator}.yaml"
    path.write_text(EDGE.format(template=template, rows=rows, cols=cols, integrator=integrator))
    return str(path)


def micro(chip: str = "falcon-fpga", **kw) -> object:
    """The chip's micro-architecture with fields replaced (the pipeline deepens for K as needed)."""
    ma = load_chip(chip).microarch
    ma = rv.with_microarch(ma, kw.pop("pes", None), kw.pop("multipliers_per_pe", None))
    return dataclasses.replace(ma, **kw)


def check(case: rv.RtlCase, sims: tuple[str, ...], seed: int | None = 0) -> rv.Trace:
    """Run ``case`` (from a random state unless ``seed`` is None, so every tap of every cell
    matters) on each simulator; assert agreement with the cycle model, the functional model and
    the closed form; return the last RTL trace."""
    if seed is not None:
        case = rv.random_state(case, seed)
    ref = rv.reference(case)
    fm = FixedModel(case.program)
    st = fm.initial(case.x0, case.w0)
    fu, fw = fm.advance(st, case.steps, case.load_cells, case.load_words, trace_every=1,
                        trace_cells=np.arange(case.program.n_cells))
    closed = [step_cycles(case.program, case.ma, int(h)).total for h in case.host_words()]
    got = None
    for sim in sims:
        got = rv.simulate(case, sim)
        assert rv.first_mismatch(ref, got) is None, f"{sim}: {rv.first_mismatch(ref, got)}"
        assert not got.selfcheck_failed and "PASS" in got.selfcheck, got.selfcheck
        np.testing.assert_array_equal(got.u, fu)
        if case.program.kind == "second_order":
            np.testing.assert_array_equal(got.w, fw)
        assert got.cycles.tolist() == closed
        assert got.events.tolist() == list(st.events_per_step)
    live = ~case.program.fixed
    moved = (got.u[-1] != case.x0)[:, live].mean()
    assert moved > (0.5 if seed is not None else 0.0), f"only {moved:.0%} of the live state words moved"
    return got


# ------------------------------------------------------------------ the brief's grid, both simulators

@pytest.mark.parametrize("dim, pes, k", [(2, 2, 3), (3, 1, 9)])
def test_plane_4x5_second_order(tmp_path, dim, pes, k):
    ma = micro(pes=pes, multipliers_per_pe=k)
    case = rv.case_from_scene(plane_scene(tmp_path, 4, 5, dim), steps=8, ma=ma)
    assert case.program.n_layers == dim
    got = check(case, ("iverilog", "verilator"))
    assert got.cycles.max() > got.cycles.min()      # host writes only while the ramp changes the forces


def test_edge_8x8_first_order(tmp_path):
    ma = micro(pes=2, multipliers_per_pe=1)
    case = rv.case_from_scene(edge_scene(tmp_path, 8, 8), steps=12, ma=ma)
    assert case.program.kind == "first_order"
    check(case, ("iverilog", "verilator"))


# ------------------------------------------------------------------ more of the design, Icarus only

def test_template_bandwidth_stall_and_castle_arithmetic(tmp_path):
    """castle-asic (12-bit words, half_up), space-variant, K = 3 multipliers but W = 2 template
    words per cycle: c_p = ceil(T_p / 2), the template-bandwidth stall of the closed form."""
    ma = micro("castle-asic", pes=2, template_words_per_cycle=2)
    case = rv.case_from_scene(plane_scene(tmp_path, 4, 5, 3, chip="castle-asic"), steps=6, ma=ma)
    assert step_cycles(case.program, ma).template_stall > 0
    check(case, ("iverilog",))


def test_fsr_uneven_stripes_and_wide_bus(tmp_path):
    """FSR first order on 3 PEs over 8 columns (stripes 2, 3, 3), 3 halo words per cycle, no
    barrier, and a bus of 2.5 words per cycle (credit counter over 3 lanes)."""
    ma = micro(pes=3, multipliers_per_pe=3, halo_words_per_cycle=3, barrier_cycles=0, bus_words_per_cycle=2.5)
    case = rv.case_from_scene(edge_scene(tmp_path, 6, 8, integrator="fsr"), steps=8, ma=ma)
    check(case, ("iverilog",))
    case2 = rv.case_from_scene(plane_scene(tmp_path, 4, 6, 3), steps=4, ma=ma)
    check(case2, ("iverilog",))


def test_other_modes_neighbour_mask_and_events(tmp_path):
    """Forward Euler on a custom chip (floor rounding, wrap overflow, saturate_sym accumulator,
    velocity words coarser than the state: the w -> u cast shifts left), a neighbour table that
    is no named boundary rule (exported as nbr.hex, used as a validity mask), and forces large
    enough to wrap and saturate (events counted per step)."""
    from cnn_array.problem import build_template
    from cnn_array.scene import load_scene
    from fixedpoint import Format
    from templates.program import ChipFormats, program
    sc = load_scene(plane_scene(tmp_path, 4, 5, 2, integrator="forward_euler"))
    tmpl = build_template(sc)
    chip = ChipFormats("odd", state=Format(16, 12), coef=Format(16, 14), velocity=Format(16, 10), acc_bits=34,
                       rounding="floor", overflow="wrap", coef_rounding="half_even", acc_overflow="saturate_sym")
    prog = program(tmpl, chip, sc.dt, "forward_euler", u_max=2e-5, f_max=0.05)
    nbr, coef = prog.nbr.copy(), prog.coef.copy()
    nbr[7, 2] = -1                                    # one tap of one cell removed: not a named rule
    coef[:, :, 7, 2] = 0
    prog = dataclasses.replace(prog, nbr=nbr, coef=coef)
    ma = micro(pes=2, multipliers_per_pe=3)
    L, S = prog.n_layers, 10
    cells = np.array([19, 19, 18])                    # a repeated cell: the later host word wins
    forces = np.linspace(0.0, 0.2, S)[:, None, None] * np.array([1.0, -0.6])[None, None, :] * np.ones((1, 3, 1))
    words = FixedModel(prog).force_words(forces)
    case = rv.RtlCase("odd modes", prog, ma, np.zeros((L, prog.n_cells), np.int64),
                      np.zeros((L, prog.n_cells), np.int64), cells, words, S)
    work = tmp_path / "odd"
    got = rv.simulate(case, "iverilog", work=work)
    assert (work / "nbr.hex").is_file()
    assert rv.rtl_params(prog, ma, json.loads((work / "manifest.json").read_text()), S, 0)["HAS_NBR"] == 1
    ref = rv.reference(case)
    assert rv.first_mismatch(ref, got) is None, str(rv.first_mismatch(ref, got))
    assert got.events.sum() > 0


# ------------------------------------------------------------------ verify-rtl and its failure report

@pytest.fixture(scope="module")
def small_run():
    case = rv.case_from_scene(None, steps=4)
    return case, rv.reference(case), rv.simulate(case, "iverilog")


def test_first_mismatch_names_the_earliest(small_run):
    case, ref, got = small_run
    assert rv.first_mismatch(ref, got) is None
    bad = dataclasses.replace(ref, u=ref.u.copy(), w=ref.w.copy(), cycles=ref.cycles.copy())
    bad.u[3, 1, 20] += 1                              # later step
    bad.w[2, 2, 30] -= 1                              # earlier step: this one is reported
    m = rv.first_mismatch(bad, got)
    assert (m.step, m.what, m.cell, m.layer) == (2, "w", 30, 2)
    assert m.expected == got.w[2, 2, 30] - 1 and m.got == got.w[2, 2, 30]
    cyc = dataclasses.replace(ref, cycles=ref.cycles + np.array([0, 1, 0, 0]))
    m = rv.first_mismatch(cyc, got)
    assert (m.step, m.what, m.cell) == (1, "cycles", None)
    assert "step 1: cycles expected" in str(m)


def test_verify_rtl_cli_agrees_and_reports_a_corrupted_expectation(monkeypatch, capsys):
    from cnn_array import cli
    from cnn_array.commands import verify_rtl
    assert cli.main(["verify-rtl", "--steps", "3"]) == 0
    assert "agree:" in capsys.readouterr().out

    def corrupted(case):
        ref = rv.reference(case)
        ref.u[1, 2, 33] += 5
        return ref
    monkeypatch.setattr(verify_rtl, "reference", corrupted)
    assert cli.main(["verify-rtl", "--steps", "3"]) == 1
    err = capsys.readouterr().err
    assert "MISMATCH at step 1, cell 33, layer 2: u expected" in err


def test_missing_simulator_and_unsupported_programs(monkeypatch, small_run, tmp_path):
    case = small_run[0]
    monkeypatch.setattr(rv.shutil, "which", lambda tool: None)
    with pytest.raises(ValueError, match="simulator 'verilator' not found"):
        rv.build("verilator", tmp_path)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="grid programs only"):
        rv.check_supported(dataclasses.replace(case.program, grid=None), case.ma)
    # the parameters in memory and the run files refuse it with the same line, before writing anything
    bad = dataclasses.replace(case, program=dataclasses.replace(case.program, grid=None))
    for make in (rv.case_params, lambda c: rv.prepare(c, tmp_path / "never")):
        with pytest.raises(ValueError, match="grid programs only"):
            make(bad)
    assert not (tmp_path / "never").exists()
    with pytest.raises(ValueError, match="exceeds the 6 grid columns"):
        rv.check_supported(case.program, dataclasses.replace(case.ma, pes=7))
    with pytest.raises(ValueError, match="not a ratio of small integers"):
        rv.check_supported(case.program, dataclasses.replace(case.ma, bus_words_per_cycle=0.3183098861837907))
    # 21 / 0.7 = 30.000000000000004 in floating point: the closed form would say 31 cycles, exact is 30
    with pytest.raises(ValueError, match=r"ceil\(21 / 0.7\) = 31 in floating point, the exact 7/10 gives 30"):
        rv.check_supported(case.program, dataclasses.replace(case.ma, bus_words_per_cycle=0.7), host_words=21)


# ------------------------------------------------------------------ lint

def test_design_lints_clean_with_verilator_wall(tmp_path):
    rv.lint()                                          # default parameters
    for case in (rv.case_from_scene(plane_scene(tmp_path, 4, 5, 2), steps=2, ma=micro(pes=2, multipliers_per_pe=3)),
                 rv.case_from_scene(edge_scene(tmp_path, 8, 8), steps=2, ma=micro(pes=1, multipliers_per_pe=1))):
        params = rv.prepare(case, tmp_path / "lint")
        rv.lint(params)
    rv.lint(testbench_dir=tmp_path / "lint")          # the testbench, with its documented waivers
