"""The deformation models against independent references: sparse direct statics, solve_ivp,
convergence order; the fixed-point model's pruning is bit-identical."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from cnn_array.chips import load_chip
from cnn_array.models.exact import ModalSolution, equilibrium
from cnn_array.models.fixed import FixedModel, Taps, ell_taps
from cnn_array.models.float_discrete import FloatModel
from cnn_array.problem import build_template, make_program
from cnn_array.runner import run_scene
from cnn_array.scene import load_scene
from fixedpoint import to_float
from templates.material import Material
from templates.nets import plane
from templates.program import program
from templates.template import assemble

MAT = Material(E=1e4, nu=0.3, thickness=2e-3, areal_density=2.0, damping=40.0)


def _static(sc):
    t = build_template(sc)
    F = np.zeros((t.n_layers, t.n_cells))
    for ld in sc.loads:
        F[:, ld.vertex] += ld.force
    return t, equilibrium(t, F)


def test_steady_state_float_equals_sparse_solve():
    sc = load_scene("plane-patch")
    _, ue = _static(sc)
    res = run_scene(sc, "float")
    assert not res.stopped
    assert np.linalg.norm(res.u - ue) / np.linalg.norm(ue) < 1e-6


# Documented bound (docs/fixed_point_model.md): on the falcon-fpga chip (s18.14 state, s18.22
# velocity, s18.16 taps, balanced rows) a steady state is within 1e-2 relative L2 of the sparse
# direct solve; the deadband of the slowest mode dominates.
FIXED_STEADY_BOUND = 1e-2


@pytest.mark.parametrize("name", ["plane-patch", "fig3-ellipsoid"])
def test_steady_state_fixed_within_documented_bound(name):
    sc = load_scene(name)
    sc.duration, sc.steady_tol, sc.max_duration = None, 1e-7, 3.0
    _, ue = _static(sc)
    res = run_scene(sc, "fixed")
    err = np.linalg.norm(res.u - ue) / np.linalg.norm(ue)
    assert err < FIXED_STEADY_BOUND, err


def test_balanced_rows_shrink_the_static_error():
    sc = load_scene("fig3-ellipsoid")
    t, ue = _static(sc)
    errs = {}
    for bal in (False, True):
        f = np.array([ld.force for ld in sc.loads])             # the load spread over the bottom rings
        p = program(t, load_chip("falcon-fpga").formats, sc.dt, u_max=np.abs(ue).max(), f_max=np.abs(f).max(),
                    balance=bal)
        fm = FixedModel(p)
        st = fm.initial()
        steps = 15000
        words = np.broadcast_to(fm.force_words(f), (steps, *f.shape)).copy()
        fm.advance(st, steps, np.array([ld.vertex for ld in sc.loads]), words)
        errs[bal] = np.linalg.norm(to_float(st.x, p.formats.state) * p.u_scale - ue) / np.linalg.norm(ue)
    assert errs[True] < errs[False] / 5, errs


def _small():
    net = plane(6, 6, (0.05, 0.05), jitter=0.15, seed=1)
    return assemble(net, MAT, "navier", fixed=range(6))


@pytest.mark.parametrize("profile", [{"kind": "step"}, {"kind": "ramp", "t_ramp": 0.01}, {"kind": "sine", "freq": 30.0}])
def test_modal_solution_matches_solve_ivp(profile):
    t = _small()
    n = t.n_cells
    f = np.array([0.0, 0.2, 0.05])
    ms = ModalSolution(t, MAT.damping)
    free = np.tile(~t.fixed, 3)
    K = t.stiffness_matrix().toarray()[np.ix_(free, free)]
    m = t.mass_vector()[free]
    # two loads on the profile under test (the closed form sums them as one modal force) and a
    # step on a third cell: the ODE sees their sum
    F, G = np.zeros((3, n)), np.zeros((3, n))
    F[:, 33] = f
    F[:, 20] = -0.5 * f[::-1]
    G[:, 27] = (0.1, 0.0, -0.02)
    Ff, Gf = F.ravel()[free], G.ravel()[free]
    kind = profile["kind"]
    fac = {"step": lambda s: 1.0, "ramp": lambda s: min(s / 0.01, 1.0),
           "sine": lambda s: np.sin(2 * np.pi * 30 * s)}[kind]
    k = len(m)
    sol = solve_ivp(lambda s, z: np.concatenate([z[k:], (fac(s) * Ff + Gf - K @ z[:k] - MAT.damping * m * z[k:]) / m]),
                    (0, 0.05), np.zeros(2 * k), method="DOP853", rtol=1e-11, atol=1e-14, max_step=1e-3)
    loads = [(33, f, profile), (27, G[:, 27], {"kind": "step"}), (20, F[:, 20], dict(profile))]
    got = ms.displacement(0.05, loads).ravel()[free]
    assert np.abs(got - sol.y[:k, -1]).max() / np.abs(sol.y[:k, -1]).max() < 1e-8


def test_float_discrete_converges_first_order_to_exact():
    t = _small()
    f = np.array([0.0, 0.2, 0.05])
    T = 0.02
    ue = ModalSolution(t, MAT.damping).displacement(T, [(33, f, {"kind": "step"})])
    errs = []
    for h in (1e-4, 5e-5, 2.5e-5):
        p = program(t, load_chip("ideal-s28").formats, h, u_max=1e-3, f_max=0.2)
        fl = FloatModel(p)
        x, w = fl.initial()
        steps = int(round(T / h))
        fl.advance(x, w, steps, np.array([33]), np.broadcast_to(f, (steps, 1, 3)).copy())
        errs.append(np.linalg.norm(x - ue) / np.linalg.norm(ue))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 0.9) and np.all(orders < 1.3), (errs, orders)


@pytest.mark.parametrize("name", ["fig3-ellipsoid", "fig4-shoe"])
def test_pruned_and_unpruned_runs_are_bit_identical(name):
    sc = load_scene(name)
    t = build_template(sc)
    p = make_program(t, sc)
    assert p.report.active_taps < p.report.slot_taps      # something was actually pruned
    states = []
    for pruned in (True, False):
        fm = FixedModel(p, pruned=pruned)
        st = fm.initial()
        steps = 300
        f = np.array([ld.force for ld in sc.loads])
        words = np.broadcast_to(fm.force_words(f), (steps, *f.shape)).copy()
        fm.advance(st, steps, np.array([ld.vertex for ld in sc.loads]), words)
        states.append((st.x.copy(), st.w.copy(), st.events_per_cell.copy()))
    for a, b in zip(*states):
        assert np.array_equal(a, b)


def test_fixed_model_counts_saturation():
    t = _small()
    p = program(t, load_chip("castle-asic").formats, 1e-4, u_max=1e-6, f_max=0.2)   # far too small a range
    fm = FixedModel(p)
    st = fm.initial()
    words = np.broadcast_to(fm.force_words(np.array([[0.0, 0.2, 0.0]])), (500, 1, 3)).copy()
    fm.advance(st, 500, np.array([33]), words)
    assert st.events_per_cell.sum() > 0 and sum(st.events_per_step) == st.events_per_cell.sum()
    assert np.all(np.abs(st.x) <= p.formats.state.max_raw + 1)


@pytest.mark.parametrize("name", ["fig3-ellipsoid", "fig4-shoe", "plane-patch", "image-edge"])
def test_stencil_path_is_bit_identical_to_the_csr_model(name):
    from cnn_array.models.stencil import StencilModel
    from cnn_array import library
    from fixedpoint import quantize
    from templates.program import program_card
    sc = load_scene(name)
    if sc.kind == "image":
        card = library.load(sc.template_name)
        p = program_card(card, sc.image, load_chip(sc.chip).formats)
        x0 = quantize(sc.image.ravel(), p.formats.state)
        cells, words, steps = None, None, 60
    else:
        p = make_program(build_template(sc), sc)
        x0, steps = None, 300
        cells = np.array([ld.vertex for ld in sc.loads])
    a, b = FixedModel(p), StencilModel(p)
    assert StencilModel.applicable(p)
    sa, sb = a.initial(x0), b.initial(x0)
    if cells is not None:
        f = np.array([ld.force for ld in sc.loads])
        words = np.broadcast_to(a.force_words(f), (steps, *f.shape)).copy()
    a.advance(sa, steps, cells, words)
    b.advance(sb, steps, cells, words)
    assert np.array_equal(sa.x, sb.x.reshape(sa.x.shape)) and np.array_equal(sa.w, sb.w.reshape(sa.w.shape))
    assert np.array_equal(sa.events_per_cell, sb.events_per_cell)


def test_ell_taps_sum_like_the_csr_rows():
    """The fixed model's tap layout (slots of every row, then each row's remainder) gives the same
    integer sums as scipy's CSR mat-vec, on rows of uneven length (an irregular mesh: one
    high-valence row, empty rows)."""
    rng = np.random.default_rng(5)
    lens = rng.integers(0, 12, 50)
    lens[3], lens[7] = 40, 0
    indptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
    src = rng.integers(0, 60, indptr[-1]).astype(np.int64)
    coef = rng.integers(-2 ** 17, 2 ** 17, indptr[-1]).astype(np.int64)
    e_src, e_coef, r_ptr, r_src, r_coef = ell_taps(Taps(indptr, src, coef))
    assert e_src.shape == (int(np.median(lens)), 50) and r_ptr[-1] > 0
    x = rng.integers(-2 ** 17, 2 ** 17, 60).astype(np.int64)
    rem = np.array([(r_coef[a:b] * x[r_src[a:b]]).sum() for a, b in zip(r_ptr[:-1], r_ptr[1:])], np.int64)
    want = sp.csr_matrix((coef, src, indptr), shape=(50, 60)).astype(np.int64) @ x
    assert np.array_equal((e_coef * x[e_src]).sum(axis=0) + rem, want)
