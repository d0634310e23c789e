"""Stencil fast path (cnn_array.models.stencil) against the CSR functional model, bit for bit.

Oracle: ``FixedModel`` (independent implementation: pruned CSR taps, one int64 sum per cell).
Every comparison is exact on the final x and w words, the events per cell and the events per step.
The programs cover both word back ends (float64 under the 2**52 bound, int64 otherwise), the
serial and the parallel kernel, each layout flag (per-cell self coefficients, bias plane,
accumulator fit), every overflow mode and all seven rounding modes, open / wrap / replicate
boundaries, fixed cells, saturation and wrap events, runs split over two calls, and loads that
repeat a cell; and the bundles as int16 pair dot products against the float64 bundles (where
the CPU has AVX512-VNNI), with the bound that keeps them exact.

Seeded random programs against the CSR model run in the conformance suite
(tests/test_conformance.py, the same seeds as here); this file holds the hand-built programs,
which combine several properties each. The word formats are run-time values of the kernel, so
programs that differ only in word lengths share one compiled kernel (each set of modes and
layout flags compiles its own, about 12 s cold).
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from cnn_array.chips import load_chip
from cnn_array.models import dot16, stencil
from cnn_array.models.fixed import FixedModel
from cnn_array.models.stencil import StencilModel
from cnn_array.stability import omega_max, stable_step
from templates.nets import plane
from templates.program import ChipFormats, Program, program
from templates.template import assemble
from tests.randprog import (
    MAT, random_deformation, random_first_order, random_net_program, random_state,
)

ROOT = Path(__file__).resolve().parents[1]
DEFORMATION_SEEDS = (3000, 3001, 3005)
FIRST_ORDER_SEEDS = (4003, 4004)
NETS_PER_SEED = 4                   # random nets per seed in the seed's arithmetic (one kernel compile)


def _compare(prog: Program, steps: int, cells=None, words=None, x0=None, w0=None, split: int | None = None):
    """Run both models; assert identical words and events. ``split``: the stencil run in two calls."""
    assert StencilModel.applicable(prog)
    fm, sm = FixedModel(prog), StencilModel(prog)
    a, b = fm.initial(x0, w0), sm.initial(x0, w0)
    fm.advance(a, steps, cells, words)
    if split is None:
        sm.advance(b, steps, cells, words)
    else:
        for lo, hi in ((0, split), (split, steps)):
            sm.advance(b, hi - lo, cells, None if words is None else words[lo:hi])
    assert b.steps == a.steps == steps
    assert np.array_equal(b.x.reshape(a.x.shape), a.x)
    assert np.array_equal(b.w.reshape(a.w.shape), a.w)
    assert np.array_equal(b.events_per_cell, a.events_per_cell)
    assert b.events_per_step == a.events_per_step
    return sm, a


def _deformations(seed: int) -> tuple[list[Program], np.random.Generator]:
    """The seed's random program, then more random nets (size, kind, fixed cells, step) in its arithmetic."""
    rng = np.random.default_rng(seed)
    progs = [random_deformation(rng, int(rng.integers(3, 9)), int(rng.integers(3, 9)))]
    while len(progs) < NETS_PER_SEED:
        progs.append(random_net_program(rng, int(rng.integers(3, 9)), int(rng.integers(3, 9)), progs[0].formats,
                                        progs[0].integrator))
    return progs, rng


def _first_order(seed: int, boundary: str | None = None) -> tuple[Program, np.ndarray]:
    rng = np.random.default_rng(seed)
    return random_first_order(rng, int(rng.integers(3, 9)), int(rng.integers(3, 9)), boundary=boundary)


def _net_program(net, chip: ChipFormats, fixed=(), grade: float = 0.0, integ: str = "symplectic_euler") -> Program:
    """Second-order program of ``net``; ``grade`` > 0 raises damping linearly across the columns
    (to 1 + grade times the material's at the last column), so every column has its own self coefficient."""
    t = assemble(net, MAT, "navier", fixed=np.asarray(fixed, np.int64))
    if grade:
        col = np.arange(t.n_cells) % net.grid[1]
        t = dataclasses.replace(t, damping=t.damping * (1.0 + grade * col / col.max()))
    h = 0.6 * stable_step(omega_max(t), MAT.damping * (1.0 + grade), integ)
    return program(t, chip, h, integ, u_max=1e-3, f_max=0.2)


@cache
def _wide() -> Program:
    """7 x 9 plane, graded damping, two fixed cells; ideal-s28's 28-bit words with the accumulator one
    product wide (55 bits, so it needs the fit), half_zero rounding and saturate_sym overflow."""
    chip = dataclasses.replace(load_chip("ideal-s28").formats, acc_bits=55, rounding="half_zero",
                               overflow="saturate_sym", acc_overflow="saturate_sym")
    return _net_program(plane(7, 9, (0.05, 0.04), jitter=0.1, seed=3, dim=3), chip, fixed=[0, 40], grade=3.0)


@cache
def _large() -> Program:
    """64 x 64 plane (4096 cells: the parallel kernel), graded damping, every 37th cell fixed; falcon-fpga
    words (float64 path) with half_up rounding."""
    chip = dataclasses.replace(load_chip("falcon-fpga").formats, rounding="half_up")
    return _net_program(plane(64, 64, (0.3, 0.3), jitter=0.1, seed=4, dim=3), chip, fixed=np.arange(0, 4096, 37),
                        grade=1.0)


# ---------------------------------------------------------------------------------------------
# back ends, layouts, events, the parallel kernel

def test_int16_planes_add_the_wider_words_remainders():
    """The default scene's taps exceed 16 bits in a few cells: its planes are int16 and those cells'
    remainders are added one by one, with the CSR model's words. Dropping the remainders changes the
    words (so the comparison sees them); a program whose taps are mostly wider (28-bit) keeps wider
    planes and has no remainders."""
    from cnn_array.problem import build_template, make_program
    from cnn_array.scene import load_scene
    sc = load_scene("fig3-ellipsoid")
    prog = make_program(build_template(sc), sc)
    m = StencilModel(prog)
    assert m.planes.dtype == np.int16 and 0 < m.wide[0].size <= stencil.NARROW_SHARE * m.planes.size
    assert np.abs(m.wide[5]).min() > 0
    rng = np.random.default_rng(8)
    x0, w0 = random_state(rng, prog)
    _compare(prog, 40, x0=x0, w0=w0)
    fm = FixedModel(prog)
    a, b = fm.initial(x0, w0), m.initial(x0, w0)
    m.wide = (*m.wide[:5], np.zeros_like(m.wide[5]))
    m._consts = m._pack_consts()
    fm.advance(a, 40)
    m.advance(b, 40)
    assert not np.array_equal(b.x.reshape(a.x.shape), a.x)
    wide = StencilModel(_wide())
    assert wide.planes.dtype.itemsize > 2 and wide.wide[0].size == 0


def test_int64_back_end_self_plane_accumulator_fit_and_events():
    """28-bit words and taps fail the 2**52 bound (int64 words); graded damping gives a self plane.
    A moderate run, then extreme words everywhere (fixed cells too) and full-scale loads: events."""
    prog = _wide()
    m = StencilModel(prog)
    assert m.f64 is False and m.layout[0] and m.layout[2]
    assert len(np.unique(prog.self_coef)) == prog.grid[1]                    # one self coefficient per column
    rng = np.random.default_rng(5)
    steps = 30
    cells = np.array([10, 31, 52])
    x0, w0 = random_state(rng, prog)
    _, a = _compare(prog, steps, cells, rng.integers(-(1 << 20), 1 << 20, (steps, 3, 3)), x0, w0, split=9)
    assert np.abs(a.x).max() > 2 ** 24                    # the int64 path carried words beyond float32's
    s = prog.formats.state
    x0 = rng.choice([s.min_raw, s.max_raw], (3, prog.n_cells))
    w0 = rng.choice([s.min_raw, s.max_raw], (3, prog.n_cells))
    words = np.tile(np.array([[s.max_raw] * 3, [s.min_raw] * 3, [s.max_raw, s.min_raw, 0]]), (steps, 1, 1))
    _, a = _compare(prog, steps, cells, words, x0, w0, split=12)
    assert sum(a.events_per_step) > 0 and (a.events_per_cell > 0).sum() > prog.n_cells // 2
    assert (a.events_per_cell[prog.fixed] == 0).all()   # fixed cells' words are never cast


def _worst_acc(prog: Program) -> int:
    """Largest |accumulator| any state words, velocity words and accepted input words can give, cell by
    cell (exact integers, from the program's words): the tap sum before the accumulator fit."""
    f = prog.formats
    s_max, w_max = 1 << (f.state.word_bits - 1), 1 << (f.vel.word_bits - 1)
    acc = prog.acc_format
    sh_u = acc.frac_bits - prog.tap_format.frac_bits - f.state.frac_bits
    sh_w = acc.frac_bits - f.coef.frac_bits - f.vel.frac_bits
    present = (prog.nbr >= 0)[None, None]
    taps = np.abs(np.where(present, prog.coef, 0)).astype(object).sum(axis=(1, 3))        # (L, n)
    if prog.kind == "first_order":
        y_max = 1 << f.state.frac_bits if prog.integrator == "chua_yang" else s_max
        worst = (taps * y_max + np.abs(prog.self_coef).astype(object) * s_max
                 + np.abs(prog.bias).astype(object)) * (1 << sh_u)
    else:
        worst = ((taps * s_max + np.abs(prog.input_coef).astype(object)[None] * s_max
                  + np.abs(prog.bias).astype(object)) * (1 << sh_u)
                 + np.abs(prog.self_coef).astype(object) * w_max * (1 << sh_w))
    return int(worst[:, ~prog.fixed].max())


def test_accumulator_fit_is_dropped_only_when_no_sum_can_leave_the_range():
    """layout[2] False claims every tap sum fits the accumulator: check it against the exact worst case."""
    progs = [_wide(), _large()] + [p for s in DEFORMATION_SEEDS for p in _deformations(s)[0]] \
        + [_first_order(s)[0] for s in FIRST_ORDER_SEEDS]
    flags = []
    for prog in progs:
        fit = StencilModel(prog).layout[2]
        flags.append(fit)
        if not fit:
            assert _worst_acc(prog) <= prog.acc_format.max_raw
    assert True in flags and False in flags


def test_u_increment_fit_is_dropped_only_when_no_velocity_word_can_leave_the_state():
    """layout[3] False claims every velocity word, rescaled to the state's fractional bits, fits the
    state format: cast every velocity word (or, above 20 bits, the range ends and their neighbours:
    the rescale is monotone) with the word kernel and count the events it reports."""
    from fixedpoint.kernels import array_kernels
    from fixedpoint.modes import overflow_code, rounding_code
    progs = [_wide(), _large()] + [p for s in DEFORMATION_SEEDS for p in _deformations(s)[0]]
    flags = []
    for prog in progs:
        fit = StencilModel(prog).layout[3]
        flags.append(fit)
        f = prog.formats
        if f.vel.word_bits <= 20:
            words = np.arange(f.vel.min_raw, f.vel.max_raw + 1, dtype=np.int64)
        else:
            words = np.array([f.vel.min_raw, f.vel.min_raw + 1, -1, 0, 1, f.vel.max_raw - 1, f.vel.max_raw], np.int64)
        cast = array_kernels(rounding_code(f.rounding), overflow_code(f.overflow)).cast
        _, n_sat, n_wrap = cast(words, f.vel.frac_bits - f.state.frac_bits, f.state.min_raw, f.state.max_raw,
                                f.state.word_bits)
        if not fit:
            assert n_sat + n_wrap == 0, prog.formats
    assert True in flags and False in flags


def test_bias_plane_with_bundles_matches():
    """A per-cell bias plane on a fully coupled net: the accumulators start from the bias and the
    bundles add to them (without a bias the first bundle sets them instead)."""
    base = next(p for p in _deformations(3001)[0] if len(StencilModel(p).bn_dst))
    rng = np.random.default_rng(11)
    prog = dataclasses.replace(base, bias=rng.integers(-2 ** 12, 2 ** 12, size=base.bias.shape).astype(base.bias.dtype))
    m = StencilModel(prog)
    assert m.layout[1] and len(m.bn_dst) and m.bn_set.any()
    x0, w0 = random_state(rng, prog)
    _compare(prog, 30, x0=x0, w0=w0)


def _with_fixed_rows(prog: Program, top: int, bottom: int, extra=()) -> Program:
    """``prog`` with its first ``top`` and last ``bottom`` grid rows fixed (plus cells ``extra``)."""
    R, C = prog.grid
    fixed = np.zeros((R, C), bool)
    fixed[:top] = True
    fixed[R - bottom:] = True
    fixed = fixed.ravel()
    fixed[list(extra)] = True
    return dataclasses.replace(prog, fixed=fixed)


def test_fixed_rows_at_the_ends_are_left_out_and_match():
    """Whole fixed rows at either end leave the compute range; the words, events and traces still
    equal the CSR model's, over split calls and with the fixed cells holding non-zero words."""
    base = _wide()
    R, C = base.grid
    prog = _with_fixed_rows(base, 2, 1, extra=[3 * C + 4])
    m = StencilModel(prog)
    assert m.rows_run == (2, R - 1) and m.span == (2 * m.pitch, (R - 2) * m.pitch + C)
    x0, w0 = random_state(np.random.default_rng(5), prog)
    _compare(prog, 21, x0=x0, w0=w0, split=7)


def test_left_out_lists_the_fixed_rows_and_the_absent_planes():
    base = _wide()
    R, C = base.grid
    m = StencilModel(_with_fixed_rows(base, 2, 1))
    lines = m.left_out()
    assert f"3 grid rows of fixed cells outside the compute range ({3 * C} cells; rows computed: 2..{R - 2})" in lines
    absent = base.n_layers ** 2 * 9 - m.n_taps
    assert any(line.startswith(f"{absent} of {base.n_layers ** 2 * 9} stencil tap planes") for line in lines) == (absent > 0)
    assert FixedModel(_with_fixed_rows(base, 2, 1)).left_out() == [f"{3 * C} fixed cells not updated (their words are kept)"]


def test_a_new_state_on_the_same_model_sees_its_own_fixed_rows():
    """The rows left out are written by no step: each call must take them from the state it is
    given, not from the buffer of an earlier call (odd step counts leave the result in buffer 1)."""
    prog = _with_fixed_rows(_wide(), 2, 2)
    sm = StencilModel(prog)
    rng = np.random.default_rng(6)
    sm.advance(sm.initial(*random_state(rng, prog)), 3)
    x0, w0 = random_state(rng, prog)
    a, b = FixedModel(prog).initial(x0, w0), sm.initial(x0, w0)
    FixedModel(prog).advance(a, 4)
    sm.advance(b, 4)
    assert np.array_equal(b.x, a.x) and np.array_equal(b.w, a.w)


def test_an_all_fixed_net_runs_no_block_and_keeps_its_words():
    prog = _with_fixed_rows(_wide(), _wide().grid[0], 0)
    m = StencilModel(prog)
    assert m.span == (0, 0)
    x0, w0 = random_state(np.random.default_rng(7), prog)
    st = m.initial(x0, w0)
    m.advance(st, 5)
    assert np.array_equal(st.x, x0) and np.array_equal(st.w, w0) and st.events_per_step == [0] * 5


def test_large_net_runs_the_parallel_kernel():
    prog = _large()
    assert prog.n_cells >= stencil.PARALLEL_CELLS
    m = StencilModel(prog)
    assert m.parallel and m.choice is not None and m.f64 and m.layout[0] and not m.layout[2]
    assert [k.targetoptions["parallel"] for k in m._runs] == [False, True]
    rng = np.random.default_rng(3)
    x0, w0 = random_state(rng, prog)
    steps = 4
    words = rng.integers(-4000, 4000, (steps, 3, 3))
    _, a = _compare(prog, steps, np.array([100, 2080, 4000]), words, x0, w0)
    assert not np.array_equal(a.x, x0)


def test_threads_auto_loads_the_one_thread_kernel_at_the_second_call_and_runs_split():
    # a real-time loop must not load a kernel mid-run: the second call also runs the one-thread
    # kernel for zero steps (same words, nothing booked); the split kernel runs the steps
    prog = _large()
    m, ref = StencilModel(prog), StencilModel(prog, parallel=False)
    calls = []

    def logged(i: int, run):
        def call(steps, *args):
            calls.append((i, steps))
            return run(steps, *args)
        return call
    m._runs = tuple(logged(i, r) for i, r in enumerate(m._runs))
    x0, w0 = random_state(np.random.default_rng(5), prog)
    a, b = m.initial(x0, w0), ref.initial(x0, w0)
    for _ in range(3):
        m.advance(a, 2, np.array([7]), np.full((2, 1, 3), 900))
        ref.advance(b, 2, np.array([7]), np.full((2, 1, 3), 900))
    assert calls == [(1, 2), (0, 0), (1, 2), (1, 2)]
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w) and a.events_per_step == b.events_per_step
    assert np.array_equal(a.events_per_cell, b.events_per_cell)


def _rows_apart(n: int, rows: int, itemsize: int) -> bool:
    gaps = [(k * n * itemsize) % stencil.ALIAS_BYTES for k in range(1, rows)]
    return all(stencil.ALIAS_MARGIN <= g <= stencil.ALIAS_BYTES - stencil.ALIAS_MARGIN for g in gaps)


@pytest.mark.parametrize("rows", [1, 2, 3, 5])
def test_block_length_keeps_the_accumulator_rows_apart_modulo_4k(rows):
    # the block count is kept, the length only grows, and a length with its rows apart is found
    # whenever one exists (brute force over every length that keeps the count)
    rng = np.random.default_rng(rows)
    for span, nb in [(16378, 4), (10098, 2), (4090, 1), (400, 1)] + [
            (int(s), int(b)) for s, b in zip(rng.integers(50, 70000, 200), rng.integers(1, 9, 200))]:
        base = -(-span // nb)
        n = stencil.block_length(span, nb, rows)
        assert n >= base and -(-span // n) == -(-span // base), (span, nb, n)
        keeps = [m for m in range(base, base + 512) if -(-span // m) == -(-span // base)]
        if any(_rows_apart(m, rows, 8) for m in keeps):
            assert _rows_apart(n, rows, 8) and n == min(m for m in keeps if _rows_apart(m, rows, 8)), (span, nb, n)
        else:
            assert n == base
    # 128 x 128 x 3 on two threads: ceil(16378 / 4) = 4095 words puts the rows 8 bytes apart
    assert not _rows_apart(4095, 3, 8) and stencil.block_length(16378, 4, 3) == 4128


def test_one_thread_on_a_large_net_gives_the_pool_s_words():
    # the caller may keep a large net on its own thread (a real-time loop's tail): the serial
    # kernel, the same words and events as the split one, and the fixed level's threads option
    from cnn_array import levels
    from cnn_array.problem import program_problem
    prog = _large()
    one, pool = StencilModel(prog, parallel=False), StencilModel(prog, parallel=True)
    assert not one.parallel and one.choice is None and pool.parallel and pool.choice is None
    rng = np.random.default_rng(11)
    x0, w0 = random_state(rng, prog)
    words = rng.integers(-4000, 4000, (6, 3, 3))
    cells = np.array([7, 2100, 4050])
    a, b = one.initial(x0, w0), pool.initial(x0, w0)
    one.advance(a, 6, cells, words)
    pool.advance(b, 6, cells, words)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w) and not np.array_equal(a.x, x0)
    assert np.array_equal(a.events_per_cell, b.events_per_cell) and a.events_per_step == b.events_per_step
    lev = levels.get("fixed", threads="one")
    assert lev.initial(program_problem(prog)).engine.parallel is False
    with pytest.raises(ValueError, match="threads must be one of auto, one"):
        levels.get("fixed", threads="two")


def test_threads_auto_switching_kernels_call_by_call_keeps_the_words():
    # a large net with threads auto runs whichever kernel its KernelChoice picks; forced to probe
    # on every other call, both kernels run in one state's history and the words, events and
    # held-force outputs stay those of the one-thread kernel alone
    from cnn_array.models.kernel_choice import KernelChoice
    prog = _large()
    auto, one = StencilModel(prog), StencilModel(prog, parallel=False)
    auto.choice = KernelChoice(every=1, first=1, margin=1.0)
    ran, book = [], auto.choice.record
    auto.choice.record = lambda k, sec, n: (ran.append(k), book(k, sec, n))
    rng = np.random.default_rng(19)
    x0, w0 = random_state(rng, prog)
    a, b = auto.initial(x0, w0), one.initial(x0, w0)
    cells = np.array([5, 2222, 4011])
    for _ in range(10):
        words = rng.integers(-4000, 4000, (3, 3, 3))
        auto.advance(a, 3, cells, words)
        one.advance(b, 3, cells, words)
    changes = sum(p != q for p, q in zip(ran, ran[1:]))
    assert ran.count(0) >= 3 and ran.count(1) >= 3 and changes >= 2 and auto.choice.probes >= 1, ran
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w) and not np.array_equal(a.x, x0)
    assert np.array_equal(a.events_per_cell, b.events_per_cell) and a.events_per_step == b.events_per_step


@pytest.mark.parametrize("plant", [
    [(1, 3000, "x")],                            # one bad state word in the second half of the rows
    [(1, 3000, "x"), (2, 100, "x")],             # the layer-1 word is the first, though in later rows
    [(0, 4000, "w"), (1, 10, "w")],              # velocity words, the first in the last rows
])
def test_the_split_kernel_refuses_the_same_first_word_as_one_thread(plant):
    # a refused call names the first out-of-range word in layer-major order, whichever variant
    # runs (both pack on one thread today; a pack split by rows would have to merge to this word)
    prog = _large()
    f = prog.formats
    msgs = []
    for m in (StencilModel(prog, parallel=False), StencilModel(prog, parallel=True)):
        st = m.initial()
        for layer, cell, which in plant:
            if which == "x":
                st.x[layer, cell] = f.state.max_raw + 1
            else:
                st.w[layer, cell] = f.vel.min_raw - 1
        with pytest.raises(ValueError) as err:
            m.advance(st, 2)
        assert st.steps == 0                                  # refused before any step ran
        msgs.append(str(err.value))
    layer, cell, which = min(plant, key=lambda t: t[0] * prog.n_cells + t[1])
    name = "state" if which == "x" else "velocity"
    assert msgs[0] == msgs[1] and f"{name} word" in msgs[0] and f"layer {layer}, cell {cell} " in msgs[0]


def test_kernel_variants_differ_in_numbas_cache_key():
    """numba keys a cached closure on its cell values, not on ``parallel=``: the flag must be a cell."""
    prog = _wide()
    runs = StencilModel(prog)._runs
    for run, flag in zip(runs, (False, True)):
        code = run.py_func.__code__
        assert "parallel" in code.co_freevars
        assert run.py_func.__closure__[code.co_freevars.index("parallel")].cell_contents is flag
        assert run.targetoptions["parallel"] is flag
    keys = [run._cache._index_key((), run.targetctx.codegen()) for run in runs]
    assert keys[0] != keys[1]


def test_word_lengths_share_one_compiled_kernel_and_each_gives_the_csr_words():
    """Formats are run-time values: three arithmetics of the same modes (different state, velocity,
    coefficient and accumulator widths, so different shifts, ranges and the one-word) run one
    compiled kernel, and each still gives the CSR model's words and events. Seeded loads make
    the words move and saturate."""
    from fixedpoint.format import Format
    base = load_chip("falcon-fpga").formats
    net = plane(5, 6, (0.05, 0.04), jitter=0.1, seed=7, dim=3)
    runs = []
    for sb, vb, cb, acc in ((18, 22, 16, 48), (14, 16, 12, 40), (24, 30, 20, 52)):
        f = dataclasses.replace(base, state=Format(sb, sb - 4), velocity=Format(vb, vb - 4), coef=Format(cb, cb - 2),
                                acc_bits=acc)
        prog = _net_program(net, f, fixed=[0])
        rng = np.random.default_rng(sb)
        cells = np.array([7, 20], np.int64)
        words = rng.integers(-(1 << (sb - 1)), 1 << (sb - 1), (12, 2, prog.n_layers)).astype(np.int64)
        sm, _ = _compare(prog, 12, cells, words)
        runs.append((prog.datapath.consts, sm))
    assert len({c for c, _ in runs}) == 3                   # three different formats ...
    assert len({sm.layout for _, sm in runs}) == 1 and all(sm.f64 for _, sm in runs)
    assert len({id(sm._runs[0]) for _, sm in runs}) == 1       # ... one compiled kernel


_KEY = """
from cnn_array import library
from cnn_array.chips import load_chip
from cnn_array.models.stencil import StencilModel
from cnn_array.patterns import make
from templates.program import program_card
m = StencilModel(program_card(library.load("EDGE"), make("random", 8, 8, 0), load_chip("falcon-fpga").formats))
key = m._runs[0]._cache._index_key((), m._runs[0].targetctx.codegen())[2]
"""


def test_kernel_cache_key_is_the_same_in_a_fresh_process():
    """cache=True only saves the compile if a new process computes the same index key for the same program."""
    ns: dict = {}
    exec(_KEY, ns)
    out = subprocess.run([sys.executable, "-c", _KEY + "print(key)"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == str(ns["key"])


_INLINED = """
import re
from cnn_array import library
from cnn_array.chips import load_chip
from cnn_array.models.stencil import StencilModel
from cnn_array.patterns import make
from fixedpoint import quantize
from templates.program import program_card
img = make("random", 8, 8, 0)
prog = program_card(library.load("EDGE"), img, load_chip("falcon-fpga").formats)
m = StencilModel(prog, parallel=False)
m.advance(m.initial(quantize(img.ravel(), prog.formats.state)), 1)
ir = "\\n".join(m._runs[0].inspect_llvm().values())
print(len(re.findall(r"call [^@]*@[^ (]*fixedpoint11kernels_f64", ir)), ir.count("@llvm.rint.v4f64("))
"""


def test_the_one_thread_kernel_inlines_the_float_casts(tmp_path):
    """The first-order update of the one-thread kernel calls no float64 cast (forceinline on the
    casts): LLVM had declined to inline them there, which left the loop scalar, 8-12x slower than
    the split kernel's (docs/performance.md). A fresh cache: inspecting needs a compile."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", _INLINED], cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    calls, vector_roundings = map(int, out.stdout.split())
    assert calls == 0 and vector_roundings > 0, out.stdout


# ---------------------------------------------------------------------------------------------
# loads

def test_a_cell_loaded_twice_takes_its_last_word():
    prog = _wide()
    steps = 12
    rng = np.random.default_rng(8)
    w = rng.integers(-(1 << 20), 1 << 20, (steps, 3, 3))
    dup = np.array([22, 49, 22])
    fm = FixedModel(prog)

    def fixed_run(cells, words):
        st = fm.initial()
        fm.advance(st, steps, cells, words)
        return st

    last = fixed_run(dup[1:], w[:, 1:])
    ref = fixed_run(dup, w)
    assert np.array_equal(ref.x, last.x) and np.array_equal(ref.w, last.w)      # FixedModel: the last word wins
    first = fixed_run(dup[:2], w[:, :2])
    summed = fixed_run(dup[:2], np.stack([w[:, 0] + w[:, 2], w[:, 1]], axis=1))
    assert not np.array_equal(first.x, ref.x) and not np.array_equal(summed.x, ref.x)   # and it matters here
    _compare(prog, steps, dup, w)


def test_extreme_load_words_pass_and_out_of_range_ones_are_refused():
    prog = _wide()
    s = prog.formats.state
    steps = 3
    ok = np.tile(np.array([[s.max_raw, s.min_raw, 0], [s.min_raw, s.max_raw, s.max_raw]]), (steps, 1, 1))
    _compare(prog, steps, np.array([30, 31]), ok)
    m = StencilModel(prog)
    for bad in (s.max_raw + 2, s.min_raw - 1, 1 << 40):
        words = np.zeros((steps, 2, 3), np.int64)
        words[1, 1, 2] = bad
        st = m.initial()
        with pytest.raises(ValueError, match="input word"):
            m.advance(st, steps, np.array([30, 31]), words)
        assert st.steps == 0 and not st.x.any()          # refused before any step ran


@pytest.mark.parametrize("cells", [[30, 31], [30]])
def test_load_word_one_above_the_state_range_is_refused(cells):
    prog = _wide()
    m = StencilModel(prog)
    words = np.zeros((2, len(cells), 3), np.int64)
    words[1, -1, 2] = prog.formats.state.max_raw + 1
    with pytest.raises(ValueError, match="input word"):
        m.advance(m.initial(), 2, np.array(cells), words)


def test_load_cells_outside_the_program_are_refused_by_both_models():
    prog = _wide()
    for model in (FixedModel(prog), StencilModel(prog)):
        for cell in (-1, prog.n_cells):
            with pytest.raises(ValueError, match="load cell"):
                model.advance(model.initial(), 1, np.array([cell]), np.zeros((1, 1, 3), np.int64))


# ---------------------------------------------------------------------------------------------
# bundles as int16 pair dot products (cnn_array.models.dot16)

needs_vnni = pytest.mark.skipif(not dot16.available(), reason="the CPU has no AVX512-VNNI: no pair dot products")


@needs_vnni
@pytest.mark.parametrize("seed", [5100, 5101, 5102, 5103, 5104, 5105])
def test_pair_dots_give_the_float_bundles_words(seed):
    """Random second-order ellipsoid nets (all three layers coupled: bundles) in random arithmetic
    (8-24-bit words, every mode, fixed cells, loads): the bundles as pair dot products give the
    float64 (or int64) bundles' words, events and all, over many steps; and the CSR model's.
    Nets of 4096 cells and more run split too."""
    rng = np.random.default_rng(seed)
    rows, cols = (int(rng.integers(3, 12)), int(rng.integers(3, 40))) if seed % 3 else (64, 64)
    prog = random_deformation(rng, rows, cols, ellipsoid_net=True)
    x0, w0 = random_state(rng, prog)
    cells = np.sort(rng.choice(prog.n_cells, size=2, replace=False)).astype(np.int64)
    words = rng.integers(prog.datapath.s_lo // 2, prog.datapath.s_hi // 2, (40, 2, prog.n_layers))
    ran = []
    for par in (False, True) if prog.n_cells >= stencil.PARALLEL_CELLS else (False,):
        pd, fl = StencilModel(prog, parallel=par), StencilModel(prog, parallel=par, pair_dots=False)
        ran.append(pd.pair_dots)
        a, b = pd.initial(x0, w0), fl.initial(x0, w0)
        for lo, hi in ((0, 17), (17, 40)):
            pd.advance(a, hi - lo, cells, words[lo:hi])
            fl.advance(b, hi - lo, cells, words[lo:hi])
        assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)
        assert np.array_equal(a.events_per_cell, b.events_per_cell) and a.events_per_step == b.events_per_step
    if not all(ran):                  # (refused: the bound or the planes; then nothing to compare)
        pytest.skip(f"seed {seed}: the program does not take pair dot products ({prog.formats.state}, planes "
                    f"{pd.planes.dtype})")
    _compare(prog, 40, cells, words, x0, w0, split=17)


def test_pair_planes_are_tile_major_on_cache_lines_and_hold_both_words():
    """``dot16.pair_planes`` for random int16 planes, pairings (a -1: a zero high half), widths and
    first-tile columns: tile j holds compute indices origin + 16 j .. + 15 of every pair row, one
    run of whole 64-byte lines starting on a line; each word holds its low plane's word in its
    low half and its high plane's in its high half; the columns past the planes' are zero."""
    rng = np.random.default_rng(77)
    for _ in range(20):
        n_planes, m = int(rng.integers(2, 9)), int(rng.integers(1, 300))
        planes = rng.integers(-2 ** 15, 2 ** 15, (n_planes, m)).astype(np.int16)
        rows = rng.integers(0, n_planes, (int(rng.integers(1, 6)), 2))
        rows[rng.random(rows.shape[0]) < 0.3, 1] = -1
        width, origin = m + int(rng.integers(0, 40)), int(rng.integers(0, m))
        out = dot16.pair_planes(planes, rows, width, origin)
        assert out.shape[1:] == (rows.shape[0], dot16.LANES) and out.dtype == np.int32
        assert out.shape[0] * dot16.LANES >= width - origin and out.flags.c_contiguous
        assert out.ctypes.data % 64 == 0
        flat = out.transpose(1, 0, 2).reshape(rows.shape[0], -1)       # (row, compute index - origin)
        lo = (flat[:, :m - origin] << 16) >> 16
        hi = flat[:, :m - origin] >> 16
        assert np.array_equal(lo, planes[rows[:, 0], origin:])
        assert np.array_equal(hi, np.where(rows[:, 1:] >= 0, planes[rows[:, 1], origin:], 0))
        assert not flat[:, m - origin:].any()


@needs_vnni
def test_pair_dot_blocks_are_whole_tiles():
    """With pair dots every block is a whole number of 16-cell tiles starting at the compute
    range's first column, so every tile is one of the pair planes' tiles, on whole cache lines."""
    prog = random_deformation(np.random.default_rng(5100), 64, 64, ellipsoid_net=True)
    for par in (False, True):
        m = StencilModel(prog, parallel=par)
        if not m.pair_dots:
            pytest.skip("the program does not take pair dot products")
        assert m.block % dot16.LANES == 0
        assert m.pairs.ctypes.data % 64 == 0 and m.pairs.shape[0] * dot16.LANES >= m.span[1] - m.span[0]


def test_the_pair_dot_bound_covers_the_worst_sums():
    """``dot16.fits`` against the worst case computed exactly: every coefficient word at +-|c|
    and every source word at the extreme of its range, split as the kernel splits it (the low
    byte, 0 .. 255, and the word shifted down by 8): an accepted case never leaves int32, its high
    parts int16 nor its words 24 bits, and 23-bit words with full int16 planes, which could, are
    refused."""
    def split(y: int) -> tuple[int, int]:
        lo = y & 0xFF
        assert (y - lo) % 256 == 0 and (y - lo) >> 8 == y >> 8
        return y >> 8, lo

    def worst(s_sum: int, y_max: int) -> int:
        """The largest |sum| of either accumulator: every term at its largest part, one sign."""
        his = [abs(split(y)[0]) for y in (y_max, -y_max - 1)]       # (|hi| grows with |y|)
        return s_sum * max(255, *his), max(his)

    for bits in range(8, 25):
        y_max = 2 ** (bits - 1) - 1
        for s_sum in (1, 300, 21 * 333, 21 * 32767, 63 * 32767):
            if dot16.fits(s_sum, y_max):
                total, hi = worst(s_sum, y_max)
                assert total < 2 ** 31 and hi < 2 ** 15, (bits, s_sum)
                assert y_max < 2 ** 23, bits           # (the byte shuffles take bits 0 .. 23 of a word)
    assert dot16.fits(21 * 32767, 2 ** 17 - 1)            # falcon-fpga's 18-bit words, any int16 planes
    assert not dot16.fits(21 * 32767, 2 ** 22 - 1)        # 23-bit words: the high sums could overflow
    assert worst(21 * 32767, 2 ** 22 - 1)[0] >= 2 ** 31


def test_pair_dots_asked_for_where_they_cannot_run_are_refused():
    """pair_dots=True on a first-order card (no bundles of a second-order net) is refused with the
    reason and the fix; auto runs the float64 bundles there."""
    prog, _ = _first_order(FIRST_ORDER_SEEDS[0])
    assert StencilModel(prog).pair_dots is False
    reason = "lacks AVX512-VNNI" if not dot16.available() else "not second order"
    with pytest.raises(ValueError, match=f"pair_dots=True, but .*{reason}.*leave pair_dots at None"):
        StencilModel(prog, pair_dots=True)
