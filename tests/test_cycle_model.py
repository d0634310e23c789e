"""Cycle model (cnn_array.cycle) against the fixed-point functional model and the closed form.

Oracles: ``FixedModel`` (independent bit-exact implementation: pruned CSR, one sum per cell) for
every state word of every step and the saturation events; ``cnn_array.microarch.step_cycles``
(closed form of docs/microarch.md) for every field of every step's cycle record; the test's own
count of the unpruned schedule; vcdvcd / GTKWave's vcd2fst (when installed) and a small parser
written here from IEEE 1364 section 18 for the waveform. Seeded random programs on random
micro-architectures run in the conformance suite (tests/test_conformance.py).
"""
from __future__ import annotations

import dataclasses
import shutil
import signal
import subprocess

import numpy as np
import pytest

from cnn_array import library
from cnn_array.chips import load_chip
from cnn_array.cycle import FIELDS, CycleModel
from cnn_array.microarch import MicroArch, active_taps, space_variant, step_cycles
from cnn_array.models.firstorder_float import initial_state
from cnn_array.models.fixed import FixedModel
from cnn_array.patterns import make
from cnn_array.problem import build_template, make_program, scene_loads
from cnn_array.runner import run_scene
from cnn_array.scene import load_scene
from cnn_array.stability import omega_max, stable_step
from fixedpoint import quantize
from templates.nets import ellipsoid
from templates.program import program, program_card
from templates.template import assemble
from tests.randprog import MAT, random_deformation, random_loads, random_state

CLOSED = FIELDS[:FIELDS.index("macs") + 1]          # fields StepCycles also has, same names


# ---------------------------------------------------------------------------------------------
# helpers

def _expected_host_words(words: np.ndarray) -> np.ndarray:
    """The host writes all n_loads x L words in a step where one differs from the step before."""
    prev = np.concatenate([np.zeros_like(words[:1]), words[:-1]])
    return np.where((words != prev).reshape(len(words), -1).any(axis=1), words[0].size, 0)


def _fixed_steps(prog, steps, cells, words, x0=None, w0=None):
    """States (steps, L, n) and events per step of the functional model, one step at a time."""
    fm = FixedModel(prog)
    st = fm.initial(x0, w0)
    xs, ws = [], []
    for k in range(steps):
        fm.advance(st, 1, cells, None if words is None else words[k:k + 1])
        xs.append(st.x.copy())
        ws.append(st.w.copy())
    return np.array(xs), np.array(ws), np.array(st.events_per_step)


def _check_against_oracles(prog, ma, steps, cells=None, words=None, x0=None, w0=None):
    """Compiled cycle model == functional model (every word, every step) and == closed form (every field)."""
    cm = CycleModel(prog, ma)
    tr = cm.advance(cm.initial(x0, w0), steps, cells, words, record_states=True)
    fx, fw, fev = _fixed_steps(prog, steps, cells, words, x0, w0)
    assert np.array_equal(tr.x, fx)
    if prog.kind == "second_order":          # first-order programs have no w state
        assert np.array_equal(tr.w, fw)
    assert np.array_equal(tr["events"], fev)
    hw = _expected_host_words(words) if words is not None and words.size else np.zeros(steps, np.int64)
    assert np.array_equal(tr["host_words"], hw)
    for h in np.unique(hw):
        sc = step_cycles(prog, ma, int(h))
        rows = tr.rec[hw == h][:, :len(CLOSED)]
        assert (rows == [getattr(sc, f) for f in CLOSED]).all(), (h, sc, rows[0])
        assert np.allclose(tr.utilisation()[hw == h], sc.utilisation(ma), rtol=1e-12)
    assert np.allclose(tr.latency_s(), tr["total"] / ma.clock_hz)
    return cm, tr


def _scene_program(name):
    sc = load_scene(name)
    if sc.kind == "image":
        card = library.load(sc.template_name)
        fmt = load_chip(sc.chip).formats
        prog = program_card(card, sc.image, fmt, integrator=sc.integrator)
        x0 = quantize(initial_state(card, sc.image, sc.image).ravel(), fmt.state)
        return sc, prog, x0, int(round(card.t_end / card.h))
    return sc, make_program(build_template(sc), sc), None, None


def _forces(sc, steps):
    """The scene's load cells and forces (steps, n_loads, L) N at the start of each step."""
    loads = scene_loads(sc)
    return loads.cells, loads.sample(0, steps, sc.dt)



# ---------------------------------------------------------------------------------------------
# bit-exact states and closed-form cycles

@pytest.mark.parametrize("chip", ["falcon-fpga", "castle-asic"])
@pytest.mark.parametrize("name", ["fig3-ellipsoid", "fig4-shoe", "plane-patch", "image-edge", "image-hole"])
def test_shipped_scenes_match_fixed_model_and_closed_form(name, chip):
    sc, prog, x0, img_steps = _scene_program(name)
    ma = load_chip(chip).microarch                    # castle: 24 PEs, more than the nets' 16-20 columns
    if sc.kind == "image":
        _check_against_oracles(prog, ma, min(img_steps, 300), x0=x0)
        return
    steps = 300                                       # fig3's ramp changes the force words for 100 steps
    cells, forces = _forces(sc, steps)
    words = FixedModel(prog).force_words(forces)
    _check_against_oracles(prog, ma, steps, cells, words)


def test_template_bandwidth_stalls_are_counted():
    """W < K on a space-variant program: every (cell, layer) takes ceil(T/W) cycles, ceil(T/K) of them issuing."""
    sc, prog, _, _ = _scene_program("plane-patch")
    ma = dataclasses.replace(load_chip("falcon-fpga").microarch, template_words_per_cycle=4)
    _, tr = _check_against_oracles(prog, ma, 5)
    T = np.array([16, 16, 9])                         # this program's taps per layer
    assert (active_taps(prog) == T).all()
    cells = (~prog.fixed.reshape(16, 16)[:, :4]).sum()
    assert tr["compute"][0] == cells * (-(-T // 4)).sum()
    assert tr["template_stall"][0] == cells * ((-(-T // 4)) - (-(-T // 9))).sum() > 0


# ---------------------------------------------------------------------------------------------
# the two run paths agree; the waveform

def _tiny_cases():
    """Tiny arrays for the interpreter: (label, program, microarch, cells, words, x0, w0, pruned)."""
    rng = np.random.default_rng(7)
    castle = load_chip("castle-asic")
    out = []
    prog = random_deformation(rng, 4, 5, layers=2)                      # 4 x 5 x 2 plane, W < K
    ma = dataclasses.replace(castle.microarch, pes=2, multipliers_per_pe=4, template_words_per_cycle=3,
                             pipeline_depth=8, bus_latency_cycles=3, bus_words_per_cycle=0.5)
    out.append(("plane-4x5x2", prog, ma, *random_loads(rng, prog, 6), *random_state(rng, prog), True))
    net = ellipsoid(4, 5)                                                # wrapped columns: a ring of 3 PEs
    t = assemble(net, MAT, "navier", fixed=[0, 1])
    prog = program(t, castle.formats, 0.5 * stable_step(omega_max(t), MAT.damping, "symplectic_euler"),
                   u_max=1e-3, f_max=0.2)
    ma = dataclasses.replace(castle.microarch, pes=3, bus_latency_cycles=2)
    out.append(("ellipsoid-4x5x3", prog, ma, np.array([12]), np.repeat(rng.integers(-99, 99, (3, 1, 3)), 2, axis=0),
                None, None, True))
    img = make("random", 4, 5, 3)
    card = library.load("HOLE")                                          # fixed boundary, first order
    fmt = load_chip("falcon-fpga").formats
    prog = program_card(card, img, fmt)
    ma = dataclasses.replace(castle.microarch, pes=2, multipliers_per_pe=4, template_words_per_cycle=2,
                             pipeline_depth=7)
    x0 = quantize(initial_state(card, img, img).ravel(), fmt.state)
    out.append(("hole-4x5", prog, ma, None, None, x0, None, True))
    prog = random_deformation(np.random.default_rng(11), 4, 3, layers=2)   # 4 PEs on 3 columns, K = 1
    ma = MicroArch(1e8, 4, 1, 1, 7, 0, 1, 0, 1.0)
    out.append(("empty-stripe", prog, ma, None, None, *random_state(rng, prog), True))
    prog = random_deformation(np.random.default_rng(12), 3, 4, layers=2)   # one PE, B = 0: COMPUTE back to back
    ma = MicroArch(1e8, 1, 9, 9, 9, 0, 1, 0, 1.0)
    out.append(("unpruned-1pe", prog, ma, None, None, *random_state(rng, prog), False))
    card = library.load("LAPLACE")                                       # zero-flux: coefficient registers
    prog = program_card(card, img, fmt)
    ma = MicroArch(1e8, 2, 4, 1, 7, 1, 1, 0, 1.0)                       # W = 1 does not matter in registers
    x0 = quantize(initial_state(card, img, img).ravel(), fmt.state)
    out.append(("laplace-registers", prog, ma, None, None, x0, None, True))
    base = out[0][1]                                                     # second order, uniform taps, b_i per cell
    coef = np.broadcast_to(base.coef[:, :, 7:8], base.coef.shape).copy()
    selfc = np.broadcast_to(base.self_coef[:, 7:8], base.self_coef.shape).copy()
    prog = dataclasses.replace(base, coef=coef, self_coef=selfc)
    out.append(("input-registers", prog, out[0][2], *out[0][3:7], True))
    return out


@pytest.mark.parametrize("case", _tiny_cases(), ids=lambda c: c[0])
def test_interpreter_equals_compiled_path(case):
    label, prog, ma, cells, words, x0, w0, pruned = case
    steps = 6
    assert space_variant(prog) == ("registers" not in label)            # the case covers what it says
    cm = CycleModel(prog, ma, pruned=pruned)
    a = cm.advance(cm.initial(x0, w0), steps, cells, words, record_states=True)
    st = cm.initial(x0, w0)
    b = cm.interpret(st, steps, cells, words)
    assert np.array_equal(a.rec, b.rec)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)
    fx, fw, fev = _fixed_steps(prog, steps, cells, words, x0, w0)     # and both equal the functional model
    assert np.array_equal(b.x, fx) and np.array_equal(b["events"], fev)
    if prog.kind == "second_order":
        assert np.array_equal(b.w, fw)
    fm = FixedModel(prog)
    ref = fm.initial(x0, w0)
    fm.advance(ref, steps, cells, words)
    assert np.array_equal(st.events_per_cell, ref.events_per_cell)


def _parse_vcd(text: str) -> tuple[dict, dict, list]:
    """Minimal IEEE 1364-2005 section 18 reader: checks the syntax, returns (vars, changes, times)."""
    tokens = text.split()
    pos, depth, ids, names, scope = 0, 0, {}, {}, []
    seen = set()
    while True:
        tok = tokens[pos]
        assert tok.startswith("$"), tok
        end = tokens.index("$end", pos)
        body = tokens[pos + 1:end]
        seen.add(tok)
        if tok == "$timescale":
            assert "".join(body) in {f"{m}{u}" for m in ("1", "10", "100") for u in ("s", "ms", "us", "ns", "ps", "fs")}
        elif tok == "$scope":
            assert body[0] in ("module", "task", "function", "begin", "fork") and len(body) == 2
            scope.append(body[1])
            depth += 1
        elif tok == "$upscope":
            depth -= 1
            scope.pop()
            assert depth >= 0
        elif tok == "$var":
            kind, width, ident, ref = body[0], int(body[1]), body[2], body[3]
            assert kind in ("reg", "wire") and width > 0 and ident not in ids
            assert all(33 <= ord(ch) <= 126 for ch in ident)
            ids[ident] = width
            names[".".join(scope + [ref])] = ident
        elif tok == "$enddefinitions":
            pos = end + 1
            break
        pos = end + 1
    assert depth == 0 and {"$timescale", "$scope", "$var", "$enddefinitions"} <= seen
    changes = {i: [] for i in ids}
    times, t, vec_pending = [], None, ""
    for tok in tokens[pos:]:
        if vec_pending:                                  # the identifier after a vector value
            assert len(vec_pending) <= ids[tok]
            changes[tok].append((t, int(vec_pending, 2)))
            vec_pending = ""
        elif tok in ("$dumpvars", "$end"):
            continue
        elif tok.startswith("#"):
            nt = int(tok[1:])
            assert t is None or nt > t, "time stamps must increase"
            t = nt
            times.append(t)
        elif tok[0] in "01xz":
            assert ids[tok[1:]] == 1
            changes[tok[1:]].append((t, int(tok[0])))
        else:
            assert tok[0] == "b" and set(tok[1:]) <= {"0", "1"} and len(tok) > 1, tok
            vec_pending = tok[1:]
    assert not vec_pending
    return names, changes, times


def _signed(v: int, width: int) -> int:
    return v - (1 << width) if v >> (width - 1) else v


def _value_at(changes, t):
    v = 0
    for tt, x in changes:
        if tt > t:
            break
        v = x
    return v


def test_vcd_is_well_formed_and_shows_the_run(tmp_path):
    _, prog, ma, cells, words, x0, w0, _ = _tiny_cases()[0]
    steps = 3
    cm = CycleModel(prog, ma)
    st = cm.initial(x0, w0)
    path = tmp_path / "run.vcd"
    tr = cm.interpret(st, steps, cells, words[:steps], vcd=str(path))
    names, changes, times = _parse_vcd(path.read_text())
    period = round(1e12 / ma.clock_hz)
    rises = [t for t, v in changes[names["chip.clk"]] if v == 1]
    assert len(rises) == tr["total"].sum() and rises == [k * period for k in range(len(rises))]
    assert _value_at(changes[names["chip.ctl.ctl_step"]], times[-1]) == steps
    # every write-back the waveform shows: (cell, layer) updates per step, and the last step's words
    L = prog.n_layers
    live = int((~prog.fixed).sum())
    n_wb, final = 0, {}
    last_start = int(tr["total"][:-1].sum()) * period
    for k in range(ma.pes):
        pe = f"chip.pe{k}"
        for t, v in changes[names[f"{pe}.wb_valid"]]:
            if v != 1:
                continue
            n_wb += 1
            if t >= last_start:
                cell = _value_at(changes[names[f"{pe}.wb_addr"]], t)
                layer = _value_at(changes[names[f"{pe}.wb_layer"]], t)
                final[(layer, cell)] = _signed(_value_at(changes[names[f"{pe}.wb_u"]], t), 64)
    assert n_wb == steps * L * live
    assert all(st.x[p, i] == v for (p, i), v in final.items()) and len(final) == L * live
    # an independent reader. Importing it sets SIGPIPE to its default action for the whole process
    # (vcdvcd's own "handle broken pipes" line): any later write to a closed pipe in this test run
    # (a sweep's dead worker, tests/test_studies.py) would then kill pytest. Python's disposition
    # (ignore, raise BrokenPipeError) is put back.
    pipe = signal.getsignal(signal.SIGPIPE)
    vcdvcd = pytest.importorskip("vcdvcd")
    signal.signal(signal.SIGPIPE, pipe)
    v = vcdvcd.VCDVCD(str(path))
    clk = v["chip.clk"].tv
    assert sum(1 for _, x in clk if x == "1") == tr["total"].sum()
    acc = v["chip.pe0.acc_value"].tv
    assert [(t, int(x, 2)) for t, x in acc] == changes[names["chip.pe0.acc_value"]]
    if shutil.which("vcd2fst"):                                         # GTKWave's own VCD loader
        res = subprocess.run(["vcd2fst", str(path), str(tmp_path / "run.fst")], capture_output=True, text=True)
        assert res.returncode == 0 and (tmp_path / "run.fst").stat().st_size > 0, res.stderr


# ---------------------------------------------------------------------------------------------
# pruning, scene runs, bad input

def test_pruning_is_bit_identical_and_saves_what_it_reports():
    sc, prog, _, _ = _scene_program("fig4-shoe")
    ma = dataclasses.replace(load_chip("falcon-fpga").microarch, template_words_per_cycle=6)
    steps = 50
    cells, forces = _forces(sc, steps)
    words = FixedModel(prog).force_words(forces)
    runs = []
    for pruned in (True, False):
        cm = CycleModel(prog, ma, pruned=pruned)
        runs.append(cm.advance(cm.initial(), steps, cells, words, record_states=True))
    a, b = runs
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)
    # unpruned schedule, counted here: self + input + 9 L slots for every cell, fixed ones included
    L, (M, N) = prog.n_layers, prog.grid
    Tu = 9 * L + 2
    per_cell = L * max(-(-Tu // ma.multipliers_per_pe), -(-Tu // ma.template_words_per_cycle))
    widest = max(((k + 1) * N) // ma.pes - (k * N) // ma.pes for k in range(ma.pes))
    assert (b["compute"] == M * widest * per_cell).all()
    assert (b["macs"] == M * N * L * Tu).all()
    assert (a["total"] < b["total"]).all() and (a["macs"] < b["macs"]).all()
    rep = CycleModel(prog, ma).pruning_report()
    assert rep["cycles_per_step"] == a["total"][-1] and rep["cycles_per_step_unpruned"] == b["total"][-1]
    assert rep["macs_saved_per_step"] == b["macs"][0] - a["macs"][0]
    assert rep["template_words_unpruned"] == M * N * L * Tu


def test_run_cycle_equals_the_fixed_run(tmp_path):
    sc = load_scene("fig3-ellipsoid")
    fixed = run_scene(sc, "fixed")
    cyc = run_scene(sc, "cycle", vcd=str(tmp_path / "fig3.vcd"))
    assert cyc.model == "cycle" and cyc.steps == fixed.steps
    assert np.array_equal(cyc.u, fixed.u) and np.array_equal(cyc.v, fixed.v)
    assert np.array_equal(cyc.trace_u, fixed.trace_u) and cyc.saturation_events == fixed.saturation_events
    prog = make_program(build_template(sc), sc)
    ma = load_chip(sc.chip).microarch
    cells, forces = _forces(sc, fixed.steps)
    hw = _expected_host_words(FixedModel(prog).force_words(forces))
    want = sum(step_cycles(prog, ma, int(h)).total for h in hw)
    rep = cyc.report["cycles"]
    assert rep["cycles_total"] == want
    assert sum(r["steps"] for r in rep["runs"]) == fixed.steps
    assert rep["vcd"]["steps"] == 2 and (tmp_path / "fig3.vcd").stat().st_size > 0
    img = load_scene("image-edge")
    assert np.array_equal(run_scene(img, "cycle").u, run_scene(img, "fixed").u)


def test_bad_input_gives_one_clear_line():
    sc, prog, _, _ = _scene_program("plane-patch")
    ma = load_chip("falcon-fpga").microarch
    mesh = dataclasses.replace(prog, grid=None)
    with pytest.raises(ValueError, match="grid nets only"):
        CycleModel(mesh, ma)
    cm = CycleModel(prog, ma)
    with pytest.raises(ValueError, match="load words have shape"):
        cm.advance(cm.initial(), 3, np.array([5]), np.zeros((2, 1, 3), np.int64))
    sc.chip = "ideal-s28"
    with pytest.raises(ValueError, match="no microarch section"):
        run_scene(sc, "cycle")
