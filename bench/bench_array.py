"""Fixed-point array step against a scipy.sparse float64 step and against the machine's limits.

Three sizes: the 400-point Fig. 3 scene, a 128 x 128 x 3 ellipsoid net (space-variant, 63 tap
planes) and a 512 x 512 image template (EDGE, space-invariant). Our step is the bit-exact stencil
model (rows split over the machine's cores from 4096 cells up, serial below); the baseline is the
same folded step in float64 with scipy.sparse (CSR SpMV plus vector updates).

The machine's limits are measured in the same run, with as many threads as our step uses: streaming
bandwidth (a numba copy over buffers as large as the step's working set, so data that fits a cache
is timed at that cache's speed; a 64 MB copy is reported beside it for DRAM) and the multiply-
accumulate peak (float64 DGEMM through numpy's BLAS, 512 x 512, which runs close to the FMA units'
peak, on one core, times the step's threads). ``cnnchip bench`` holds numpy's BLAS to one thread:
OpenBLAS's worker threads spin for about 0.1 s after each call (its default thread timeout, 2**28
cycles) and took the second core from the split step timed after the DGEMM of each round
(docs/performance.md, "What the array bench's slow phases were"). The fraction of the limit is the
roofline time max(bytes / bandwidth, MACs / peak) over the measured step time. The step, scipy's
step and both limits run in turn, round after round (``common.interleaved``), and each ratio is the
median of its per-round ratios: on this shared host one workload timed after another can land in a
phase twice as fast or slow, and a ratio across phases says more about the host than the code. The
fraction against the whole run's best limits is reported beside it (``fraction_of_best_limit``), and
the byte bound alone (``fraction_of_byte_limit``): where the bundles run as int16 pair dot products
(``cnn_array.models.dot16``) their arithmetic is not bound by the DGEMM rate, and the bytes are the
ceiling no instruction set moves. Beside them, how the threads scale on an FMA-bound and on a
latency-bound loop: on a host whose vCPUs are hyperthreads of one core the first is about 1, and the
step (bound by arithmetic) cannot scale with the threads either (docs/performance.md).
"""
from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
import scipy.sparse as sp
from numba import njit, prange

from .common import Results, best_time, cpu_hog, interleaved, median_time

NAME = "array"


@njit(cache=True, parallel=True)
def _copy(a, b):
    for i in prange(a.size):
        b[i] = a[i]


def _copy_timer(nbytes: int, threads: int) -> tuple[Callable[[], None], int]:
    """A streaming copy over a working set of ``nbytes`` on ``threads`` threads, and the bytes it
    moves (read + written) per call."""
    n = max(nbytes // 16, 1024)                   # two float64 buffers of n words
    a = np.ones(n)
    b = np.empty_like(a)

    def copy() -> None:
        old = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            _copy(a, b)
        finally:
            numba.set_num_threads(old)
    return copy, 2 * a.nbytes


def bandwidth(nbytes: int, threads: int) -> float:
    """Streaming copy rate (bytes read + written per s) over a working set of ``nbytes``: the
    best of 15 samples (``best_time``)."""
    copy, moved = _copy_timer(nbytes, threads)
    return moved / best_time(copy, repeat=15, min_time=0.01)


@njit(cache=True, parallel=True, fastmath={"contract"})
def _fma_rows(a, b, c, reps):
    for t in prange(a.shape[0]):            # one row per thread: a vectorised multiply-add over L1
        x, y, z = a[t], b[t], c[t]
        for _ in range(reps):
            for i in range(x.size):
                z[i] = z[i] * 0.999 + x[i] * y[i]


@njit(cache=True, parallel=True)
def _chain_rows(out, reps):
    for t in prange(out.size):              # one row per thread: a chain of dependent adds
        s = 0.0
        for r in range(reps):
            s = s * 0.999999 + r
        out[t] = s


def thread_scaling(threads: int, quick: bool) -> tuple[float, float]:
    """How much faster ``threads`` rows of work run on ``threads`` threads than on one: (an
    FMA-throughput-bound loop, a latency-bound loop). Independent cores give about ``threads``
    for both; hyperthreads of one core give about 1 for the first (they share its FMA units) and
    about ``threads`` for the second."""
    a = np.random.default_rng(1).random((threads, 1024))
    b, c = a.copy(), np.zeros_like(a)
    out = np.zeros(threads)
    reps = 5000 if quick else 40000
    old = numba.get_num_threads()
    times = {}
    try:
        for th in (1, threads):
            numba.set_num_threads(th)
            times[th] = (median_time(lambda: _fma_rows(a, b, c, reps), repeat=5),
                         median_time(lambda: _chain_rows(out, reps * 256), repeat=5))
    finally:
        numba.set_num_threads(old)
    return times[1][0] / times[threads][0], times[1][1] / times[threads][1]


def _dgemm_timer(quick: bool) -> tuple[Callable[[], None], int]:
    """A float64 DGEMM through numpy's BLAS (512 x 512; 256 quick) and its multiply-accumulates
    per call (on one core: ``cnnchip bench`` holds BLAS to one thread)."""
    n = 256 if quick else 512
    a = np.random.default_rng(0).standard_normal((n, n))
    b = a.T.copy()
    c = np.empty_like(a)
    return lambda: np.matmul(a, b, out=c), n ** 3


def _deformation_case(rows: int, cols: int):
    """An ellipsoid net hung from its top rings, programmed at half its stable step (as ``cnnchip
    run`` would accept it: a step above the stability bound saturates taps and is refused)."""
    from cnn_array.chips import load_chip
    from cnn_array.stability import omega_max, stable_step
    from templates.material import Material
    from templates.nets import ellipsoid
    from templates.program import program
    from templates.template import assemble
    net = ellipsoid(rows, cols)
    mat = Material(E=1e4, nu=0.3, thickness=2e-3, areal_density=2.0, damping=40.0)
    t = assemble(net, mat, "navier", fixed=range(2 * cols))
    h = 0.5 * stable_step(omega_max(t), mat.damping, "symplectic_euler")
    return t, program(t, load_chip("falcon-fpga").formats, h, u_max=1e-2, f_max=1.0)


def _scipy_step(prog, t=None):
    """Closure doing one float64 step of ``prog``'s folded operator with scipy.sparse."""
    from cnn_array.models.fixed import build_taps
    L, n = prog.n_layers, prog.n_cells
    taps = build_taps(prog.nbr, prog.coef_float, pruned=True)
    rows = np.repeat(np.arange(L * n), np.diff(taps.indptr))
    A = sp.csr_matrix((taps.coef, (rows, taps.src)), shape=(L * n, L * n))
    d = prog.self_float.ravel()
    rng = np.random.default_rng(0)
    st = {"u": rng.standard_normal(L * n), "w": np.zeros(L * n)}
    b = np.tile(prog.input_float, L)
    F = np.zeros(L * n)
    g = prog.bias_float.ravel()
    if prog.kind == "second_order":
        def step():
            st["w"] = d * st["w"] + A @ st["u"] + b * F
            st["u"] = st["u"] + st["w"]
    else:
        def step():
            st["u"] = d * st["u"] + A @ np.clip(st["u"], -1, 1) + g
    return step, A.nnz


def run(quick: bool = False) -> Results:
    from cnn_array import library
    from cnn_array.models.stencil import StencilModel
    from cnn_array.patterns import make
    from cnn_array.problem import build_template, make_program
    from cnn_array.scene import load_scene
    from cnn_array.chips import load_chip
    from fixedpoint import quantize
    from templates.program import program_card
    res = Results(NAME)
    cores = numba.get_num_threads()
    gemm, gemm_macs = _dgemm_timer(quick)
    peak = gemm_macs / best_time(gemm, repeat=15, min_time=0.02)          # one core's
    res.add("limit.mac_per_s", peak * cores, "MAC/s", f"float64 DGEMM on one core x {cores} cores")
    res.add("limit.dram_bandwidth_Bps", bandwidth(64 << 20, cores), "B/s", f"64 MB copy, {cores} threads")
    fma_x, chain_x = thread_scaling(cores, quick)
    res.add("limit.fma_thread_scaling", fma_x, "x", f"an FMA-bound loop on {cores} threads over 1 (about 1: the "
            "threads share one core's arithmetic, as hyperthreads do)")
    res.add("limit.latency_thread_scaling", chain_x, "x", f"a dependent-add loop on {cores} threads over 1")
    sc = load_scene("fig3-ellipsoid")
    cases = [("400", make_program(build_template(sc), sc))]
    cases.append(("128x128x3", _deformation_case(48, 48)[1] if quick else _deformation_case(128, 128)[1]))
    img = make("shapes", 128, 128) if quick else make("shapes", 512, 512)
    cases.append(("512x512", program_card(library.load("EDGE"), img, load_chip("falcon-fpga").formats)))
    for key, prog in cases:
        m = StencilModel(prog)
        x0 = quantize(img.ravel(), prog.formats.state) if prog.kind == "first_order" else None
        st = m.initial(x0)
        # a call runs many steps, as a run does: the per-call set-up (state words into the padded
        # layout and back) is timed on its own
        steps = 100 if prog.n_cells > 10000 else 500
        t_call = median_time(lambda: m.advance(st, 0), repeat=7, min_time=0.01)  # noqa: B023
        step, nnz = _scipy_step(prog)
        threads = cores if m.parallel else 1
        traffic = m.bytes_per_step()
        copy, moved = _copy_timer(traffic, threads)
        # ours, scipy's step and the machine's limits in turn, round after round: each ratio is
        # taken within a round (one phase of the host), then the median over the rounds; 9 rounds
        # of 3 calls (~6 s at 128x128x3) outlast the host's slow phases
        per = interleaved({"ours": (lambda: m.advance(st, steps), 3, 0.0, "median"),  # noqa: B023
                           "scipy": (step, 3, 0.02, "median"),
                           "gemm": (gemm, 3, 0.01, "best"),
                           "copy": (copy, 3, 0.01, "best")}, 3 if quick else 9)
        t_r = np.array(per["ours"]) / steps
        sp_r = np.array(per["scipy"])
        bw_r = moved / np.array(per["copy"])
        gemm_r = gemm_macs / np.array(per["gemm"]) * threads    # MAC/s on the step's cores
        roof_r = np.maximum(traffic / bw_r, m.macs_per_step() / gemm_r)
        t_ours = float(np.median(t_r))
        # the same against the best limits of the whole run (a ceiling no round beat)
        roof_best = max(traffic / bw_r.max(), m.macs_per_step() / max(peak * threads, gemm_r.max()))
        ran = f", threads auto: ran {m.choice.summary()['kernel']}" if m.choice else ""
        res.add(f"step_s.{key}", t_ours, "s", f"fixed point, {prog.n_cells} cells x {prog.n_layers} layers, "
                f"{threads} thread(s){ran}")
        res.add(f"call_overhead_s.{key}", t_call, "s", "advance() set-up and tear-down, not in step_s")
        res.add(f"scipy_sparse_step_s.{key}", float(np.median(sp_r)), "s", f"float64 CSR, {nnz} nnz")
        speedup = sp_r / t_r
        res.add(f"speedup_vs_scipy_sparse.{key}", float(np.median(speedup)), "x",
                f"median of {speedup.size} interleaved rounds ({speedup.min():.3g}-{speedup.max():.3g}); target >= 10 "
                "at 128x128x3")
        res.add(f"bytes_per_step.{key}", traffic, "B", f"planes {m.planes.dtype}, state {m.state_dtype}")
        res.add(f"bandwidth_Bps.{key}", float(bw_r.max()), "B/s", f"copy over the same working set, {threads} thread(s), "
                "best round")
        frac = roof_r / t_r
        res.add(f"fraction_of_limit.{key}", float(np.median(frac)), "",
                f"roofline time / step time, median of {frac.size} interleaved rounds ({frac.min():.3g}-{frac.max():.3g}), "
                "limits measured in each round (target >= 0.5 at 128x128x3)")
        res.add(f"fraction_of_best_limit.{key}", roof_best / t_ours, "", "the same against the run's best limits")
        res.add(f"fraction_of_byte_limit.{key}", float(np.median(traffic / bw_r / t_r)), "",
                "bytes / bandwidth over step time, median of the rounds: the part no arithmetic removes "
                f"(bundles {'as int16 pair dot products' if m.pair_dots else 'in float64'})")
        res.add(f"cell_updates_per_s.{key}", prog.n_cells * prog.n_layers / t_ours, "1/s")
        if key == "128x128x3":
            t_busy = _contended(lambda: m.advance(st, steps), steps)  # noqa: B023
            ran = f" (threads auto: ran {m.choice.summary()['kernel']})" if m.choice else ""
            res.add(f"contended_step_s.{key}", t_busy, "s", f"with a CPU-bound process started by the bench{ran}")
            res.add(f"contended_slowdown.{key}", t_busy / t_ours, "x", "contended / quiet step (target <= 2.5)")
            _noise_shaping(res, prog, t_ours)
    return res


def _contended(fn, steps: int) -> float:
    """Median time per step of ``fn`` (``steps`` steps a call) beside a CPU-bound neighbour."""
    with cpu_hog():
        return median_time(fn, repeat=15) / steps


def _noise_shaping(res: Results, prog, t_plain: float) -> None:
    """Step time of the same program with error feedback and with dither (noise_shaping), on the
    stencil back end and, side by side, on the CSR back end (``FixedModel``)."""
    import dataclasses
    from cnn_array.models.fixed import FixedModel
    from cnn_array.models.stencil import StencilModel
    for shaping in ("error_feedback", "dither"):
        p = dataclasses.replace(prog, formats=dataclasses.replace(prog.formats, noise_shaping=shaping))
        times = {}
        for name, M in (("stencil", StencilModel), ("csr", FixedModel)):
            m = M(p)
            st = m.initial()
            m.advance(st, 2)
            times[name] = median_time(lambda: m.advance(st, 50), repeat=7) / 50  # noqa: B023
        res.add(f"step_s.128x128x3.{shaping}", times["stencil"], "s", "stencil back end")
        res.add(f"csr_step_s.128x128x3.{shaping}", times["csr"], "s", "CSR back end, same program")
        res.add(f"noise_shaping_cost.{shaping}", times["stencil"] / t_plain, "x", "over the plain stencil step")
        res.add(f"stencil_vs_csr.{shaping}", times["csr"] / times["stencil"], "x", "CSR time / stencil time")
