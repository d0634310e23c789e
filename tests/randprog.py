"""Seeded random chip programs for the model-equivalence tests (test_cycle_model, test_stencil).

Every generator takes a ``numpy.random.Generator`` and draws from it in a fixed order, so a seed
names one program. The programs cover what the functional models must agree on: random word
formats (state 8-24 bits, optional velocity format, accumulators from one product up to 9 bits
wider, block-scaled taps for even state widths), rounding/overflow modes per cell kind (``MODES``, incl. wrap and saturate_sym), both
second-order integrators on planes (open boundary, jittered nodes) and ellipsoids (wrapped
columns) with random fixed cells, and first-order cards on random images.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from cnn_array import library
from cnn_array.models.firstorder_float import initial_state
from cnn_array.microarch import MicroArch
from cnn_array.patterns import make
from cnn_array.stability import omega_max, stable_step
from fixedpoint import Format, quantize
from templates.material import Material
from templates.nets import ellipsoid, plane
from templates.program import ChipFormats, Program, program, program_card
from templates.template import Template, assemble

MAT = Material.from_dict(dict(E=1.0e4, nu=0.3, thickness=2.0e-3, areal_density=2.0, damping=40.0))
# a few (rounding, overflow, acc_overflow) sets per cell kind: each is one functional-model compile
MODES = {"symplectic_euler": [("half_even", "saturate", "saturate"), ("half_up", "saturate", "saturate"),
                              ("floor", "wrap", "wrap")],
         "forward_euler": [("half_away", "saturate_sym", "saturate")],
         "chua_yang": [("half_even", "saturate", "saturate"), ("toward_zero", "wrap", "saturate")],
         "fsr": [("half_down", "saturate", "wrap")]}


def random_formats(rng: np.random.Generator, modes: tuple[str, str, str]) -> ChipFormats:
    """Random signed formats: state and coef 8-24 bits, velocity 40% the state format, acc >= one product."""
    sb = int(rng.integers(8, 25))
    state = Format(sb, sb - int(rng.integers(3, 6)))
    cb = int(rng.integers(8, 25))
    coef = Format(cb, cb - 2)
    vel = None if rng.random() < 0.4 else Format(int(rng.integers(8, 25)), state.frac_bits + int(rng.integers(0, 6)))
    vb = (vel or state).word_bits
    need = cb + max(sb, vb) - 1
    r, o, a = modes
    return ChipFormats("random", state, coef, min(62, need + int(rng.integers(0, 10))), vel, rounding=r, overflow=o,
                       acc_overflow=a, tap_scaling="auto" if sb % 2 == 0 else "none")   # no extra draw


def random_deformation(rng: np.random.Generator, rows: int, cols: int, layers: int = 3,
                       ellipsoid_net: bool = False) -> Program:
    """A second-order program on a rows x cols grid net (plane or ellipsoid; ``ellipsoid_net``: an
    ellipsoid, whose curved cells couple all three layers), step 0.3-0.9 of stable."""
    integ = str(rng.choice(["symplectic_euler", "forward_euler"]))
    modes = MODES[integ][int(rng.integers(len(MODES[integ])))]
    t, h = _random_template(rng, rows, cols, layers, integ, ellipsoid_net)
    return program(t, random_formats(rng, modes), h, integ, u_max=1e-3, f_max=0.2)


def random_net_program(rng: np.random.Generator, rows: int, cols: int, chip: ChipFormats, integ: str,
                       layers: int = 3) -> Program:
    """A second-order program of a random net, fixed cells and step, in the given arithmetic and integrator."""
    t, h = _random_template(rng, rows, cols, layers, integ)
    return program(t, chip, h, integ, u_max=1e-3, f_max=0.2)


def _random_template(rng: np.random.Generator, rows: int, cols: int, layers: int,
                     integ: str, ellipsoid_net: bool = False) -> tuple[Template, float]:
    """(template, step h in s): a plane (open) or ellipsoid (wrapped columns), up to a third of it fixed."""
    if ellipsoid_net or (rng.random() < 0.5 and layers == 3):
        net = ellipsoid(rows, cols)
    else:
        net = plane(rows, cols, (0.05, 0.04), jitter=float(rng.uniform(0, 0.2)), seed=int(rng.integers(99)),
                    dim=layers)
    n = rows * cols
    fixed = rng.choice(n, size=int(rng.integers(0, n // 3 + 1)), replace=False)
    t = assemble(net, MAT, "navier", fixed=fixed)
    if integ == "forward_euler":
        mat = dataclasses.replace(MAT, damping=2000.0)          # forward Euler needs strong damping
        t = assemble(net, mat, "navier", fixed=fixed)
        h = 0.7 * stable_step(omega_max(t), mat.damping, integ)
    else:
        h = float(rng.uniform(0.3, 0.9)) * stable_step(omega_max(t), MAT.damping, integ)
    return t, h


def random_loads(rng: np.random.Generator, prog: Program, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """0-2 loaded cells (repeats allowed) and their raw input words (steps, n_loads, L), piecewise constant."""
    n_loads = int(rng.integers(0, 3))
    cells = rng.choice(prog.n_cells, size=n_loads, replace=True).astype(np.int64)
    half = prog.formats.state.max_raw // 2
    words = np.zeros((steps, n_loads, prog.n_layers), np.int64)
    level = rng.integers(-half, half + 1, size=(n_loads, prog.n_layers))
    for k in range(steps):
        if rng.random() < 0.3:
            level = rng.integers(-half, half + 1, size=(n_loads, prog.n_layers))
        words[k] = level
    return cells, words


def random_state(rng: np.random.Generator, prog: Program) -> tuple[np.ndarray, np.ndarray]:
    """Random raw (x, w) words (L, n) within a quarter of the state and an eighth of the velocity range."""
    f = prog.formats
    L, n = prog.n_layers, prog.n_cells
    x0 = rng.integers(f.state.min_raw // 4, f.state.max_raw // 4 + 1, size=(L, n))
    w0 = rng.integers(f.vel.min_raw // 8, f.vel.max_raw // 8 + 1, size=(L, n))
    return x0, w0


def random_first_order(rng: np.random.Generator, rows: int, cols: int,
                       boundary: str | None = None) -> tuple[Program, np.ndarray]:
    """A random library card on a random rows x cols image and its initial state words.

    ``boundary`` ("fixed", "zeroflux", "periodic") replaces the card's own boundary kind; the
    draws from ``rng`` are the same either way.
    """
    integ = str(rng.choice(["chua_yang", "fsr"]))
    modes = MODES[integ][int(rng.integers(len(MODES[integ])))]
    card = library.load(str(rng.choice(library.names())))
    if boundary is not None:
        card = dataclasses.replace(card, boundary_kind=boundary)
    img = make("random", rows, cols, int(rng.integers(99)))
    fmt = random_formats(rng, modes)
    prog = program_card(card, img, fmt, integrator=integ)
    x0 = quantize(initial_state(card, img, img).ravel(), fmt.state)
    return prog, x0


def random_microarch(rng: np.random.Generator, cols: int) -> MicroArch:
    """A random micro-architecture for a grid of ``cols`` columns (P up to cols + 2, K up to 10)."""
    K = int(rng.integers(1, 11))
    need = 5 + (math.ceil(math.log2(K)) if K > 1 else 0)
    return MicroArch(clock_hz=float(rng.choice([1e8, 2e8, 1e9])), pes=int(rng.integers(1, cols + 3)),
                     multipliers_per_pe=K, template_words_per_cycle=int(rng.integers(1, 11)),
                     pipeline_depth=need + int(rng.integers(0, 4)), barrier_cycles=int(rng.integers(0, 4)),
                     halo_words_per_cycle=int(rng.integers(1, 5)), bus_latency_cycles=int(rng.integers(0, 7)),
                     bus_words_per_cycle=float(rng.choice([0.25, 0.5, 1.0, 2.0, 3.0])))
