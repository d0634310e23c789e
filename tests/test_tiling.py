"""Memory capacity and tiling (cnn_array.memory, cnn_array.tiling, cnn_array.analog.tiling; docs/tiling.md).

Oracles: the untiled run of the same program (the fixed-point stencil and CSR back ends, which the
conformance suite holds against each other) for every word, remainder and event of a tiled digital
run, tolerance none; the closed form of docs/microarch.md plus the test's own count of the host
transfers (window and owned cells x words per cell) for every tiled cycle record; footprints counted
here from the grid, the stripes and the non-zero coefficients; EDGE's closed form
y = sign(8 u - sum of the 8 neighbours - 1) (zero-flux boundary) for the analog output and, applied
window by window, for where a halo of 0 must change it.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import Delaunay

from cnn_array import levels, library
from cnn_array.analog import AnalogArray
from cnn_array.analog.tiling import TiledArray, axis_windows, influence_halo
from cnn_array.api import run_template
from cnn_array.chips import Chip, load_chip
from cnn_array.cli import main
from cnn_array.cycle import FIELDS
from cnn_array.haptic_bridge import EllipsoidFamily, chip_timing
from cnn_array.images import write_image
from cnn_array.levels import Record
from cnn_array.loads import Loads
from cnn_array.memory import ChipMemory, footprint
from cnn_array.microarch import bus_cycles, step_cycles, stripes
from cnn_array.models.fixed import FixedModel
from cnn_array.models.stencil import StencilModel
from cnn_array.patterns import make
from cnn_array.problem import program_problem, scene_problem
from cnn_array.scene import load_scene
from cnn_array.stability import omega_max, stable_step
from cnn_array.tiling import TiledCycleModel, TiledModel, plan
from templates.nets import Net, ellipsoid, plane, shoe
from templates.program import program
from templates.template import assemble
from tests.randprog import MAT, random_first_order, random_formats, random_loads, random_net_program, random_state

FALCON = load_chip("falcon-fpga")
CASTLE = load_chip("castle-asic")
TOTAL, HOST, HWORDS = (FIELDS.index(f) for f in ("total", "host_io", "host_words"))


# ---------------------------------------------------------------------------------------------- helpers

def _taps(prog) -> int:
    """Multiplies of one cell update summed over layers, counted here: tap slots non-zero for some
    cell, plus the self and input coefficients where non-zero."""
    L = prog.n_layers
    nz = sum(int(np.any(prog.coef[p, q, :, s] != 0)) for p in range(L) for q in range(L) for s in range(9))
    return nz + sum(int(np.any(prog.self_coef[p] != 0)) for p in range(L)) + \
        (L * int(np.any(prog.input_coef != 0)) if prog.kind == "second_order" else 0)


def _ellipsoid_program(side: int, chip: Chip, rings: int, operator: str = "navier"):
    t = assemble(ellipsoid(side, side), MAT, operator, fixed=np.arange(rings * side))
    return program(t, chip.formats, 0.9 * stable_step(omega_max(t), MAT.damping, "symplectic_euler"),
                   "symplectic_euler", u_max=1e-3, f_max=0.2)


def _chip(prog, ma, memory, name="tiny") -> Chip:
    return Chip(name=name, kind="digital", description="tiling test", formats=prog.formats,
                source="tests/test_tiling.py", microarch=ma, memory=memory)


def _small_memory(prog, ma):
    """Memories below the program's footprint (state, and template if a split still fits it, at a
    fraction of it) and the plan: the program must run in at least two tiles. (A split wrapped axis
    can make a space-invariant program stream its taps: then the template memory is kept.)"""
    need = footprint(prog, ma)
    for f in (0.5, 0.65, 0.8, 0.9):
        for g in (f, 1.0):
            mem = ChipMemory(max(1, int(need.state * f)), max(1, int(need.template * g)), need.line_buffer)
            try:
                p = plan(prog, ma, mem)
            except ValueError:
                continue
            assert p is not None and len(p.tiles) >= 2
            return mem, p
    raise AssertionError("no memory below the footprint fits a split")


def _same_state(a, b) -> None:
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.w, b.w)
    np.testing.assert_array_equal(a.e, b.e)
    np.testing.assert_array_equal(a.events_per_cell, b.events_per_cell)


def _run_engines(prog, p, x0, w0, lc, lw, chunks, every, cells, backend=StencilModel):
    """The untiled back end and the tiled model (and the tiled cycle model) from the same words,
    in the same uneven chunks; returns (untiled state, traces), (tiled state, traces), (cycle state, records)."""
    ref, til, cyc = backend(prog), TiledModel(p, backend), TiledCycleModel(p)
    sr, st, sc = ref.initial(x0, w0), til.initial(x0, w0), cyc.initial(x0, w0)
    out = {"ref": [], "til": [], "cyc": []}
    recs, k = [], 0
    for n in chunks:
        out["ref"].append(ref.advance(sr, n, lc, lw[k:k + n], every, cells))
        out["til"].append(til.advance(st, n, lc, lw[k:k + n], every, cells))
        tr = cyc.advance(sc, n, lc, lw[k:k + n], trace_every=every, trace_cells=cells)
        out["cyc"].append((tr.trace_u, tr.trace_w))
        recs.append(tr.rec)
        k += n
    return (sr, out["ref"]), (st, out["til"]), (sc, out["cyc"]), np.concatenate(recs)


def _closed_form_records(p, lc, lw, chunks) -> np.ndarray:
    """Per step: the tiles' closed-form step cycles, each tile's load on its round's first step and
    write-back on its last, and the force words a tile's host writes (a tile's input memory starts
    every round empty; then the host writes when the words change)."""
    ma, L = p.ma, p.prog.n_layers
    steps = sum(chunks)
    total = np.zeros(steps, np.int64)
    words = np.zeros(steps, np.int64)
    k0 = 0
    for n in chunks:
        for a, b in p.rounds(k0, n):
            for t in p.tiles:
                inside = np.isin(lc, t.cells)
                for s in range(a, b):
                    mine = lw[s][inside]
                    before = np.zeros_like(mine) if s == a else lw[s - 1][inside]
                    f = 0 if np.array_equal(mine, before) else mine.size
                    total[s] += t.step.total + bus_cycles(ma, f)
                    words[s] += f
                per_cell = (2 * L if p.prog.kind == "second_order" else L) + (2 * L if p.prog.datapath.ef else 0)
                w_in = t.cells.size * per_cell + (0 if p.resident else t.template_words)
                w_out = t.own.size * per_cell
                assert (w_in, w_out) == (t.words_in, t.words_out)
                total[a] += bus_cycles(ma, w_in)
                total[b - 1] += bus_cycles(ma, w_out)
                words[a] += w_in
                words[b - 1] += w_out
        k0 += n
    return total, words


# ------------------------------------------------------------------------------------ memory section

FALCON_TEXT = Path(FALCON.source).read_text()


@pytest.mark.parametrize("change, message", [
    (("state_words_per_pe: 10240", "state_words: 10240"), r"memory\.state_words: unknown field; valid fields here: "),
    (("state_words_per_pe: 10240", "state_words_per_pe: 0"), r"memory\.state_words_per_pe: expected a number in \[1, "),
    (("template_words_per_pe: 40960", "template_words_per_pe: 1.5e3x"), r"memory\.template_words_per_pe: expected"),
    (("  line_buffer_words_per_pe: 1024 ", "  line_buffer_words_per_pe: 10.5 "),
     r"memory\.line_buffer_words_per_pe: expected an integer, got 10\.5"),
])
def test_bad_memory_sections_give_one_line_errors(tmp_path, change, message) -> None:
    old, new = change
    assert old in FALCON_TEXT
    path = tmp_path / "chip.yaml"
    path.write_text(FALCON_TEXT.replace(old, new))
    with pytest.raises(ValueError, match=message) as info:
        load_chip(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(str(path))


def test_memory_needs_the_pes_it_belongs_to(tmp_path) -> None:
    path = tmp_path / "bare.yaml"
    path.write_text(Path(load_chip("ideal-s28").source).read_text() + "memory: {state_words_per_pe: 8, "
                    "template_words_per_pe: 8, line_buffer_words_per_pe: 8}\n")
    with pytest.raises(ValueError, match=r"bare\.yaml: memory: the memories belong to the PEs of a microarch section"):
        load_chip(path)
    path.write_text(FALCON_TEXT[:FALCON_TEXT.index("memory:")] + "memory: 5\n")
    with pytest.raises(ValueError, match=r"bare\.yaml: memory: expected a mapping, got 5$"):
        load_chip(path)


@pytest.mark.parametrize("chip", [FALCON, CASTLE], ids=lambda c: c.name)
def test_shipped_scenes_fit_the_shipped_chips_and_footprints_count_what_the_memories_hold(chip) -> None:
    ma = chip.microarch
    for name in ("fig3-ellipsoid", "fig4-shoe", "plane-patch", "image-edge", "image-hole"):
        prog = scene_problem(load_scene(name), chip).program
        rows, cols = prog.grid
        L, second = prog.n_layers, prog.kind == "second_order"
        widths = [c1 - c0 for c0, c1 in stripes(cols, ma.pes) if c1 > c0]
        live = (~prog.fixed).reshape(rows, cols)
        need = footprint(prog, ma)
        assert need.state == 2 * (2 if second else 1) * L * rows * (max(widths) + 2)      # two banks, ghosts
        assert need.line_buffer == 3 * L * (max(widths) + 2)
        if second:                      # space-variant: every live cell's taps stream from template memory
            assert need.template == max(int(live[:, c0:c1].sum()) for c0, c1 in stripes(cols, ma.pes)) * _taps(prog)
        else:                           # at least the per-cell input and bias term g
            assert need.template >= L * rows * max(widths)
        assert chip.memory.fits(need), (name, need)
        assert plan(prog, ma, chip.memory) is None


def test_a_64_x_64_net_exceeds_falcon_fpga_and_fig3_does_not() -> None:
    fig3 = footprint(scene_problem(load_scene("fig3-ellipsoid")).program, FALCON.microarch)
    assert (fig3.state, fig3.template, fig3.line_buffer) == (2 * 2 * 3 * 20 * 7, 90 * 69, 3 * 3 * 7)
    big = _ellipsoid_program(64, FALCON, 6)
    need = footprint(big, FALCON.microarch)
    assert need.state == 2 * 2 * 3 * 64 * (16 + 2) > FALCON.memory.state_words_per_pe
    assert need.template == 58 * 16 * _taps(big) > FALCON.memory.template_words_per_pe
    assert [c.split()[0] for c in FALCON.memory.overflow(need)] == ["state", "template"]


# -------------------------------------------------------------------------- digital: bit-exact tiles

def test_a_net_larger_than_falcon_fpga_runs_in_tiles_with_the_untiled_words_on_both_levels() -> None:
    prog = _ellipsoid_program(64, FALCON, 6)
    loads = Loads(np.array([4000, 2100]), np.array([[0.0, 0.0, -0.05], [0.02, 0.0, 0.0]]),
                  ({"kind": "ramp", "t_ramp": 23 * prog.h}, {"kind": "sine", "freq": 1 / (17 * prog.h)}))
    prob = program_problem(prog, FALCON, loads, "big")
    rng = np.random.default_rng(64)
    x0, w0 = random_state(rng, prog)
    rec = Record(every=3, cells=np.array([4000, 100, 4095, 2100]))
    runs = {}
    for name, opts in (("fixed-off", {"tiling": "off"}), ("fixed", {}), ("cycle", {})):
        lv = levels.get(name.split("-")[0], **opts)
        st = lv.initial(prob, x0, w0)
        traces = [lv.advance(st, n, loads, rec) for n in (13, 30, 17)]
        runs[name] = (lv, st, traces)
    ref = runs["fixed-off"][1]
    assert not isinstance(ref.engine, TiledModel)
    for name in ("fixed", "cycle"):
        lv, st, traces = runs[name]
        for a, b in ((st.x, ref.x), (st.w, ref.w), (st.e, ref.e), (st.events_per_cell, ref.events_per_cell)):
            np.testing.assert_array_equal(a, b)
        for t, r in zip(traces, runs["fixed-off"][2]):
            np.testing.assert_array_equal(t.x, r.x)
            np.testing.assert_array_equal(t.w, r.w)
            assert t.events.sum() == r.events.sum()
        rep = lv.report(st)["tiling"]
        assert rep["tiles"] >= 2 and rep["halo"] == rep["steps_per_round"] >= 1
        assert rep["cycles_per_step"] > rep["untiled_cycles_per_step"] == step_cycles(prog, FALCON.microarch).total
    p = runs["cycle"][1].engine.plan
    cyc = runs["cycle"][0].trace(runs["cycle"][1])
    lw = prog.force_words(loads.sample(0, 60, prog.h))
    total, words = _closed_form_records(p, loads.cells, lw, (13, 30, 17))
    np.testing.assert_array_equal(cyc["total"], total)
    np.testing.assert_array_equal(cyc["host_words"], words)


NETS = {   # (net, rows fixed, operator, chip): generated nets, none of them tuned to the planner
    "ellipsoid-navier": (lambda: ellipsoid(12, 14), 2, "navier"),
    "plane-elastic": (lambda: plane(11, 13, (0.05, 0.04), jitter=0.15, seed=7, dim=3), 1, "elastic"),
    "shoe-navier": (lambda: shoe(14, 12), 2, "navier"),
}


@pytest.mark.parametrize("integ, shaping", [("symplectic_euler", "none"), ("forward_euler", "none"),
                                            ("symplectic_euler", "error_feedback")])
@pytest.mark.parametrize("net", sorted(NETS))
def test_second_order_tiles_give_the_untiled_words_events_traces_and_closed_form_cycles(net, integ, shaping) -> None:
    make, rings, op = NETS[net]
    n = make()
    mat = dataclasses.replace(MAT, damping=2000.0) if integ == "forward_euler" else MAT
    t = assemble(n, mat, op, fixed=np.arange(rings * n.grid[1]))
    fm = dataclasses.replace(FALCON.formats, noise_shaping=shaping)
    prog = program(t, fm, 0.7 * stable_step(omega_max(t), mat.damping, integ), integ, u_max=1e-3, f_max=0.2)
    ma = dataclasses.replace(FALCON.microarch, pes=3, multipliers_per_pe=4)
    mem, p = _small_memory(prog, ma)
    rng = np.random.default_rng(len(net) + len(integ))
    x0, w0 = random_state(rng, prog)
    lc, lw = random_loads(rng, prog, 40)
    lc = np.concatenate([lc, [prog.n_cells - 1]])
    lw = np.concatenate([lw, rng.integers(-9000, 9000, (40, 1, 3))], axis=1)
    cells = np.array([0, prog.n_cells // 2, prog.n_cells - 1])
    (sr, tr_ref), (st, tr_til), (sc, tr_cyc), rec = _run_engines(prog, p, x0, w0, lc, lw, (9, 31), 2, cells)
    _same_state(st, sr)
    _same_state(sc, sr)
    for a, b, c in zip(tr_ref, tr_til, tr_cyc):
        for i in (0, 1):
            np.testing.assert_array_equal(a[i], b[i])
            np.testing.assert_array_equal(a[i], c[i])
    total, words = _closed_form_records(p, lc, lw, (9, 31))
    np.testing.assert_array_equal(rec[:, TOTAL], total)
    np.testing.assert_array_equal(rec[:, HWORDS], words)


def test_random_arithmetic_and_both_back_ends() -> None:
    rng = np.random.default_rng(1507)
    fm = random_formats(rng, ("half_up", "saturate", "saturate"))
    prog = random_net_program(rng, 10, 9, fm, "symplectic_euler")
    ma = dataclasses.replace(FALCON.microarch, pes=2, multipliers_per_pe=5, template_words_per_cycle=3)
    _, p = _small_memory(prog, ma)
    x0, w0 = random_state(rng, prog)
    lc, lw = random_loads(rng, prog, 25)
    for backend in (StencilModel, FixedModel):
        (sr, tr_ref), (st, tr_til), (sc, _), _ = _run_engines(prog, p, x0, w0, lc, lw, (25,), 5, np.arange(7),
                                                             backend)
        _same_state(st, sr)
        _same_state(sc, sr)
        np.testing.assert_array_equal(tr_ref[0][0], tr_til[0][0])


@pytest.mark.parametrize("boundary", ["fixed", "zeroflux", "periodic"])
@pytest.mark.parametrize("seed", [4003, 4004])
def test_first_order_tiles_give_the_untiled_words(seed, boundary) -> None:
    rng = np.random.default_rng(seed)
    rng.integers(3, 9, size=2)          # the conformance suite's draws: its arithmetic (and compiled kernels)
    prog, x0 = random_first_order(rng, 17, 15, boundary=boundary)
    ma = dataclasses.replace(FALCON.microarch, pes=2, multipliers_per_pe=3)
    _, p = _small_memory(prog, ma)
    steps = 23
    ref, til = StencilModel(prog), TiledModel(p, StencilModel)
    sr, st = ref.initial(x0), til.initial(x0)
    ref.advance(sr, steps)
    til.advance(st, steps)
    np.testing.assert_array_equal(st.x, sr.x)
    np.testing.assert_array_equal(st.events_per_cell, sr.events_per_cell)
    sc = TiledCycleModel(p).initial(x0)
    rec = TiledCycleModel(p).advance(sc, steps).rec
    np.testing.assert_array_equal(sc.x, sr.x)
    total, _ = _closed_form_records(p, np.zeros(0, np.int64), np.zeros((steps, 0, 1), np.int64), (steps,))
    np.testing.assert_array_equal(rec[:, TOTAL], total)


def test_the_halo_is_exactly_enough() -> None:
    """A round one step longer than the halo changes owned cells: exactness is not vacuous. (With a
    halo of 1: the error of the outer ring shrinks by a folded tap per cell it travels, so past a
    few cells it rounds away.)"""
    rng = np.random.default_rng(9)
    prog = random_net_program(rng, 12, 12, FALCON.formats, "symplectic_euler")
    ma = dataclasses.replace(FALCON.microarch, pes=2)
    mem, _ = _small_memory(prog, ma)
    p = plan(prog, ma, mem, halo=1)
    x0, w0 = rng.integers(-300, 301, (2, prog.n_layers, prog.n_cells))     # small: no word saturates
    ref = StencilModel(prog)
    sr = ref.initial(x0, w0)
    steps = p.steps_per_round + 1
    ref.advance(sr, steps)
    long = TiledModel(dataclasses.replace(p, steps_per_round=steps), StencilModel)
    sl = long.initial(x0, w0)
    long.advance(sl, steps)
    assert not np.array_equal(sl.x, sr.x)
    good = TiledModel(p, StencilModel)
    sg = good.initial(x0, w0)
    good.advance(sg, steps)
    np.testing.assert_array_equal(sg.x, sr.x)


def test_a_run_that_fits_is_untouched(tmp_path) -> None:
    lv = levels.get("fixed")
    st = lv.initial(scene_problem(load_scene("fig3-ellipsoid")))
    assert isinstance(st.engine, StencilModel) and lv.report(st) == {}
    cyc = levels.get("cycle")
    assert "tiling" not in cyc.report(cyc.initial(scene_problem(load_scene("image-edge"))))
    out = tmp_path / "o"
    assert main(["run", "image-edge", "--out", str(out)]) == 0
    assert "tiling" not in json.loads((out / "summary.json").read_text())
    assert "Tiling" not in (out / "report.md").read_text()


def test_what_cannot_be_tiled_is_refused_in_one_line() -> None:
    rng = np.random.default_rng(5)
    g = np.stack(np.meshgrid(np.linspace(0, 0.05, 6), np.linspace(0, 0.04, 5)), -1).reshape(-1, 2)
    V = g + rng.uniform(-0.002, 0.002, g.shape) * (np.abs(g - g.mean(0)) < 0.02)
    F = Delaunay(V).simplices
    a, b = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    F = np.where((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0)[:, None], F, F[:, [0, 2, 1]])
    mesh = program(assemble(Net(V, F, None, False, "delaunay", {"generator": "test"}), MAT, "navier",
                            fixed=np.flatnonzero(V[:, 0] < 1e-9)), FALCON.formats, 2e-4, "symplectic_euler",
                   u_max=1e-3, f_max=0.2)
    tiny = ChipMemory(16, 16, 16)
    why = levels.get("fixed").supports(program_problem(mesh, _chip(mesh, FALCON.microarch, tiny)))
    assert why and "\n" not in why and "general mesh" in why and "memory.state_words_per_pe" in why
    assert levels.get("fixed", tiling="off").supports(program_problem(mesh, _chip(mesh, FALCON.microarch, tiny))) is None
    dith = random_net_program(np.random.default_rng(3), 8, 8,
                              dataclasses.replace(FALCON.formats, noise_shaping="dither", dither_seed=7),
                              "symplectic_euler")
    mem, _ = _small_memory(random_net_program(np.random.default_rng(3), 8, 8, FALCON.formats, "symplectic_euler"),
                           FALCON.microarch)
    why = levels.get("fixed").supports(program_problem(dith, _chip(dith, FALCON.microarch, mem)))
    assert why and "\n" not in why and "dither" in why and "error_feedback" in why
    big = program_problem(_ellipsoid_program(64, FALCON, 6), FALCON)
    for opts in ({"path": "interpreted"}, {"vcd": "w.vcd"}):
        why = levels.get("cycle", **opts).supports(big)
        assert why and "\n" not in why and "runs in tiles" in why and "compiled path" in why
    why = levels.get("fixed", halo=0).supports(big)
    assert why and "halo 0" in why
    assert levels.get("fixed", halo=3).initial(big).engine.plan.halo == 3


def test_the_latency_model_counts_the_rounds_of_a_tiled_tick() -> None:
    prog = _ellipsoid_program(64, FALCON, 6)
    ma, mem = FALCON.microarch, FALCON.memory
    p = plan(prog, ma, mem)
    steps = 2 * p.steps_per_round + 3
    t = chip_timing(prog, ma, steps, 1, "state", "falcon-fpga", mem)
    untiled = chip_timing(prog, ma, steps, 1, "state", "falcon-fpga")
    rounds = [p.steps_per_round, p.steps_per_round, 3]
    assert t.compute_s * ma.clock_hz == pytest.approx(sum(p.round_cycles(k) for k in rounds), rel=1e-12)
    assert t.host_to_chip_s * ma.clock_hz == pytest.approx(3 * bus_cycles(ma, 3), rel=1e-12)
    assert t.read_back_s == 0.0 and t.compute_s > untiled.compute_s
    fam = EllipsoidFamily()
    assert fam.point(20, "falcon-fpga", "scene").tiles == 1 and fam.point(64, "falcon-fpga", "scene").tiles >= 2


def test_digital_cli_reports_tiling_and_keeps_the_words(tmp_path) -> None:
    png = tmp_path / "in.png"
    write_image(png, make("shapes", 256, 256))      # a random image drives EDGE's 18-bit state into a saturation storm
    for out, extra in (("t", []), ("u", ["--no-tiling"])):
        assert main(["run", "--template", "EDGE", "--input", str(png), "--out", str(tmp_path / out), *extra]) == 0
    s = json.loads((tmp_path / "t" / "summary.json").read_text())
    t = s["tiling"]
    assert t["tiles"] >= 2 and t["exceeds"][0].startswith("state memory 33792 words per PE > 10240")
    assert t["transfer_words_per_step"] > 0 and t["extra_cycles_per_step"] == t["cycles_per_step"] - \
        t["untiled_cycles_per_step"] > 0
    assert "tiling" not in json.loads((tmp_path / "u" / "summary.json").read_text())
    assert "## Tiling" in (tmp_path / "t" / "report.md").read_text()
    import h5py
    with h5py.File(tmp_path / "t" / "result.h5") as a, h5py.File(tmp_path / "u" / "result.h5") as b:
        np.testing.assert_array_equal(a["y"][()], b["y"][()])


# ------------------------------------------------------------------------------------------- analog

def _edge(u: np.ndarray) -> np.ndarray:
    """EDGE's closed form on a binary image, zero-flux boundary: sign(8 u - 8 neighbours - 1)."""
    p = np.pad(u, 1, mode="edge")
    nb = sum(p[1 + i:1 + i + u.shape[0], 1 + j:1 + j + u.shape[1]] for i in (-1, 0, 1) for j in (-1, 0, 1)) - u
    return np.sign(8 * u - nb - 1)


@pytest.mark.parametrize("n, a, halo", [(256, 128, 1), (256, 128, 0), (240, 128, 8), (129, 128, 3), (1000, 128, 20),
                                        (100, 128, 5), (300, 64, 31)])
def test_analog_windows_partition_the_image_and_keep_the_halo(n, a, halo) -> None:
    w = axis_windows(n, a, halo)
    assert w[0][2] == 0 and w[-1][3] == n and all(x[3] == y[2] for x, y in zip(w, w[1:]))
    for s, e, o0, o1 in w:
        assert 0 <= s <= o0 < o1 <= e <= n and e - s <= a
        assert (o0 == 0 or o0 - s >= halo) and (o1 == n or e - o1 >= halo)
    assert len(w) == (1 if n <= a else -(-(n - 2 * halo) // (a - 2 * halo)))


def test_a_256_x_256_edge_on_the_128_x_128_analog_array_is_tiled_and_right_on_every_pixel() -> None:
    u = np.where(np.random.default_rng(3).random((256, 256)) < 0.4, 1.0, -1.0)
    y = run_template("EDGE", u, model="analog", chip="ace16k")
    np.testing.assert_array_equal(y, _edge(u))


def test_analog_border_effect_is_measured_and_zero_for_an_uncoupled_template_with_a_halo() -> None:
    u = np.where(np.random.default_rng(4).random((256, 256)) < 0.4, 1.0, -1.0)
    card = library.load("EDGE")
    assert influence_halo(card) == 1 and influence_halo(library.load("HOLE")) > 1
    die = AnalogArray("ace16k", seed=5)
    for halo in (1, 0):
        ta = TiledArray(die, halo)
        op = ta.prepare(card, u)
        ta.settle(op, card.t_end)
        rep = ta.report(op)
        assert rep["tiles"] == (9 if halo else 4) and rep["bytes_in"] == rep["bytes_out"] == 128 * 128 * rep["tiles"]
        assert rep["latency_s"] == pytest.approx(sum(rep["timing_s"].values()), rel=1e-12)
        if halo:
            assert rep["border_diff_pixels"] == 0 and rep["halo_min_achieved"] >= 1
            continue
        # halo 0: a pixel next to a seam sees its own value (zero flux) instead of its neighbour; the
        # closed form applied window by window says exactly which outputs change
        cut = np.zeros_like(u)
        for r0, r1 in ((0, 128), (128, 256)):
            for c0, c1 in ((0, 128), (128, 256)):
                cut[r0:r1, c0:c1] = _edge(u[r0:r1, c0:c1])
        assert rep["border_diff_pixels"] == int((cut != _edge(u)).sum()) > 0
        assert rep["border_diff_max_seam_distance"] == 0 and rep["border_diff_max_abs"] == 2.0


def test_coupled_template_border_effect_is_bounded_near_the_seams() -> None:
    """DIFFUS (coupled, t = 5 tau) with the default halo: the stitched output is within 2 LSB of the
    image-sized array's, and only within the halo of a seam (context beyond it does not reach)."""
    card = library.load("DIFFUS")
    n = 2 * 128 - 2 * influence_halo(card)           # two windows, exactly the default halo at the seam
    u = np.clip(np.random.default_rng(6).normal(0, 0.4, (n, n)), -1, 1)
    die = AnalogArray("ace16k", seed=7)
    ta = TiledArray(die)
    op = ta.prepare(card, u)
    ta.settle(op, card.t_end)
    rep = ta.border_effect(op)
    lsb = 2 / 255
    assert rep["border_diff_max_abs"] <= 2 * lsb + 1e-12
    assert rep["border_diff_pixels"] == 0 or rep["border_diff_max_seam_distance"] < influence_halo(card)


def test_analog_cli_tiles_a_256_x_256_edge(tmp_path) -> None:
    png = tmp_path / "in.png"
    u = np.where(np.random.default_rng(8).random((256, 256)) < 0.4, 1.0, -1.0)
    write_image(png, u)
    out = tmp_path / "o"
    assert main(["run", "--template", "EDGE", "--input", str(png), "--chip", "ace16k", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    t = s["tiling"]
    assert s["model"] == "analog" and t["tiles"] == 9 and t["halo"] == 1 and t["border_diff_pixels"] == 0
    assert t["bytes_in"] == t["bytes_out"] == 9 * 128 * 128 and t["latency_s"] > 0
    assert "## Tiling (image larger than the array)" in (out / "report.md").read_text()
    assert main(["run", "--template", "EDGE", "--input", str(png), "--chip", "ace16k", "--out", str(tmp_path / "x"),
                 "--no-tiling"]) == 2
