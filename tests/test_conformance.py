"""Conformance suite: every model level against the others, on one set of cases, written once.

In the spirit of PyMTL3's multi-level tests, the cases and checks here do not know the levels:
a level joins by being in the registry (``cnn_array.levels.REGISTRY``) and in ``DIGITAL`` below.

- **Digital levels** (fixed-point stencil back end and its one-call haptic tick, cycle compiled and
  interpreted paths, RTL under Icarus and Verilator) must give the reference level's words (fixed point, CSR back end, run in
  one call) at every step, x and w, and the same saturation events per step; they run in uneven
  chunks, so their state carries across calls. Levels with cycles must give the closed-form count
  of every step (``microarch.step_cycles`` with the host words that step writes, derived here from
  the force words: the host writes all n_loads x L words when any differs from the step before).
  Tolerance: none.
- **Float level**: equal, to 1e-9 relative, to an independent scipy.sparse recurrence of the same
  folded coefficients; within 1e-2 relative of the exact level 200 steps into the shipped
  deformation scenes' load transients, and first order in h there (halving h halves the error).
- **Exact level**: within 1e-6 relative of scipy's solve_ivp (Radau, rtol 1e-10) on the
  second-order ODE assembled independently from the template.
- **Analog level**: an ideal array (no mismatch, noise, rails or converters) within 2e-3 of the
  exact level (relative to max(1, |x|)); the ACE16k-class array gives the exact output sign on at least 97% of the pixels.
- **A planted one-LSB fault** in a digital level (a state word, a velocity word, an event count
  or a cycle count) makes the digital check fail: the suite can fail.

Cases: seeded random programs (word lengths 8-24 bits, both integrators of each cell kind, open,
wrapped and replicated boundaries, random loads with step, ramp and sine profiles, random initial
words), a general (non-grid) mesh, and every shipped scene. A (level, case) pair a level cannot
run is skipped with the level's own ``supports()`` reason. The interpreted cycle path and the RTL
run the small cases only (they clock every cycle in Python or build an HDL model per run).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numba
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_ivp
from scipy.spatial import Delaunay

from cnn_array import levels
from cnn_array.chips import Chip, load_chip
from cnn_array.levels import EVERY_STEP, Level, State, Trace
from cnn_array.loads import Loads
from cnn_array.microarch import step_cycles
from cnn_array.problem import Problem, program_problem, run_steps, scene_problem
from cnn_array.scene import load_scene
from cnn_array.scene import names as scene_names
from cnn_array.models.exact import equilibrium
from cnn_array.models.stencil import StencilModel
from cnn_array.stability import omega_max, stable_step, step_stability
from fixedpoint import Format, to_float
from templates.material import Material
from templates.nets import Net, plane
from templates.program import ChipFormats, program
from templates.template import assemble
from tests.randprog import (random_deformation, random_first_order, random_formats, random_microarch, random_net_program,
                            random_state)

REFERENCE = ("fixed", {"backend": "csr"})
DIGITAL = [("fixed", {"backend": "stencil"}), ("cycle", {"path": "compiled"}), ("cycle", {"path": "interpreted"})]
RTL = [("rtl", {"simulator": "iverilog"}), ("rtl", {"simulator": "verilator"})]
SLOW_PATHS = {("cycle", "interpreted"), ("rtl", "iverilog"), ("rtl", "verilator")}
SMALL_CELLS = 40          # cases the interpreted cycle path and the RTL run
SLOW_STEPS = 8            # steps they run
CLOSED_FIELDS = ("total", "compute", "template_stall", "fill", "halo", "barrier", "host_io", "imbalance", "macs")
MAT = Material.from_dict(dict(E=1.0e4, nu=0.3, thickness=2.0e-3, areal_density=2.0, damping=40.0))


@dataclasses.dataclass(frozen=True, eq=False)
class Case:
    """One problem, how long to run it, its loads and its initial words (None: the problem's own)."""

    id: str
    problem: Problem
    steps: int
    loads: Loads | None
    x0: np.ndarray | None = None
    w0: np.ndarray | None = None

    @property
    def small(self) -> bool:
        return self.problem.n_cells <= SMALL_CELLS


# ------------------------------------------------------------------------------------ the cases

def _chip(prog, ma, name: str) -> Chip:
    return Chip(name=name, kind="digital", description="conformance case", formats=prog.formats,
                source="tests/test_conformance.py", microarch=ma)


def _random_loads(rng, prog) -> Loads:
    """0-2 distinct loaded cells, forces up to 1.5 x the program's f_max (some saturate), and a
    step, ramp or sine profile each."""
    k = int(rng.integers(0, 3))
    cells = rng.choice(prog.n_cells, size=k, replace=False).astype(np.int64)
    force = rng.uniform(-0.3, 0.3, (k, prog.n_layers))
    kinds = ({"kind": "step"}, {"kind": "ramp", "t_ramp": 9.5 * prog.h}, {"kind": "sine", "freq": 1 / (13 * prog.h)})
    return Loads(cells, force, tuple(kinds[int(rng.integers(3))] for _ in range(k)))


DEFORMATION_SEEDS = (3000, 3001, 3005)     # one random arithmetic and micro-architecture each ...
NETS_PER_SEED = 4                          # ... run on this many random nets (few kernel compiles)
FIRST_ORDER_SEEDS = (4003, 4004)           # one random card, image and arithmetic each, 3 boundaries


@functools.cache
def _seed_cases(seed: int) -> tuple[Case, ...]:
    """The seed's random program, more random nets in its arithmetic and integrator, one random
    micro-architecture for all of them, and per net random loads and initial words."""
    rng = np.random.default_rng(seed)
    progs = [random_deformation(rng, int(rng.integers(3, 9)), int(rng.integers(3, 9)))]
    while len(progs) < NETS_PER_SEED:
        progs.append(random_net_program(rng, int(rng.integers(3, 9)), int(rng.integers(3, 9)), progs[0].formats,
                                        progs[0].integrator))
    ma = random_microarch(rng, min(p.grid[1] for p in progs))
    out = []
    for k, prog in enumerate(progs):
        loads = _random_loads(rng, prog)
        x0, w0 = random_state(rng, prog)
        name = f"random-2nd-{seed}-{k}"
        out.append(Case(name, program_problem(prog, _chip(prog, ma, name), loads, name), 30, loads, x0, w0))
    return tuple(out)


def _random_first(seed: int, boundary: str) -> Case:
    rng = np.random.default_rng(seed)
    prog, x0 = random_first_order(rng, int(rng.integers(3, 9)), int(rng.integers(3, 9)), boundary=boundary)
    name = f"random-1st-{seed}-{boundary}"
    chip = _chip(prog, random_microarch(np.random.default_rng(seed + 1), prog.grid[1]), name)
    return Case(name, program_problem(prog, chip, None, name), 30, None, x0.reshape(1, -1))


def _small() -> Case:
    """A 4 x 5 x 3 plane on falcon-fpga with P = 2, K = 3: small enough for the interpreter and the RTL."""
    rng = np.random.default_rng(100)
    prog = random_net_program(rng, 4, 5, load_chip("falcon-fpga").formats, "symplectic_euler")
    ma = dataclasses.replace(load_chip("falcon-fpga").microarch, pes=2, multipliers_per_pe=3)
    loads = _random_loads(rng, prog)
    x0, w0 = random_state(rng, prog)
    return Case("small-2nd", program_problem(prog, _chip(prog, ma, "small"), loads, "small-2nd"), 30, loads, x0, w0)


def _wide_state() -> Case:
    """A random net whose state and velocity words (36 and 38 bits) do not fit 32 bits, so the
    stencil model keeps its padded state in the kernel's own words rather than int32."""
    rng = np.random.default_rng(102)
    fm = ChipFormats("wide-state", Format(36, 31), Format(16, 14), 60, Format(38, 34))
    prog = random_net_program(rng, 5, 6, fm, "symplectic_euler")
    ma = random_microarch(rng, prog.grid[1])
    loads = _random_loads(rng, prog)
    x0, w0 = random_state(rng, prog)
    name = "random-2nd-wide-state"
    return Case(name, program_problem(prog, _chip(prog, ma, name), loads, name), 30, loads, x0, w0)


def _block_scaled() -> Case:
    """A 4 x 5 x 3 plane on falcon-fpga with block-scaled taps (tap_scaling auto) at a twentieth of
    the stable step, where the taps get their own binary point (tap_shift > 0); P = 2, K = 3."""
    rng = np.random.default_rng(101)
    falcon = load_chip("falcon-fpga")
    fm = dataclasses.replace(falcon.formats, tap_scaling="auto")
    net = plane(4, 5, (0.05, 0.04), jitter=0.1, seed=3)
    t = assemble(net, MAT, "navier", fixed=[0, 5, 10, 15])
    prog = program(t, fm, 0.05 * stable_step(omega_max(t), MAT.damping, "symplectic_euler"), "symplectic_euler",
                   u_max=1e-3, f_max=0.2)
    assert prog.tap_shift > 0
    ma = dataclasses.replace(falcon.microarch, pes=2, multipliers_per_pe=3)
    loads = _random_loads(rng, prog)
    x0, w0 = random_state(rng, prog)
    return Case("block-scaled-2nd", program_problem(prog, _chip(prog, ma, "block-scaled"), loads, "block-scaled-2nd"),
                30, loads, x0, w0)


def _family_grid(factor: float = 0.9, noise_shaping: str = "none") -> Case:
    """A generated net of the precision family (a jittered 6 x 6 grid, elastic operator, nu 0.45,
    E 5 kPa, left edge clamped, 0.02 N at the far corner) on falcon-fpga with block-scaled taps at
    0.9 of the stable step, where plain taps would saturate and block scaling gives them fewer
    fractional bits (tap_shift < 0); from rest, P = 2, K = 3."""
    falcon = load_chip("falcon-fpga")
    fm = dataclasses.replace(falcon.formats, tap_scaling="auto", noise_shaping=noise_shaping,
                             dither_seed=2027 if noise_shaping == "dither" else 0)
    mat = dataclasses.replace(MAT, E=5.0e3, nu=0.45)
    net = plane(6, 6, (0.1, 0.1), jitter=0.24, seed=3)
    t = assemble(net, mat, "elastic", fixed=np.arange(0, 36, 6))
    corner = int(np.argmax(net.V[:, 0] + net.V[:, 1]))
    F = np.zeros((3, 36))
    F[0, corner] = 0.02
    prog = program(t, fm, factor * step_stability(t, mat.damping, "symplectic_euler").h_max, "symplectic_euler",
                   u_max=float(np.abs(equilibrium(t, F)).max()), f_max=0.02)
    assert (prog.tap_shift < 0) == (factor > 0.5)
    ma = dataclasses.replace(falcon.microarch, pes=2, multipliers_per_pe=3)
    loads = Loads(np.array([corner]), np.array([[0.02, 0.0, 0.0]]), ({"kind": "step"},))
    return Case("family-grid", program_problem(prog, _chip(prog, ma, "family-grid"), loads, "family-grid"), 30, loads)


def _shaped(shaping: str, integ: str, modes: tuple[str, str, str], seed: int) -> Case:
    """A 4 x 5 x 3 random net with noise-shaped rounding (``shaping``: error_feedback, or dither
    with a random seed) in a random arithmetic with the given integrator and (rounding, overflow,
    accumulator overflow) modes, from random words; P = 2, K = 3 (small enough for the
    interpreter and the RTL)."""
    rng = np.random.default_rng(seed)
    fm = dataclasses.replace(random_formats(rng, modes), noise_shaping=shaping, tap_scaling="none",
                             dither_seed=int(rng.integers(2 ** 31)) if shaping == "dither" else 0)
    prog = random_net_program(rng, 4, 5, fm, integ)
    assert (prog.datapath.ef or prog.datapath.dither) and prog.datapath.dv > 0    # both casts in play
    ma = dataclasses.replace(load_chip("falcon-fpga").microarch, pes=2, multipliers_per_pe=3)
    loads = _random_loads(rng, prog)
    x0, w0 = random_state(rng, prog)
    name = f"{shaping}-{integ}"
    return Case(name, program_problem(prog, _chip(prog, ma, name), loads, name), 30, loads, x0, w0)


def _family_grid_shaped(shaping: str) -> Case:
    """The family-grid net on falcon-fpga with block-scaled taps and noise shaping (error feedback
    or dither) at 1/20 of the stable step (where the deadband rules without it), from rest."""
    c = _family_grid(0.05, shaping)
    return dataclasses.replace(c, id=f"family-grid-{shaping}")


def _general_mesh() -> Case:
    """A Delaunay triangulation of jittered points: a general mesh, no grid (CSR back end only)."""
    rng = np.random.default_rng(5)
    g = np.stack(np.meshgrid(np.linspace(0, 0.05, 6), np.linspace(0, 0.04, 5)), -1).reshape(-1, 2)
    V = g + rng.uniform(-0.002, 0.002, g.shape) * (np.abs(g - g.mean(0)) < 0.02)
    F = Delaunay(V).simplices
    a, b = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    F = np.where((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0)[:, None], F, F[:, [0, 2, 1]])     # counter-clockwise
    net = Net(V, F, None, False, "delaunay-30", {"generator": "test"})
    t = assemble(net, MAT, "navier", fixed=np.flatnonzero(V[:, 0] < 1e-9))
    chip = load_chip("falcon-fpga")
    prog = program(t, chip.formats, 2e-4, "symplectic_euler", u_max=1e-3, f_max=0.2)
    loads = Loads(np.array([int(np.argmax(V[:, 0] + V[:, 1]))]), np.array([[0.1, -0.05]]), ({"kind": "step"},))
    p = dataclasses.replace(program_problem(prog, chip, loads, "general-mesh"), template=t, damping=MAT.damping)
    return Case("general-mesh", p, 30, loads)


def _scene(name: str) -> Case:
    sc = load_scene(name)
    p = scene_problem(sc)
    steps = min(run_steps(sc), 24 if sc.kind == "deformation" else 60)
    return Case(f"scene-{name}", p, steps, p.loads if sc.kind == "deformation" else None)


CASES = {
    **{f"random-2nd-{s}-{k}": (lambda s=s, k=k: _seed_cases(s)[k]) for s in DEFORMATION_SEEDS for k in range(NETS_PER_SEED)},
    **{f"random-1st-{s}-{b}": functools.partial(_random_first, s, b)
       for s in FIRST_ORDER_SEEDS for b in ("fixed", "zeroflux", "periodic")},
    "random-2nd-wide-state": _wide_state,
    "small-2nd": _small,
    "block-scaled-2nd": _block_scaled,
    "family-grid": _family_grid,
    **{f"family-grid-{s}": functools.partial(_family_grid_shaped, s) for s in ("error_feedback", "dither")},
    **{f"{s}-{integ}": functools.partial(_shaped, s, integ, modes, 210)
       for s in ("error_feedback", "dither")
       for integ, modes in (("symplectic_euler", ("floor", "wrap", "wrap")),
                            ("forward_euler", ("half_away", "saturate_sym", "saturate")))},
    "general-mesh": _general_mesh,
    **{f"scene-{n}": functools.partial(_scene, n) for n in scene_names()},
}


@functools.cache
def case(case_id: str) -> Case:
    """The case of ``case_id`` (built once per test session)."""
    return CASES[case_id]()


# ------------------------------------------------------------------------------------ running a level

def run_words(level: Level, c: Case, chunks: list[int]) -> tuple[Trace, State]:
    """Run ``level`` on ``c`` in the given chunks, recording every cell every step; one Trace."""
    st = level.initial(c.problem, c.x0, c.w0)
    parts = [level.advance(st, k, c.loads, EVERY_STEP) for k in chunks]
    return _join(parts), st


def _join(parts: list[Trace]) -> Trace:
    cat = (lambda name: None if getattr(parts[0], name) is None else np.concatenate([getattr(p, name) for p in parts]))
    return Trace(sum(p.steps for p in parts), cat("at"), cat("x"), cat("w"), parts[0].cells, cat("events"),
                 cat("cycles"))


@functools.cache
def reference(case_id: str, steps: int) -> Trace:
    """The reference level's words: fixed point, CSR back end, one call."""
    name, opts = REFERENCE
    return run_words(levels.get(name, **opts), case(case_id), [steps])[0]


def chunks_of(steps: int) -> list[int]:
    """Uneven chunks covering ``steps`` (so state crosses calls at odd places)."""
    out, k = [], 0
    for size in (7, 1, 5):
        if k + size < steps:
            out.append(size)
            k += size
    return out + [steps - k]


def first_difference(ref: Trace, got: Trace) -> str | None:
    """The first disagreement in words (x, then w) or events, step by step, or None."""
    for k in range(ref.x.shape[0]):
        for what, a, b in (("x", ref.x, got.x), ("w", ref.w, got.w)):
            if a is None:
                continue
            bad = np.argwhere(a[k] != b[k])
            if bad.size:
                p, i = (int(v) for v in bad[0])
                return f"step {k + 1}, layer {p}, cell {i}: {what} word expected {int(a[k, p, i])}, got {int(b[k, p, i])}"
        if ref.events is not None and got.events is not None and ref.events[k] != got.events[k]:
            return f"step {k + 1}: {int(ref.events[k])} saturation events expected, got {int(got.events[k])}"
    return None


def closed_form_cycles(c: Case, steps: int) -> list:
    """``microarch.StepCycles`` of every step by the closed form, with the host words each step writes."""
    prog, ma = c.problem.program, c.problem.chip.microarch
    L = prog.n_layers
    if c.loads is None or len(c.loads) == 0:
        return [step_cycles(prog, ma, 0)] * steps
    words = prog.force_words(c.loads.sample(0, steps, prog.h))
    prev = np.zeros_like(words[0])
    out = []
    for k in range(steps):
        changed = bool((words[k] != prev).any())
        out.append(step_cycles(prog, ma, len(c.loads) * L if changed else 0))
        prev = words[k]
    return out


def check_digital(level: Level, case_id: str) -> None:
    """Assert ``level`` gives the reference words, events and (with cycles) the closed form."""
    c = case(case_id)
    why = level.supports(c.problem)
    if why:
        pytest.skip(f"{level.label}: {why}")
    slow = (level.name, level.options.get("path") or level.options.get("simulator")) in SLOW_PATHS
    if slow and not c.small:
        pytest.skip(f"{level.label}: runs the small cases only (this one has {c.problem.n_cells} cells)")
    steps = min(c.steps, SLOW_STEPS) if slow else c.steps
    got, st = run_words(level, c, [steps] if level.name == "rtl" else chunks_of(steps))
    ref = reference(case_id, c.steps)
    ref = Trace(steps, ref.at[:steps], ref.x[:steps], None if ref.w is None else ref.w[:steps], ref.cells,
                ref.events[:steps], None)
    diff = first_difference(ref, got)
    assert diff is None, f"{level.label} on {case_id}: {diff}"
    if level.has_cycles:
        want = closed_form_cycles(c, steps)
        bad = [k for k in range(steps) if got.cycles[k] != want[k].total]
        assert not bad, (f"{level.label} on {case_id}: step {bad[0] + 1} took {got.cycles[bad[0]]} cycles, "
                         f"the closed form says {want[bad[0]].total}")
    if hasattr(level, "trace"):                   # the cycle level's whole record: every field of the closed form
        rec = level.trace(st)
        for f in CLOSED_FIELDS:
            col = rec[f]
            bad = [k for k in range(steps) if col[k] != getattr(want[k], f)]
            assert not bad, f"{level.label} on {case_id}: step {bad[0] + 1}: {f} = {col[bad[0]]}, closed form {getattr(want[bad[0]], f)}"


# ------------------------------------------------------------------------------------ digital levels

@pytest.mark.parametrize("case_id", list(CASES))
@pytest.mark.parametrize("level", DIGITAL, ids=lambda lv: levels.get(lv[0], **lv[1]).label)
def test_digital_level_gives_the_reference_words(level, case_id):
    check_digital(levels.get(level[0], **level[1]), case_id)


def test_the_random_cases_cover_what_the_suite_claims():
    """Both integrators of each cell kind, every overflow mode, open / wrapped / replicated
    boundaries, the stencil back end's layouts (accumulator fit and u-increment fit compiled in and
    out), streamed and register coefficients, int16 planes with and without the remainders of
    wider words and planes kept wider (too many wide words), int32 state buffers and the kernel's
    wider words (a state or velocity word beyond 32 bits), bundles as int16 pair dot products
    (where the CPU has them) and not; and every case moves its words (not vacuous)."""
    from cnn_array.microarch import space_variant
    from cnn_array.models import dot16
    from cnn_array.models.stencil import StencilModel
    from templates.program import grid_boundary
    seen = set()
    for cid in CASES:
        if not cid.startswith("random"):
            continue
        prog = case(cid).problem.program
        m = StencilModel(prog)
        bnd = grid_boundary(prog.nbr, prog.grid)
        seen |= {prog.integrator, prog.formats.overflow, ("cols", bnd["cols"]), ("rows", bnd["rows"]),
                 ("acc_check", m.layout[2]), ("du_check", m.layout[3]), ("streamed", space_variant(prog)),
                 ("block_scaled", prog.tap_shift != 0), ("int16", m.planes.dtype == np.int16),
                 ("remainders", m.wide[0].size > 0), ("int32 state", m.state_dtype == np.int32),
                 ("pair dots", m.pair_dots)}
        ref = reference(cid, case(cid).steps)
        start = case(cid).x0.reshape(ref.x.shape[1:])
        assert (ref.x[-1] != start).any(), f"{cid}: no word moved"
    want = {("pair dots", False), ("pair dots", True)} if dot16.available() else {("pair dots", False)}
    assert want | {"symplectic_euler", "forward_euler", "chua_yang", "fsr", "saturate", "wrap", "saturate_sym",
            ("cols", "open"), ("cols", "wrap"), ("cols", "replicate"), ("acc_check", True), ("acc_check", False),
            ("du_check", True), ("du_check", False), ("streamed", True), ("streamed", False), ("block_scaled", True),
            ("block_scaled", False), ("int16", True), ("int16", False), ("remainders", True),
            ("remainders", False), ("int32 state", True), ("int32 state", False)} <= seen, seen


RTL_CASES = ["small-2nd", "block-scaled-2nd", "family-grid", "family-grid-error_feedback", "family-grid-dither",
             "error_feedback-symplectic_euler", "error_feedback-forward_euler", "dither-symplectic_euler",
             "dither-forward_euler", "random-1st-4003-fixed"]


@pytest.mark.rtl
@pytest.mark.parametrize("case_id", RTL_CASES)
@pytest.mark.parametrize("level", RTL, ids=lambda lv: levels.get(lv[0], **lv[1]).label)
def test_rtl_gives_the_reference_words_and_cycles(level, case_id):
    check_digital(levels.get(level[0], **level[1]), case_id)


def test_the_rtl_cases_are_ones_the_rtl_runs():
    """The RTL conformance cases must not all be skipped: the RTL accepts them (given a simulator)."""
    from cnn_array import rtl_verify as rv
    for cid in RTL_CASES:
        p = case(cid).problem
        rv.check_supported(p.program, p.chip.microarch, len(p.loads) * p.n_layers)
        assert case(cid).small


class Wrapped(Level):
    """A digital level that runs ``inner``'s ``supports``, ``initial`` and ``si`` (the suite's
    wrappers change ``advance`` only)."""

    def __init__(self, inner: Level) -> None:
        super().__init__()
        self.inner = inner
        self.name, self.digital, self.has_cycles = inner.name, True, inner.has_cycles

    def supports(self, problem):
        return self.inner.supports(problem)

    def initial(self, problem, x=None, w=None) -> State:
        return self.inner.initial(problem, x, w)

    def si(self, problem, x, w):
        return self.inner.si(problem, x, w)


class HeldTicks(Wrapped):
    """The fixed level's one-call haptic tick (``Level.advance_held``) as a level: every step one
    call with the loads of that step as an (n, 3) force array (a cell listed twice takes its last
    force, as the stencil back end takes its last word), the state recorded after it."""

    def __init__(self) -> None:
        super().__init__(levels.get("fixed", backend="stencil"))
        self.name = "fixed-held"

    def advance(self, state, steps, loads=None, record=EVERY_STEP) -> Trace:
        p = state.problem
        xs, ws, evs = [], [], []
        u, v = np.zeros((p.n_cells, 3)), np.zeros((p.n_cells, 3))
        for _ in range(steps):
            f = np.zeros((p.n_cells, 3))
            if loads is not None and len(loads):
                for j, row in enumerate(loads.sample(state.steps, 1, p.h)[0]):
                    f[loads.cells[j], :p.n_layers] = row
            tr, rows, _ = self.inner.advance_held(state, 1, f, math.inf, u, v)
            assert rows == int(f.any(axis=1).sum()), "the tick loaded other rows than the force has"
            xs.append(state.x.copy())
            ws.append(state.w.copy())
            evs.append(tr.events)
        return Trace(steps, state.steps - steps + np.arange(1, steps + 1), np.array(xs),
                     np.array(ws) if p.kind == "second_order" else None, np.arange(p.n_cells), np.concatenate(evs))


class HeldTeamTicks(HeldTicks):
    """``HeldTicks`` on the split kernel whatever the net's size: a held tick then runs on the
    model's persistent team of threads (``cnn_array.models.team``), the master and its workers
    sharing the blocks and meeting at the spinning barrier."""

    def __init__(self) -> None:
        super().__init__()
        self.name = "fixed-held-team"
        self.inner.engine = lambda prog: StencilModel(prog, parallel=True)


HELD_CASES = [c for c in CASES if not c.startswith("scene-")] + ["scene-fig3-ellipsoid"]
needs_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one numba thread: no team")


@pytest.mark.parametrize("case_id", HELD_CASES)
def test_the_one_call_tick_gives_the_reference_words(case_id):
    check_digital(HeldTicks(), case_id)


@needs_threads
@pytest.mark.parametrize("case_id", HELD_CASES)
def test_the_one_call_tick_on_a_team_gives_the_reference_words(case_id):
    check_digital(HeldTeamTicks(), case_id)


# ------------------------------------------------------------------------------------ a planted fault

class OneLsbFault(Wrapped):
    """A digital level with one planted fault: one LSB added to a word, an event or a cycle count
    after step ``at`` (1-based); otherwise the wrapped level itself."""

    def __init__(self, inner: Level, at: int, what: str) -> None:
        super().__init__(inner)
        self.at, self.what = at, what

    def advance(self, state, steps, loads=None, record=EVERY_STEP) -> Trace:
        parts = []
        for _ in range(steps):
            tr = self.inner.advance(state, 1, loads, record)
            if state.steps == self.at:
                p, i = 0, int(np.flatnonzero(~state.problem.fixed)[0])
                if self.what in ("x", "w"):
                    words = state.x if self.what == "x" else state.w
                    words[p, i] += 1 if words[p, i] < 0 else -1
                    (tr.x if self.what == "x" else tr.w)[-1, p, i] = words[p, i]
                elif self.what == "events":
                    tr.events[-1] += 1
                else:
                    tr.cycles[-1] += 1
            parts.append(tr)
        return _join(parts)


@pytest.mark.parametrize("what, level", [("x", ("fixed", {"backend": "stencil"})), ("w", ("cycle", {})),
                                         ("events", ("fixed", {"backend": "stencil"})), ("cycles", ("cycle", {}))])
def test_a_planted_one_lsb_fault_fails_the_suite(what, level):
    faulty = OneLsbFault(levels.get(level[0], **level[1]), at=3, what=what)
    with pytest.raises(AssertionError, match=r"step [34]|step 3 took"):
        check_digital(faulty, "random-2nd-3000-0")
    check_digital(levels.get(level[0], **level[1]), "random-2nd-3000-0")   # and the level itself passes


@pytest.mark.parametrize("held", [HeldTicks, pytest.param(HeldTeamTicks, marks=needs_threads)])
def test_a_planted_fault_fails_the_one_call_tick(held):
    with pytest.raises(AssertionError, match=r"step [34]"):
        check_digital(OneLsbFault(held(), at=3, what="w"), "random-2nd-3000-0")


# ------------------------------------------------------------------------------------ float level

def float_oracle(c: Case) -> np.ndarray:
    """The float discrete recurrence of ``c``'s program by scipy.sparse: (steps, L, n) states."""
    prog = c.problem.program
    L, n, S = prog.n_layers, prog.n_cells, prog.nbr.shape[1]
    p, q, i, s = np.meshgrid(np.arange(L), np.arange(L), np.arange(n), np.arange(S), indexing="ij")
    ok = np.broadcast_to(prog.nbr >= 0, prog.coef_float.shape)
    C = sp.csr_matrix((prog.coef_float[ok], ((p * n + i)[ok], (q * n + prog.nbr[i, s])[ok])), shape=(L * n, L * n))
    live = np.tile(~prog.fixed, L)
    x0 = np.zeros(L * n) if c.x0 is None else to_float(c.x0.ravel(), prog.formats.state)
    if prog.kind == "first_order":
        x = x0.copy()
        out = []
        for _ in range(c.steps):
            y = np.clip(x, -1, 1) if prog.integrator == "chua_yang" else x
            new = prog.self_float.ravel() * x + C @ y + prog.bias_float.ravel()
            x = np.where(live, np.clip(new, -1, 1) if prog.integrator == "fsr" else new, x)
            out.append(x.copy())
        return np.array(out).reshape(-1, L, n)
    u = x0 * prog.u_scale
    w = (np.zeros(L * n) if c.w0 is None else to_float(c.w0.ravel(), prog.formats.vel)) * prog.u_scale
    b = np.tile(prog.input_float * prog.u_scale / prog.f_scale, L)
    out = []
    for k in range(c.steps):
        F = np.zeros((L, n))
        if c.loads is not None and len(c.loads):
            np.add.at(F.T, c.loads.cells, c.loads.sample(k, 1, prog.h)[0])
        acc = prog.self_float.ravel() * w + C @ u + b * F.ravel()
        u_new = u + (acc if prog.integrator == "symplectic_euler" else w)
        u, w = np.where(live, u_new, u), np.where(live, acc, w)
        out.append(u.copy())
    return np.array(out).reshape(-1, L, n)


@pytest.mark.parametrize("case_id", [k for k in CASES if k.startswith("random") or k == "general-mesh"])
def test_float_level_is_the_float_recurrence(case_id):
    c = case(case_id)
    lv = levels.get("float")
    prog = c.problem.program
    x = None if c.x0 is None else to_float(c.x0, prog.formats.state) * (prog.u_scale if prog.kind == "second_order" else 1)
    w = None if c.w0 is None else to_float(c.w0, prog.formats.vel) * prog.u_scale
    st = lv.initial(c.problem, x, w)
    tr = _join([lv.advance(st, k, c.loads, EVERY_STEP) for k in chunks_of(c.steps)])
    want = float_oracle(c)
    scale = max(float(np.abs(want).max()), 1e-300)
    assert np.abs(tr.x - want).max() <= 1e-9 * scale


@pytest.mark.parametrize("name", [n for n in scene_names() if load_scene(n).kind == "deformation"])
def test_float_level_converges_to_the_exact_level_on_shipped_scenes(name):
    """200 steps of the scene's dt into its load transient: the float level within 1e-2 of the exact
    level (measured 1.3e-3 fig3-ellipsoid, 6.5e-3 fig4-shoe, 5.2e-3 plane-patch), and first order
    in h (halving h halves the error: measured ratios 0.46-0.49)."""
    from cnn_array.problem import make_program
    sc = load_scene(name)
    c = case(f"scene-{name}")
    err = []
    for k in (1, 2):
        p = dataclasses.replace(c.problem, program=make_program(c.problem.template, sc, h=sc.dt / k), h=sc.dt / k)
        u = {}
        for lv in ("float", "exact"):
            level = levels.get(lv)
            s = level.initial(p)
            level.advance(s, 200 * k, p.loads)
            u[lv] = level.to_si(s)[0]
        err.append(np.linalg.norm(u["float"] - u["exact"]) / np.linalg.norm(u["exact"]))
    assert err[0] < 1e-2, f"{name}: float vs exact after 200 steps: relative L2 {err[0]:.2e}"
    assert 0.4 < err[1] / err[0] < 0.6, f"{name}: halving h took the error from {err[0]:.3e} to {err[1]:.3e}"


# ------------------------------------------------------------------------------------ exact level

def test_exact_level_is_the_ode_solution():
    """Exact level against solve_ivp (Radau) on M u'' + alpha M u' + K u = F(t), assembled here."""
    net = plane(4, 5, (0.05, 0.04), jitter=0.1, seed=4)
    t = assemble(net, MAT, "navier", fixed=range(5))
    h = 2e-4
    loads = Loads(np.array([19]), np.array([[0.05, 0.1, -0.02]]), ({"kind": "ramp", "t_ramp": 3e-3},))
    p = Problem("ode", "second_order", 3, 20, h, "symplectic_euler", template=t, damping=MAT.damping, loads=loads)
    lv = levels.get("exact")
    st = lv.initial(p)
    tr = lv.advance(st, 30, loads, levels.Record(every=10))
    free = np.tile(~t.fixed, 3)
    K = t.stiffness_matrix().toarray()[np.ix_(free, free)]       # K u = F at rest
    m = t.mass_vector()[free]
    nf = int(free.sum())

    def rhs(time, y):
        u, v = y[:nf], y[nf:]
        F = np.zeros(60)
        F[np.arange(3) * 20 + 19] = loads.force[0] * min(time / 3e-3, 1.0)
        return np.concatenate([v, (F[free] - K @ u) / m - MAT.damping * v])

    sol = solve_ivp(rhs, (0, 30 * h), np.zeros(2 * nf), method="Radau", rtol=1e-10, atol=1e-16,
                    t_eval=[10 * h, 20 * h, 30 * h])
    want = np.zeros((3, 60))
    want[:, free] = sol.y[:nf].T
    got = tr.x.reshape(3, 60)
    assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max()


# ------------------------------------------------------------------------------------ analog level

def _image_cases() -> list[str]:
    return [f"scene-{n}" for n in scene_names() if load_scene(n).kind == "image"]


@pytest.mark.parametrize("case_id", _image_cases())
def test_ideal_analog_array_is_the_exact_level(case_id):
    from cnn_array.analog import params_from_chip
    c = case(case_id)
    p = dataclasses.replace(c.problem, chip=load_chip("ace16k"), program=None)
    ideal = dataclasses.replace(params_from_chip(p.chip), weight_bits=None, bias_bits=None, gain_sigma=0.0,
                                offset_sigma=0.0, noise_rms=0.0, state_rail=math.inf, input_bits=None,
                                output_bits=None, dt_tau=0.01)
    out = {}
    for name, opts in (("analog", {"params": ideal}), ("exact", {})):
        lv = levels.get(name, **opts)
        st = lv.initial(p)
        lv.advance(st, c.steps)
        out[name] = lv.to_si(st)[0]
    scale = max(1.0, float(np.abs(out["exact"]).max()))          # propagating templates drive |x| to ~12
    assert np.abs(out["analog"] - out["exact"]).max() < 2e-3 * scale


@pytest.mark.parametrize("case_id", _image_cases())
def test_ace16k_output_signs_match_the_exact_level(case_id):
    c = case(case_id)
    p = dataclasses.replace(c.problem, chip=load_chip("ace16k"), program=None)
    y = {}
    for name in ("analog", "exact"):
        lv = levels.get(name)
        st = lv.initial(p)
        lv.advance(st, run_steps(load_scene(case_id[len("scene-"):])))
        y[name] = lv.output(st)
    agree = float(np.mean(np.sign(y["analog"]) == np.sign(y["exact"])))
    assert agree >= 0.97, f"{case_id}: ACE16k output sign agrees with the exact level on {agree:.1%} of the pixels"


# ------------------------------------------------------------------------------------ supports()

@pytest.mark.parametrize("chip", ["falcon-fpga", "ace16k", "ideal-s28"])
@pytest.mark.parametrize("scene", scene_names())
def test_every_level_runs_or_refuses_in_one_line(scene, chip):
    """Each level either accepts a shipped scene's problem on a chip or says why in one line."""
    p = scene_problem(load_scene(scene), chip)
    for name in levels.names():
        why = levels.get(name).supports(p)
        assert why is None or (isinstance(why, str) and why and "\n" not in why), (name, why)
