"""The analog array: continuous-time Chua-Yang cells with the non-idealities of a mixed-signal chip.

Cell i (time t in tau, C = R = 1), 3x3 templates applied as correlation:

    dx_i = (-x_i + sum_s A~_is y_{i+s} + g_i) dt + sigma dW_i,      y = clip(x, -1, 1),
    g_i  = sum_s B~_is u~_{i+s} + z~ + o_i,                         |x_i| <= state_rail,

with A~_is = Aq_s (1 + eps^A_is), B~_is = Bq_s (1 + eps^B_is): the taps on the coefficient-DAC grid
(``converters.coef_dac``) times each cell's multiplier gain (eps ~ N(0, gain_sigma^2)); z~ the
bias on its DAC grid; o_i ~ N(0, offset_sigma^2) the cell's offset; u~ the input image through the
input DAC; W_i independent Wiener processes with sigma = sqrt(2) noise_rms, so an isolated cell
(A = 0) has the stationary state variance sigma^2 / 2 = noise_rms^2. The output image is
clip(x(t_end), -1, 1) through the output ADC.

Integration: exponential Heun (ETDRK2, Cox & Matthews 2002) with the exact Ornstein-Uhlenbeck
increment of the leak, step h = t_end / ceil(t_end / dt_tau), F(x) = A~ y(x) + g:

    p  = e^-h x + (1 - e^-h) F(x) + noise_rms sqrt(1 - e^-2h) xi
    x' = clip(p + ((e^-h - 1 + h) / h) (F(p) - F(x)),  -rail, rail),

xi ~ N(0, 1) i.i.d. per cell and step (drawn in float32). With A = 0 (F constant) it is exact in
distribution for any h (x(t) = g + (x0 - g) e^-t plus OU noise); with coupling it is second order
in h (a kink of y or the rail costs order locally). The rail is a projection after each whole
step, so a cell held at the rail by a field pushing outwards stays there (the FSR cell). For a
linear cell with self-feedback a (centre tap only) the ODE's stationary variance is
noise_rms^2 / (1 - a); the scheme's is (1 + c2 a)^2 noise_rms^2 (1 - e^-2h) / (1 - r^2) with
r = (1 + c2 a)(e^-h + c1 a) - c2 a, c1 = 1 - e^-h, c2 = (e^-h - 1 + h) / h (5e-5 low for
a = 0.5, h = 0.05).

Randomness: a die is ``(params, seed)``. Mismatch (gains for 9 A and 9 B taps per cell, offsets) is
drawn once at construction from the first child of SeedSequence(seed); the noise of successive
runs comes from the second child, so a fresh array with the same seed repeats every run exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from cnn_array.analog.converters import coef_dac, io_convert, pick_range
from cnn_array.analog.params import AnalogParams, params_from_chip
from cnn_array.analog.timing import AnalogTiming, operation_timing
from cnn_array.halo import fill_halo
from cnn_array.models.firstorder_float import initial_state, template_arrays
from templates.datapath import Boundary

__all__ = ["AnalogArray", "AnalogOperation", "AnalogResult"]

_NOISE_BLOCK = 64          # steps of noise drawn at once (64 x 128 x 128 float32 = 4 MB)


@njit(cache=True)
def _field(x: np.ndarray, w: np.ndarray, ti: np.ndarray, tj: np.ndarray, g: np.ndarray, kind: int,
           value: float, buf: np.ndarray, out: np.ndarray) -> None:
    """out = A~ y(x) + g: the coupling and input term of every cell (y = clip(x, -1, 1))."""
    m, n = x.shape
    for i in range(m):
        for j in range(n):
            buf[i + 1, j + 1] = min(max(x[i, j], -1.0), 1.0)
    fill_halo(buf, m, n, kind, kind, value)
    out[:, :] = g
    for t in range(ti.shape[0]):
        a, b = ti[t], tj[t]
        for i in range(m):
            for j in range(n):
                out[i, j] += w[t, i, j] * buf[i + a, j + b]


@njit(cache=True)
def _advance(x: np.ndarray, field: tuple, noise: np.ndarray, steps: int, h: float, nscale: float, rail: float,
             boundary: tuple, buf: np.ndarray, scratch: tuple) -> None:
    """Advance x in place by ``steps`` exponential-Heun steps of h tau (module docstring).

    field = (w, ti, tj, g): w (T, m, n) per-cell weights of the T active A taps at offsets
    (ti - 1, tj - 1), g the input and bias term; boundary = (Boundary code, value); noise
    (steps, m, n) float32 unit normals, read only when nscale > 0; buf and scratch = (f0, xp, f1).
    """
    w, ti, tj, g = field
    kind, value = boundary
    f0, xp, f1 = scratch
    m, n = x.shape
    c1 = -np.expm1(-h)                 # 1 - e^-h
    c2 = (h - c1) / h                  # (e^-h - 1 + h) / h
    coupled = ti.shape[0] > 0
    if coupled:
        _field(x, w, ti, tj, g, kind, value, buf, f0)
    else:
        f0[:, :] = g
    for k in range(steps):
        for i in range(m):
            for j in range(n):
                v = x[i, j] + c1 * (f0[i, j] - x[i, j])     # = e^-h x + c1 F, exact at rest
                if nscale > 0.0:
                    v += nscale * noise[k, i, j]
                xp[i, j] = v        # unclipped: F reads only y = clip(x, -1, 1), rail >= 1
        if not coupled:
            for i in range(m):
                for j in range(n):
                    x[i, j] = min(max(xp[i, j], -rail), rail)
            continue
        _field(xp, w, ti, tj, g, kind, value, buf, f1)
        for i in range(m):
            for j in range(n):
                v = xp[i, j] + c2 * (f1[i, j] - f0[i, j])
                x[i, j] = min(max(v, -rail), rail)
        _field(x, w, ti, tj, g, kind, value, buf, f0)


@dataclass(frozen=True)
class AnalogResult:
    """One operation of the array: output image, analog state, timing and what was programmed."""

    y: np.ndarray              # (M, N) output image after the ADC, in [-1, 1]
    x: np.ndarray              # (M, N) analog state at t_end (before the ADC)
    timing: AnalogTiming       # seconds per stage
    steps: int                 # internal integration steps
    dt_tau: float              # internal step, tau
    program: dict              # the template on the DAC grids: A, B, z, ranges, saturated taps

    @property
    def latency_s(self) -> float:
        """Total latency of the operation (s): the sum of the timing stages."""
        return self.timing.latency_s


def _as_params(chip_or_params: Any) -> AnalogParams:
    if isinstance(chip_or_params, AnalogParams):
        return chip_or_params
    if isinstance(chip_or_params, (str, Path)):
        from cnn_array.chips import load_chip
        chip_or_params = load_chip(chip_or_params)
    return params_from_chip(chip_or_params)


def _pad(a: np.ndarray, kind: str, value: float) -> np.ndarray:
    if kind == "fixed":
        return np.pad(a, 1, mode="constant", constant_values=value)
    return np.pad(a, 1, mode="edge" if kind == "zeroflux" else "wrap")


class AnalogArray:
    """One die of an analog CNN array: ``AnalogArray(chip_or_params, seed)``.

    ``chip_or_params``: an ``AnalogParams``, a loaded analog ``Chip``, or a chip name / YAML path;
    ``seed`` (default: the YAML's) fixes the die's mismatch and its noise sequence; ``mismatch``
    (gain (2, 9, rows, cols), offset (rows, cols)) gives the die's mismatch instead of drawing it.
    """

    def __init__(self, chip_or_params: Any, seed: int | None = None,
                 mismatch: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        p = _as_params(chip_or_params)
        self.params = p
        self.seed = p.seed if seed is None else int(seed)
        mis, noise = np.random.SeedSequence(self.seed).spawn(2)
        if mismatch is None:
            rng = np.random.default_rng(mis)
            self.gain = 1.0 + p.gain_sigma * rng.standard_normal((2, 9, p.rows, p.cols))
            self.offset = p.offset_sigma * rng.standard_normal((p.rows, p.cols))
        else:                               # a given die map (gain, offset), e.g. another die's
            self.gain, self.offset = (np.asarray(a, dtype=np.float64) for a in mismatch)
            if self.gain.shape != (2, 9, p.rows, p.cols) or self.offset.shape != (p.rows, p.cols):
                raise ValueError(f"mismatch: expected gains (2, 9, {p.rows}, {p.cols}) and offsets ({p.rows}, {p.cols}), "
                                 f"got {self.gain.shape} and {self.offset.shape}")
        self._noise = np.random.default_rng(noise)

    def program(self, card: Any) -> dict:
        """The template of ``card`` on the DAC grids (no per-cell mismatch): A, B, z and report."""
        p = self.params
        a, b, z, _, _ = template_arrays(card)
        if a.shape != (3, 3):
            raise ValueError(f"analog chip {p.name}: only 3x3 templates are wired, got {a.shape}")
        w_range = pick_range(max(np.abs(a).max(), np.abs(b).max()), p.weight_ranges)
        b_range = pick_range(abs(z), p.bias_ranges)
        aq, sa = coef_dac(a, p.weight_bits, w_range)
        bq, sb = coef_dac(b, p.weight_bits, w_range)
        zq, sz = coef_dac(np.array([z]), p.bias_bits, b_range)
        err = np.abs(np.concatenate([(aq - a).ravel(), (bq - b).ravel(), zq - z]))
        return {"A": aq, "B": bq, "z": float(zq[0]), "weight_range": w_range, "bias_range": b_range,
                "saturated": sa + sb + sz, "coef_max_abs_error": float(err.max()),
                "coefficients": int(np.count_nonzero(aq) + np.count_nonzero(bq) + (zq[0] != 0))}

    def prepare(self, card: Any, u: np.ndarray | None = None, x0: np.ndarray | None = None,
                image: np.ndarray | None = None) -> AnalogOperation:
        """Program ``card`` (a Card, or anything with A, B, z, boundary_kind, boundary_value) and
        load the initial state: the operation up to the start of the transient (``settle``).

        ``u``: input image (M, N) in [-1, 1] (needed when B != 0); ``x0``: initial state (default:
        the card's convention, ``image`` being its second image; zero for a bare template), loaded
        through the input DAC. M <= rows and N <= cols: a smaller image uses the top-left cells.
        """
        p = self.params
        prog = self.program(card)
        _, _, _, kind, bval = template_arrays(card)
        uses_u = bool(np.any(prog["B"]))
        if x0 is not None:
            init, x = "image", io_convert(x0, p.input_bits)
        elif hasattr(card, "initial"):
            init = card.initial
            x = initial_state(card, u, image)
            if init in ("input", "image"):
                x = io_convert(x, p.input_bits)
        else:
            if u is None:
                raise ValueError("x0: a bare template needs x0 or u for the array shape")
            init, x = "zero", np.zeros(np.shape(u))
        if x.ndim != 2 or not np.all(np.isfinite(x)):
            raise ValueError(f"x0: expected a finite 2-D array, got shape {x.shape}")
        m, n = x.shape
        if m > p.rows or n > p.cols:
            raise ValueError(f"image {m} x {n} does not fit the {p.rows} x {p.cols} array of "
                             f"{p.name}; run it window by window (cnn_array.analog.tiling.TiledArray, as the "
                             "analog level does) or use a smaller image")
        x = np.clip(x, -p.state_rail, p.state_rail)
        g = np.full((m, n), prog["z"]) + self.offset[:m, :n]
        if uses_u:
            if u is None:
                raise ValueError("u: the template has a non-zero B, so an input image is needed")
            u = np.asarray(u, dtype=np.float64)
            if u.shape != (m, n):
                raise ValueError(f"u: expected shape {(m, n)}, got {u.shape}")
            ub = _pad(io_convert(u, p.input_bits), kind, bval)
            for s in np.flatnonzero(prog["B"].ravel()):
                i, j = divmod(int(s), 3)
                g += prog["B"][i, j] * self.gain[1, s, :m, :n] * ub[i:i + m, j:j + n]
        active = np.flatnonzero(prog["A"].ravel())          # zero taps have no path
        w = np.ascontiguousarray(prog["A"].ravel()[active, None, None] * self.gain[0, active, :m, :n])
        return AnalogOperation(x=x, g=g, w=w, ti=(active // 3).astype(np.int64), tj=(active % 3).astype(np.int64),
                               boundary=int(Boundary.of(kind)), boundary_value=float(bval), program=prog,
                               init=init, uses_u=uses_u)

    def settle(self, op: AnalogOperation, t_tau: float, dt_tau: float | None = None) -> None:
        """Let the operation's transient run for ``t_tau`` tau (in place on ``op.x``), in internal
        steps of at most ``dt_tau`` (default: the chip's) tau, noise drawn from the die's stream."""
        p = self.params
        if not (math.isfinite(t_tau) and t_tau > 0):
            raise ValueError(f"t_end: expected a positive time in tau, got {t_tau!r} (pass t_end=...)")
        dt = p.dt_tau if dt_tau is None else float(dt_tau)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt_tau: expected a positive step in tau, got {dt!r}")
        x = op.x
        m, n = x.shape
        steps = max(1, math.ceil(t_tau / dt - 1e-9))
        h = t_tau / steps
        nscale = p.noise_rms * math.sqrt(-math.expm1(-2.0 * h))
        buf = np.empty((m + 2, n + 2))
        scratch = (np.empty((m, n)), np.empty((m, n)), np.empty((m, n)))
        done = 0
        dummy = np.zeros((1, 1, 1), np.float32)
        while done < steps:
            k = min(_NOISE_BLOCK, steps - done) if nscale > 0 else steps
            noise = self._noise.standard_normal((k, m, n), np.float32) if nscale > 0 else dummy
            _advance(x, (op.w, op.ti, op.tj, op.g), noise, k, h, nscale, p.state_rail,
                     (op.boundary, op.boundary_value), buf, scratch)
            done += k
        op.steps += steps
        op.t_tau += t_tau
        op.dt_tau = h

    def read(self, op: AnalogOperation) -> np.ndarray:
        """The output image: y = clip(x, -1, 1) through the output ADC, (M, N) in [-1, 1]."""
        return io_convert(np.clip(op.x, -1.0, 1.0), self.params.output_bits)

    def timing(self, op: AnalogOperation) -> AnalogTiming:
        """Seconds per stage of the operation so far (load, program, settle, read)."""
        return operation_timing(self.params, op.x.size, op.program["coefficients"], op.uses_u, op.init, op.t_tau)

    def run(self, card: Any, u: np.ndarray | None = None, x0: np.ndarray | None = None,
            t_end: float | None = None, image: np.ndarray | None = None,
            dt_tau: float | None = None) -> AnalogResult:
        """Run ``card`` once: ``prepare``, ``settle`` for ``t_end`` tau (default card.t_end) in
        steps of ``dt_tau``, ``read``."""
        op = self.prepare(card, u, x0, image)
        self.settle(op, float(getattr(card, "t_end", 0.0) if t_end is None else t_end), dt_tau)
        return AnalogResult(y=self.read(op), x=op.x, timing=self.timing(op), steps=op.steps, dt_tau=op.dt_tau,
                            program=op.program)


@dataclass
class AnalogOperation:
    """An operation of the array in progress: the state and everything its transient needs.

    x (M, N) analog state; g (M, N) input and bias term; w (T, M, N) per-cell weights of the T
    active A taps at offsets (ti - 1, tj - 1); the boundary code (``Boundary``) and value; the
    template on the DAC grids; how the state was loaded; internal steps, time (tau) and last step.
    """

    x: np.ndarray
    g: np.ndarray
    w: np.ndarray
    ti: np.ndarray
    tj: np.ndarray
    boundary: int
    boundary_value: float
    program: dict
    init: str
    uses_u: bool
    steps: int = 0
    t_tau: float = 0.0
    dt_tau: float = 0.0
