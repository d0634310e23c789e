"""Noise-shaped rounding (chip option ``arithmetic.noise_shaping: error_feedback | dither``).

Error feedback: the step's two casts (accumulator -> velocity word, w -> u increment) keep what
they dropped and add it to the same cast's input in the next step. Dither: a seeded
pseudo-random offset uniform over one output LSB is added before each cast. Checked here: several
steps of the fixed model against an APyTypes oracle that carries the remainders as exact
fixed-point values and draws the dither from its own implementation of the generator (nothing
of the model's shift arithmetic); that the options change the words of the conformance cases (so
their word-for-word agreement across the levels is not vacuous); what they buy on generated nets
far below the stable step; that they survive program files and exports; and what refuses them.
"""
from __future__ import annotations

import dataclasses
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest

apy = pytest.importorskip("apytypes")
from apytypes import APyFixedArray  # noqa: E402

from cnn_array.chips import load_chip  # noqa: E402
from cnn_array.models.fixed import FixedModel  # noqa: E402
from cnn_array.precision import DEFAULT_TOL, predict  # noqa: E402
from cnn_array.problem import scene_problem  # noqa: E402
from cnn_array.runner import run_scene  # noqa: E402
from cnn_array.scene import load_scene  # noqa: E402
from cnn_array.stability import omega_max, stable_step  # noqa: E402
from cnn_array.studies import precision as study  # noqa: E402
from templates.export import export, read_export  # noqa: E402
from templates.files import load_program, save_program  # noqa: E402
from templates.material import Material  # noqa: E402
from templates.nets import plane  # noqa: E402
from templates.program import program  # noqa: E402
from templates.template import assemble  # noqa: E402
from tests.test_block_scaling import _apy, _signed  # noqa: E402
from tests.test_fixedpoint_apytypes import APY_OVF, APY_ROUND  # noqa: E402

MAT = Material(1e4, 0.3, 2e-3, 2.0, 40.0)
FAMILY = Path(__file__).resolve().parent / "data" / "precision_family.yaml"


def _prog(chip: str, factor: float, integ: str = "symplectic_euler", scaling: str = "auto",
          shaping: str = "error_feedback"):
    fm = dataclasses.replace(load_chip(chip).formats, tap_scaling=scaling, noise_shaping=shaping,
                             dither_seed=77 if shaping == "dither" else 0)
    mat = dataclasses.replace(MAT, damping=2000.0) if integ == "forward_euler" else MAT
    t = assemble(plane(4, 5, (0.05, 0.04), jitter=0.15, seed=2), mat, "navier", fixed=[0, 5, 10])
    h = factor * stable_step(omega_max(t), mat.damping, integ)
    return program(t, fm, h, integ, u_max=1e-3, f_max=0.2)


def _val(a) -> float:
    return float(np.asarray(a.to_numpy()).ravel()[0])


_M64 = (1 << 64) - 1


def _dither(seed: int, step: int, index: int, drop: int) -> int:
    """The generator of docs/fixed_point_model.md ("Dithered rounding"), in Python integers."""
    if drop <= 0:
        return 0
    z = (int(step) * 0x9E3779B97F4A7C15 + (int(seed) << 32) + int(index)) & _M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    z ^= z >> 31
    return (z >> (64 - drop)) - (1 << (drop - 1))


def _remainder(before, after, lsb: float, zero):
    """What a cast dropped, exactly; 0 when the cast saturated (it moved by a whole LSB or more)."""
    r = before - after
    return zero if abs(_val(r)) >= lsb else r


def _oracle_steps(prog, x, w, force, steps: int):
    """``steps`` steps with every product and sum exact (APyTypes) and the remainders carried as
    exact fixed-point values: acc = sum + e_w, w' = cast(acc), e_w = acc - w'; s = (w' or the old
    w) + e_u, du = cast(s -> state), e_u = s - du; u' = u + du; a cast that saturated leaves no
    remainder. With dither instead, each cast's input gets the generator's offset. Returns the
    words and how many velocity casts saturated."""
    f = prog.formats
    ef, dith, seed = f.noise_shaping == "error_feedback", f.noise_shaping == "dither", f.dither_seed
    q, o = APY_ROUND[f.rounding], APY_OVF[f.overflow]
    L, n = x.shape
    zero = _apy([0], f.state) - _apy([0], f.state)
    ew = {(p, i): zero for p in range(L) for i in range(n)}
    eu = dict(ew)
    x, w = x.copy(), w.copy()
    saturated = 0
    for k in range(steps):
        xn, wn = x.copy(), w.copy()
        for p in range(L):
            for i in np.flatnonzero(~prog.fixed):
                s = prog.nbr[i]
                ok = s >= 0
                acc = ew[p, i]
                for qq in range(L):
                    acc = acc + (_apy(prog.coef[p, qq, i, ok], prog.tap_format) * _apy(x[qq, s[ok]], f.state)).sum()
                acc = acc + (_apy([prog.input_coef[i]], prog.tap_format) * _apy([force[p, i]], f.state)).sum()
                acc = acc + (_apy([prog.self_coef[p, i]], f.coef) * _apy([w[p, i]], f.vel)).sum()
                if dith:                      # offsets in LSBs of the value cast (acc, then w)
                    fa = acc.frac_bits
                    acc = acc + APyFixedArray.from_float([_dither(seed, k, 2 * (p * n + i), fa - f.vel.frac_bits)
                                                          * 2.0 ** -fa], int_bits=40, frac_bits=fa)
                wv = acc.cast(bits=f.vel.word_bits, frac_bits=f.vel.frac_bits, quantization=q, overflow=o)
                ew[p, i] = _remainder(acc, wv, f.vel.lsb, zero) if ef else zero
                step = (wv if prog.integrator == "symplectic_euler" else _apy([w[p, i]], f.vel)) + eu[p, i]
                if dith:
                    dv = f.vel.frac_bits - f.state.frac_bits
                    step = step + _apy([_dither(seed, k, 2 * (p * n + i) + 1, dv)], f.vel)
                du = step.cast(bits=f.state.word_bits, frac_bits=f.state.frac_bits, quantization=q, overflow=o)
                eu[p, i] = _remainder(step, du, f.state.lsb, zero) if ef else zero
                u = (_apy([x[p, i]], f.state) + du).cast(bits=f.state.word_bits, frac_bits=f.state.frac_bits,
                                                          quantization=q, overflow=o)
                wn[p, i] = _signed(wv.to_bits()[0], f.vel.word_bits)
                xn[p, i] = _signed(u.to_bits()[0], f.state.word_bits)
                saturated += abs(_val(acc) - _val(wv)) >= f.vel.lsb
        x, w = xn, wn
    return x, w, saturated


@pytest.mark.parametrize("shaping", ["error_feedback", "dither"])
@pytest.mark.parametrize("chip,factor,integ", [("falcon-fpga", 0.05, "symplectic_euler"),
                                               ("falcon-fpga", 0.5, "symplectic_euler"),
                                               ("castle-asic", 0.05, "symplectic_euler"),
                                               ("falcon-fpga", 0.7, "forward_euler")])
def test_steps_match_apytypes(chip, factor, integ, shaping) -> None:
    prog = _prog(chip, factor, integ, shaping=shaping)
    assert prog.datapath.shaped and prog.datapath.dv > 0
    f = prog.formats
    rng = np.random.default_rng(int(factor * 100))
    L, n = prog.n_layers, prog.n_cells
    x = rng.integers(f.state.min_raw // 2048, f.state.max_raw // 2048, (L, n))     # small: the velocity
    w = rng.integers(f.vel.min_raw // 512, f.vel.max_raw // 512, (L, n))           # range is 1/32 of the
    force = np.zeros((L, n), np.int64)                                              # state's on falcon
    force[:, 7] = rng.integers(f.state.min_raw // 2048, f.state.max_raw // 2048, L)
    model = FixedModel(prog)
    st = model.initial(x, w)
    model.advance(st, 4, np.array([7]), np.broadcast_to(force[:, 7], (4, 1, L)).copy())
    xo, wo, saturated = _oracle_steps(prog, x, w, force, 4)
    assert np.array_equal(st.w, wo) and np.array_equal(st.x, xo)
    assert saturated < 4 * L * n // 4                   # most casts did not saturate
    assert st.e.any() == (shaping == "error_feedback")  # the remainders were in play


@pytest.mark.parametrize("case_id", ["family-grid-error_feedback", "error_feedback-symplectic_euler",
                                     "error_feedback-forward_euler", "family-grid-dither", "dither-symplectic_euler",
                                     "dither-forward_euler"])
def test_the_conformance_cases_depend_on_error_feedback(case_id) -> None:
    """Within the steps the slow levels run, the words with error feedback differ from the same
    program's words without it: the levels' agreement on these cases covers the remainders."""
    from tests.test_conformance import SLOW_STEPS, case
    c = case(case_id)
    prog = c.problem.program
    off = dataclasses.replace(prog, formats=dataclasses.replace(prog.formats, noise_shaping="none"))
    runs = []
    for p in (prog, off):
        m = FixedModel(p)
        st = m.initial(c.x0, c.w0)
        cells, words = (None, None) if c.loads is None else (c.loads.cells, p.force_words(c.loads.sample(0, SLOW_STEPS,
                                                                                                           p.h)))
        m.advance(st, SLOW_STEPS, cells, words)
        runs.append((st.x.copy(), st.w.copy()))
    assert not (np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1]))


@pytest.mark.parametrize("shaping", ["error_feedback", "dither"])
@pytest.mark.parametrize("net", [{"name": "delaunay-120-s21", "kind": "delaunay", "vertices": 120, "seed": 21},
                                 {"name": "jittered-10x10-s22", "kind": "jittered", "rows": 10, "cols": 10,
                                  "jitter": 0.2, "seed": 22}])
def test_noise_shaping_takes_falcon_within_tol_far_below_the_stable_step(net, shaping) -> None:
    """falcon-fpga with block-scaled taps at 1/20 of the stable step on generated nets: without
    noise shaping the deadband keeps the error above 1e-2 (the guard refuses it); with error
    feedback or dither the result is within 1e-2 of the exact static solution, and the guard does
    not refuse it. Error feedback comes to rest (steady reached); dithered words keep moving by
    tens of LSBs, so such a run is "not reached" at max_duration, with its residual within tol."""
    fam = study.load_family(FAMILY)
    base = {"net": net, "nu": 0.45, "E": 5e3, "dt_factor": 0.05,
            **{k: fam[k] for k in ("size", "material", "operator", "force", "tol", "settle")},
            "max_duration": 8.0}                  # s: settled well before (a dithered run uses all of it)
    out = {}
    for shape in ("none", shaping):
        chip = {"chip": "falcon-fpga", "tap_scaling": "auto"}
        if shape != "none":
            chip["noise_shaping"] = shape
        with tempfile.TemporaryDirectory() as d:
            scene, exact, facts = study.write_case({**base, "chip": chip}, Path(d))
            sc = load_scene(scene)
            p = scene_problem(sc)
            pr = predict(p.program, p.template, p.loads.peak(p.n_cells))
            res = run_scene(sc, accept_imprecise=True)
        out[shape] = (float(np.abs(res.u - exact).max() / facts["u_ref_m"]), res.steady, pr, res.report["residual"])
    err0, _, pr0, _ = out["none"]
    err1, steady1, pr1, res1 = out[shaping]
    assert err0 > DEFAULT_TOL and pr0.imprecise
    assert err1 <= DEFAULT_TOL and not pr1.imprecise and pr1.deadband_error == 0.0
    assert res1["relative"] == pytest.approx(err1, rel=1e-6)
    assert steady1 == ("reached" if shaping == "error_feedback" else "not reached")
    assert err1 < err0 / 5


@pytest.mark.parametrize("shaping", ["error_feedback", "dither"])
def test_noise_shaping_survives_program_files_and_exports(tmp_path, shaping) -> None:
    prog = _prog("falcon-fpga", 0.05, shaping=shaping)
    save_program(tmp_path / "p.h5", prog)
    back = load_program(tmp_path / "p.h5")
    assert back.formats == prog.formats and back.datapath == prog.datapath and back.datapath.shaped
    export(prog, tmp_path / "x", ("hex", "json", "c"))
    ex = read_export(tmp_path / "x")
    assert ex.datapath == prog.datapath
    assert json.loads((tmp_path / "x" / "manifest.json").read_text())["formats"]["noise_shaping"] == shaping
    header = (tmp_path / "x" / "cnn_program.h").read_text()
    assert f"#define CNN_ERROR_FEEDBACK {int(shaping == 'error_feedback')}" in header
    assert f"#define CNN_DITHER_SEED {prog.formats.dither_seed}" in header


def test_what_refuses_noise_shaping(tmp_path, capsys) -> None:
    """Image templates (first-order cells) are refused on an error-feedback chip in one line; a
    chip YAML with a bad value names it."""
    from cnn_array import library
    from cnn_array.cli import main
    from templates.program import program_card
    fm = dataclasses.replace(load_chip("falcon-fpga").formats, noise_shaping="error_feedback")
    with pytest.raises(ValueError, match="second-order"):
        program_card(library.load("EDGE"), -np.ones((8, 8)), fm)
    chip = tmp_path / "c.yaml"
    chip.write_text((Path(load_chip.__code__.co_filename).parent / "falcon-fpga.yaml").read_text()
                    .replace("tap_scaling", "x").replace("  acc_overflow: saturate",
                                                         "  acc_overflow: saturate\n  noise_shaping: sigma_delta"))
    assert main(["run", "plane-patch", "--chip", str(chip), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "noise_shaping" in err[0] and "error_feedback" in err[0] and "dither" in err[0]


@pytest.mark.parametrize("shaping", ["error_feedback", "dither"])
def test_the_parallel_stencil_back_end_gives_the_csr_words(shaping) -> None:
    """A 70 x 70 x 3 grid (above the stencil's parallel threshold: rows split over the cores) with
    noise shaping, a load and random words, run in uneven chunks: the stencil back end's words and
    remainders equal the CSR back end's at the end."""
    from cnn_array.models.stencil import PARALLEL_CELLS, StencilModel
    fm = dataclasses.replace(load_chip("falcon-fpga").formats, tap_scaling="auto", noise_shaping=shaping,
                             dither_seed=99)
    t = assemble(plane(70, 70, (0.1, 0.1), jitter=0.2, seed=4), MAT, "navier", fixed=np.arange(70))
    prog = program(t, fm, 0.05 * stable_step(omega_max(t), MAT.damping, "symplectic_euler"), "symplectic_euler",
                   u_max=1e-3, f_max=0.2)
    assert prog.n_cells >= PARALLEL_CELLS and StencilModel(prog).parallel
    rng = np.random.default_rng(5)
    f = prog.formats
    x = rng.integers(f.state.min_raw // 64, f.state.max_raw // 64, (3, prog.n_cells))
    w = rng.integers(f.vel.min_raw // 64, f.vel.max_raw // 64, (3, prog.n_cells))
    words = np.broadcast_to(np.array([[[200, -100, 50]]]), (40, 1, 3)).copy()
    out = []
    for model in (FixedModel(prog), StencilModel(prog)):
        st = model.initial(x, w)
        for a, b in ((0, 7), (7, 8), (8, 40)):
            model.advance(st, b - a, np.array([prog.n_cells - 1]), words[a:b])
        out.append(st)
    assert np.array_equal(out[0].x, out[1].x) and np.array_equal(out[0].w, out[1].w)
    assert np.array_equal(out[0].e, out[1].e) and (out[0].e.any() == (shaping == "error_feedback"))
