"""An image template end to end, against the way Python CNN simulators commonly run one.

The baseline integrates the continuous Chua-Yang cell equation

    dx/dt = -x + A (*) y + B (*) u + z,    y = (|x + 1| - |x - 1|) / 2,

time in tau, as PyCNN does (github.com/ankitaggarwal011/PyCNN, ``pycnn.py``: ``scipy.integrate.odeint``
at its default tolerances on the flattened state, ``scipy.signal.convolve2d(..., "same")`` for the
template sums, B (*) u computed once), from the card's initial state to its t_end. Two changes
from PyCNN, both to make the outputs comparable: the kernels are flipped (the cards are
correlations; EDGE is symmetric, so this changes nothing for it) and ``boundary="symm"`` repeats the
edge pixel, which is the card's zero-flux boundary (PyCNN pads with zeros). ``mxstep`` is raised to
10000 so that the integration reaches t_end (PyCNN's 1000 can stop short, with the warning
filtered out). Beside it, ``solve_ivp`` RK45 at its looser defaults (rtol 1e-3) for scale.
Ours is ``cnn_array.run_template`` (the whole call a user makes: scene, chip program, the level's
checks, the run, the output image) in fixed point on falcon-fpga and in float. It returns the image
only, so the chip's tile plan (cycles and transfers, which a report holds) is not made: the words of
a space-invariant program do not depend on it (docs/tiling.md).

Both must settle to the same binary output: pixels are compared as signs; the interior (one pixel
in from the border) must agree exactly and the border count of differences is reported. Times are
warm medians (each call once before timing); the speedup is the baseline's time over ours, measured
side by side in this run.
"""
from __future__ import annotations

import time

import numpy as np

from .common import Results, median_time

NAME = "e2e"


def _rhs(card, image: np.ndarray):
    """(the right-hand side f(x) of the cell equation on the flattened state, x0)."""
    from scipy.signal import convolve2d
    if card.boundary_kind != "zeroflux":
        raise ValueError(f"{card.name}: the baseline implements the zero-flux boundary only")
    if card.initial not in ("input", "zero", "value"):
        raise ValueError(f"{card.name}: the baseline starts from input, zero or value, not {card.initial}")
    A, B = card.A[::-1, ::-1], card.B[::-1, ::-1]            # correlation as a convolution
    bu = convolve2d(image, B, mode="same", boundary="symm") + card.z
    shape = image.shape

    def f(x):
        X = x.reshape(shape)
        Y = 0.5 * (np.abs(X + 1.0) - np.abs(X - 1.0))
        return (-X + convolve2d(Y, A, mode="same", boundary="symm") + bu).ravel()

    x0 = image.ravel().copy() if card.initial == "input" else np.full(image.size, card.initial_value)
    return f, x0


def scipy_ode(card, image: np.ndarray) -> np.ndarray:
    """Output image (M, N) in [-1, 1] of ``card`` on ``image`` at t_end by ``odeint`` (PyCNN's way)."""
    from scipy.integrate import odeint
    f, x0 = _rhs(card, image)
    x = odeint(lambda x, _t: f(x), x0, [0.0, card.t_end], mxstep=10000)[-1]
    return np.clip(x.reshape(image.shape), -1.0, 1.0)


def scipy_rk45(card, image: np.ndarray) -> np.ndarray:
    """The same by ``solve_ivp`` RK45 at its default tolerances."""
    from scipy.integrate import solve_ivp
    f, x0 = _rhs(card, image)
    sol = solve_ivp(lambda _t, x: f(x), (0.0, card.t_end), x0, method="RK45", t_eval=[card.t_end])
    if not sol.success:
        raise RuntimeError(f"solve_ivp: {sol.message}")
    return np.clip(sol.y[:, -1].reshape(image.shape), -1.0, 1.0)


def _time_once(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run(quick: bool = False) -> Results:
    import cnn_array
    from cnn_array import library
    from cnn_array.patterns import make
    res = Results(NAME)
    card = library.load("EDGE")
    sizes = (("edge256", 256),) if quick else (("edge256", 256), ("edge1024", 1024))
    for key, side in sizes:
        img = make("shapes", side, side)
        reps = 3 if side <= 256 else 1
        ref = scipy_ode(card, img)                                # the reference output
        t_ref = np.median([_time_once(lambda: scipy_ode(card, img)) for _ in range(reps)])  # noqa: B023
        res.add(f"scipy_ode_s.{key}", t_ref, "s", f"odeint + convolve2d (PyCNN), {side} x {side}, to t = {card.t_end} tau")
        rk = scipy_rk45(card, img)
        t_rk = np.median([_time_once(lambda: scipy_rk45(card, img)) for _ in range(reps)])  # noqa: B023
        res.add(f"scipy_rk45_s.{key}", t_rk, "s", "solve_ivp RK45 at rtol 1e-3, for scale")
        if (np.sign(rk) != np.sign(ref))[1:-1, 1:-1].any():
            raise RuntimeError(f"{key}: the two scipy integrations disagree in the interior")
        for model in ("fixed", "float"):
            out = cnn_array.run_template("EDGE", img, model=model)      # warm
            t = median_time(lambda: cnn_array.run_template("EDGE", img, model=model), repeat=5)  # noqa: B023
            diff = np.sign(out) != np.sign(ref)
            inner = int(diff[1:-1, 1:-1].sum())
            border = int(diff.sum()) - inner
            if inner:
                raise RuntimeError(f"{key} {model}: {inner} interior pixels differ from the scipy baseline")
            tag = "" if model == "fixed" else "float."
            res.add(f"{tag}run_template_s.{key}", t, "s", f"cnn_array.run_template, {model}")
            res.add(f"{tag}speedup_vs_scipy_ode.{key}", t_ref / t, "x", "over odeint (target >= 100)")
            res.add(f"{tag}speedup_vs_scipy_rk45.{key}", t_rk / t, "x", "over solve_ivp RK45")
            res.add(f"{tag}border_pixels_differ.{key}", border, "", "interior: 0 (checked)")
    return res
