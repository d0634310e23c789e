"""Fixed-point functional model: bit-exact integer arithmetic of a chip program.

Runs a ``templates.program.Program`` step by step exactly as the chip computes it (see the
``templates.program`` docstring for the step equations). Only non-zero taps are multiplied
(pruned, a CSR row per cell and layer, summed in the ``ell_taps`` layout); ``pruned=False`` runs
every tap slot of the unpruned template instead, and gives bit-identical words (zero products add
nothing).

Saturation and wrap events are counted per step and per cell for the accumulator fit, the
velocity/state cast, and the displacement update u + w.

The whole run is one numba call (``cache=True``); the kernel is a closure over the cell kind and
the rounding and overflow modes (``Datapath.modes``, compile-time constants); the word formats
arrive as one run-time tuple (``Datapath.consts``), so one specialisation serves every word length.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache, lru_cache

import numpy as np
from numba import njit

from fixedpoint.kernels import cast_word, dither_offset, ef_remainder, fit_word
from fixedpoint.modes import EV_NONE
from templates.datapath import KIND_CHUA_YANG, KIND_FSR, KIND_SYMPLECTIC
from templates.program import Program

__all__ = ["build_taps", "ell_taps", "FixedModel", "FixedState", "gather_rows", "load_arrays", "record_trace", "si_rows", "Taps",
           "trace_buffers"]


@dataclass(frozen=True)
class Taps:
    """The taps the kernel multiplies: CSR over rows (p * n + i) of (source p' * n + j, coef)."""

    indptr: np.ndarray   # (L n + 1,) int64
    src: np.ndarray      # (nnz,) int64 flat source index q * n + j
    coef: np.ndarray     # (nnz,) int64 raw coefficient words (or float64 for the float model)


def build_taps(nbr: np.ndarray, coef: np.ndarray, pruned: bool = True) -> Taps:
    """CSR of the taps of ``coef`` (L, L, n, S); ``pruned`` drops zero taps (they cost nothing)."""
    L, _, n, S = coef.shape
    p, q, i, s = np.meshgrid(np.arange(L), np.arange(L), np.arange(n), np.arange(S), indexing="ij")
    keep = np.broadcast_to(nbr >= 0, coef.shape)
    if pruned:
        keep = keep & (coef != 0)
    # order rows (p, i), then q, then s
    order = np.lexsort((s[keep], q[keep], i[keep], p[keep]))
    rows = (p[keep] * n + i[keep])[order]
    src = (q[keep] * n + nbr[i[keep], s[keep]])[order]
    vals = coef[keep][order]
    indptr = np.zeros(L * n + 1, dtype=np.int64)
    np.add.at(indptr, rows + 1, 1)
    return Taps(np.cumsum(indptr), src.astype(np.int64), vals)


def ell_taps(taps: Taps) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``taps`` as fixed-width slots plus a CSR remainder: (src (K, rows), coef (K, rows), rem
    indptr (rows + 1,), rem src, rem coef). The first K taps of every row (K its median length;
    shorter rows padded with coefficient 0 on source 0) are summed slot by slot over all rows,
    one long loop per slot (no per-row loop exits: the tap sums 1.6x faster on fig3); the taps
    of a row beyond K (irregular meshes) stay per row. Integer sums: the order is immaterial."""
    lens = np.diff(taps.indptr)
    rows = lens.size
    K = int(np.median(lens)) if rows else 0
    slot = np.arange(taps.src.size) - np.repeat(taps.indptr[:-1], lens)      # position within its row
    row = np.repeat(np.arange(rows), lens)
    head = slot < K
    src = np.zeros((K, rows), np.int64)
    coef = np.zeros((K, rows), taps.coef.dtype)
    src[slot[head], row[head]] = taps.src[head]
    coef[slot[head], row[head]] = taps.coef[head]
    rem_ptr = np.concatenate([[0], np.cumsum(np.maximum(lens - K, 0))]).astype(np.int64)
    return src, coef, rem_ptr, taps.src[~head], taps.coef[~head]


@njit(cache=True)
def record_trace(k, x, w, trace):
    """After step k (0-based), store x and w of the traced cells every ``trace_every`` steps;
    ``trace`` = (trace_every, trace_cells, trace_u, trace_w)."""
    trace_every, trace_cells, trace_u, trace_w = trace
    if trace_every > 0 and (k + 1) % trace_every == 0:
        row = (k + 1) // trace_every - 1
        if row < trace_u.shape[0]:
            for p in range(x.shape[0]):
                for t in range(trace_cells.size):
                    trace_u[row, p, t] = x[p, trace_cells[t]]
                    trace_w[row, p, t] = w[p, trace_cells[t]]


@cache
def _kernel(modes: tuple[int, int, int, int], ef: bool = False, dither: bool = False):
    """Compile the step loop for one cell kind and one set of modes (``Datapath.modes``, frozen in)
    and noise shaping (``Datapath.ef``, ``Datapath.dither``); the word formats
    (``Datapath.consts``) are run-time values, so a study sweeping widths compiles once per cell
    kind and mode set."""
    kind, rmode, omode, acc_omode = modes

    @njit(cache=True)
    def run(steps, taps, dp, state, loads, trace, events, noise):
        """Advance ``steps`` steps in place on state = (x, w, e), e (2, L, n) the error-feedback
        remainders (velocity cast, w -> u cast; untouched without ``ef``); taps = (``ell_taps``
        of the program's taps, self_coef, input_coef, bias, fixed); loads = (cells, words (steps,
        n_loads, L)); events = (per step, per cell) counters; noise = (steps done before this
        call, dither seed)."""
        (e_src, e_coef, r_ptr, r_src, r_coef), self_coef, input_coef, bias, fixed = taps
        sh_u, sh_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one = dp
        x, w, e_reg = state
        k0, seed = noise
        load_cells, load_words = loads
        ev_step, ev_cell = events
        L, n = x.shape
        xf = x.ravel()
        xn = np.empty_like(x)
        wn = np.empty_like(w)
        y = np.empty(L * n, dtype=np.int64)
        tap_sum = np.empty(L * n, dtype=np.int64)
        force = np.zeros((L, n), dtype=np.int64)
        nl = load_cells.size
        for k in range(steps):
            if kind >= 2:           # first-order output y = f(x)
                for t in range(L * n):
                    v = xf[t]
                    if kind == KIND_CHUA_YANG:
                        v = min(max(v, -one), one)
                    y[t] = v
            else:
                for t in range(nl):
                    for p in range(L):
                        force[p, load_cells[t]] = load_words[k, t, p]
            # coef x source products of every row (p * n + i): outputs y for first-order cells,
            # the state words otherwise; slot by slot, then the rows' remainders
            src_v = y if kind >= 2 else xf
            for r in range(L * n):
                tap_sum[r] = 0
            for j in range(e_src.shape[0]):
                cs, ss = e_coef[j], e_src[j]
                for r in range(L * n):
                    tap_sum[r] += cs[r] * src_v[ss[r]]
            for r in range(L * n):
                for e in range(r_ptr[r], r_ptr[r + 1]):
                    tap_sum[r] += r_coef[e] * src_v[r_src[e]]
            n_ev = 0
            for p in range(L):
                for i in range(n):
                    r = p * n + i
                    if fixed[i]:
                        xn[p, i] = x[p, i]
                        wn[p, i] = w[p, i]
                        continue
                    # base: coef x state products (frac coef + state), then aligned to the acc
                    if kind >= 2:
                        base = self_coef[p, i] * np.int64(x[p, i]) + bias[p, i] + tap_sum[r]
                        acc = base << sh_u
                    else:
                        base = input_coef[i] * force[p, i] + bias[p, i] + tap_sum[r]
                        acc = (base << sh_u) + ((self_coef[p, i] * np.int64(w[p, i])) << sh_w)
                        if ef:
                            acc += e_reg[0, p, i]
                        if dither:
                            acc += dither_offset(seed, k0 + k, 2 * r, d)
                    acc, ev1 = fit_word(acc, a_lo, a_hi, a_bits, acc_omode)
                    ev3 = EV_NONE
                    if kind >= 2:
                        new, ev2 = cast_word(acc, d, s_lo, s_hi, s_bits, rmode, omode)
                        xn[p, i] = min(max(new, -one), one) if kind == KIND_FSR else new
                        wn[p, i] = w[p, i]          # first-order cells have no w (kept as given)
                    else:
                        new, ev2 = cast_word(acc, d, v_lo, v_hi, v_bits, rmode, omode)
                        wn[p, i] = new
                        step_w = new if kind == KIND_SYMPLECTIC else np.int64(w[p, i])
                        if ef:
                            e_reg[0, p, i] = ef_remainder(acc, new, d, ev2)
                            step_w += e_reg[1, p, i]
                        if dither:
                            step_w += dither_offset(seed, k0 + k, 2 * r + 1, dv)
                        du, ev4 = cast_word(step_w, dv, s_lo, s_hi, s_bits, rmode, omode)
                        if ef:
                            e_reg[1, p, i] = ef_remainder(step_w, du, dv, ev4)
                        xn[p, i], ev3 = fit_word(np.int64(x[p, i]) + du, s_lo, s_hi, s_bits, omode)
                        ev3 = ev3 if ev3 != EV_NONE else ev4
                    e = (ev1 != EV_NONE) + (ev2 != EV_NONE) + (ev3 != EV_NONE)
                    if e:
                        ev_cell[i] += e
                        n_ev += e
            x[:, :] = xn
            w[:, :] = wn
            ev_step[k] = n_ev
            record_trace(k, x, w, trace)
        return steps

    return run


@njit(cache=True)
def gather_rows(force, L, cells, vals):
    """Rows of ``force`` (n, >= L, C order) with a non-zero entry in the first L columns (the
    loaded cells of a haptic tick): their ids into ``cells``, their L components into ``vals``
    (n, L); returns the number of rows, or -1 - i when row i holds a NaN in those columns.

    A tick loads a few rows of thousands: 64 rows at a time, the bits of their words but the sign
    are or-ed in a branch-free loop over a 1-D view (a vector loop: a NaN has bits too, -0.0 none),
    and only a chunk with a non-zero word is looked at row by row (10 000 rows: 1.6 us; the same
    loop comparing each word with 0 over an index range took 13 us, row by row about 40 us)."""
    n, m = force.shape
    ff = force.reshape(n * m)
    bits = ff.view(np.uint64)
    nl = 0
    for i0 in range(0, n, 64):
        i1 = min(i0 + 64, n)
        chunk = bits[i0 * m:i1 * m]
        hit = np.uint64(0)
        for k in range(chunk.size):
            hit |= chunk[k] << np.uint64(1)
        if hit == 0:
            continue
        for i in range(i0, i1):
            nz = False
            for p in range(L):
                nz |= ff[i * m + p] != 0.0
            if nz:
                for q in range(L):
                    if ff[i * m + q] != ff[i * m + q]:
                        return -1 - i
                    vals[nl, q] = ff[i * m + q]
                cells[nl] = i
                nl += 1
    return nl


@njit(cache=True, inline="always")
def _as_f64(v, narrow):
    """A word as float64, through int32 when ``narrow`` (every word fits 32 bits)."""
    return np.float64(np.int32(v)) if narrow else np.float64(v)


@njit(cache=True)
def si_rows(x, w, cu, cw, h, u, v, narrow):
    """u[i, p] = x[p, i] cu and v[i, p] = (w[p, i] cw) / h for the (L, n) state (x, w) into (n, >= L)
    C-order arrays (the same float64 operations as ``to_float(words) * u_scale`` and ``... / h``).
    ``narrow``: every word fits 32 bits (vector int32 -> float64 conversions; AVX2 has none for
    int64). Three layers into (n, 3) arrays go as one interleaved loop in a function of its own
    (10 000 cells: 7.7 us; the same loop beside the generic one in one function 19-37 us, the
    generic loop alone about 70 us)."""
    L, n = x.shape
    if L == 3 and u.shape[1] == 3 and v.shape[1] == 3:
        _si_rows3(x, w, cu, cw, h, u.reshape(3 * n), v.reshape(3 * n), narrow)
        return
    for i in range(n):
        for p in range(L):
            u[i, p] = x[p, i] * cu
            v[i, p] = (w[p, i] * cw) / h


@njit(cache=True)
def _si_rows3(x, w, cu, cw, h, uf, vf, narrow):
    """``si_rows`` of three layers into flat (3 n) views of (n, 3) arrays (a vector loop)."""
    x0, x1, x2, w0, w1, w2 = x[0], x[1], x[2], w[0], w[1], w[2]
    for i in range(x0.size):
        uf[3 * i] = _as_f64(x0[i], narrow) * cu
        uf[3 * i + 1] = _as_f64(x1[i], narrow) * cu
        uf[3 * i + 2] = _as_f64(x2[i], narrow) * cu
        vf[3 * i] = (_as_f64(w0[i], narrow) * cw) / h
        vf[3 * i + 1] = (_as_f64(w1[i], narrow) * cw) / h
        vf[3 * i + 2] = (_as_f64(w2[i], narrow) * cw) / h


def load_arrays(load_cells, load_values, steps: int, layers: int, n_cells: int,
                dtype: type = np.int64, known: bytes | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(cells, values) of an ``advance`` call as int64 cells and ``dtype`` values (input words, or
    forces in N for the float model); ValueError on a wrong values shape (steps, n_loads, layers)
    or a cell outside [0, n_cells). ``known``: the bytes of cells checked before (a haptic loop
    loads the same cells tick after tick), not checked again."""
    lc = np.zeros(0, np.int64) if load_cells is None else np.asarray(load_cells, np.int64).reshape(-1)
    lw = np.zeros((steps, lc.size, layers), dtype) if load_values is None else np.asarray(load_values, dtype)
    if lw.shape != (steps, lc.size, layers):
        raise ValueError(f"load words have shape {lw.shape}, expected (steps, n_loads, L) = {(steps, lc.size, layers)}")
    if lc.size and (known is None or lc.tobytes() != known) and (lc.min() < 0 or lc.max() >= n_cells):
        bad = lc[(lc < 0) | (lc >= n_cells)]
        raise ValueError(f"load cell {int(bad[0])} is not a cell of this program (0 .. {n_cells - 1})")
    return lc, lw


def trace_buffers(trace_cells, trace_every: int, steps: int, layers: int,
                  dtype: type = np.int64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cells, x trace, w trace) of an ``advance`` call: one row every ``trace_every`` steps. A call
    that traces nothing gets shared empty arrays (no element to write; kept writeable so that the
    kernels see one array type)."""
    if trace_every <= 0 and (trace_cells is None or len(trace_cells) == 0):
        return _no_trace(layers, np.dtype(dtype))
    tc = np.zeros(0, np.int64) if trace_cells is None else np.asarray(trace_cells, np.int64)
    rows = steps // trace_every if trace_every > 0 else 0
    return tc, np.zeros((rows, layers, tc.size), dtype), np.zeros((rows, layers, tc.size), dtype)


@lru_cache(maxsize=64)
def _no_trace(layers: int, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.zeros(0, np.int64), np.zeros((0, layers, 0), dtype), np.zeros((0, layers, 0), dtype)


@dataclass
class FixedState:
    """Raw state words of a run: x (u or x) and w (L, n) int64, plus event counters.

    ``events_per_step`` keeps every step's count when it is a list (None: not kept);
    ``last_events`` holds the counts of the last ``advance`` call.
    """

    x: np.ndarray
    w: np.ndarray
    steps: int = 0
    events_per_cell: np.ndarray | None = None
    events_per_step: list | None = None
    last_events: np.ndarray | None = None
    e: np.ndarray | None = None          # (2, L, n) error-feedback remainders (zeros without it)

    def book(self, steps: int, events: np.ndarray) -> None:
        """Count ``steps`` steps done and their per-step ``events``."""
        self.steps += steps
        self.last_events = events
        if self.events_per_step is not None:
            self.events_per_step.extend(events.tolist())


class FixedModel:
    """Bit-exact fixed-point functional model of one program."""

    def __init__(self, prog: Program, pruned: bool = True):
        self.prog = prog
        self.taps = build_taps(prog.nbr, prog.coef, pruned=pruned)
        self.dp = prog.datapath
        self._run = _kernel(self.dp.modes, self.dp.ef, self.dp.dither)
        self._taps = (ell_taps(self.taps), prog.self_coef, prog.input_coef, prog.bias, prog.fixed)

    def left_out(self) -> list[str]:
        """What this model leaves out of a step, as report lines: fixed cells."""
        k = int(self.prog.fixed.sum())
        return [f"{k} fixed cells not updated (their words are kept)"] if k else []

    def initial(self, x0: np.ndarray | None = None, w0: np.ndarray | None = None) -> FixedState:
        """State words at rest (zeros) or given raw words."""
        L, n = self.prog.n_layers, self.prog.n_cells
        x = np.zeros((L, n), np.int64) if x0 is None else np.array(x0, dtype=np.int64).reshape(L, n)
        w = np.zeros((L, n), np.int64) if w0 is None else np.array(w0, dtype=np.int64).reshape(L, n)
        return FixedState(x, w, 0, np.zeros(n, np.int64), [], e=np.zeros((2, L, n), np.int64))

    def force_words(self, forces: np.ndarray) -> np.ndarray:
        """Quantize forces (..., L) in newtons into input words (``Program.force_words``)."""
        return self.prog.force_words(forces)

    def advance(self, state: FixedState, steps: int, load_cells: np.ndarray | None = None,
                load_words: np.ndarray | None = None, trace_every: int = 0,
                trace_cells: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Run ``steps`` steps in place; load_words (steps, n_loads, L) raw force words.

        Returns the traces (rows, L, n_trace) of x and w every ``trace_every`` steps.
        """
        L = self.prog.n_layers
        lc, lw = load_arrays(load_cells, load_words, steps, L, self.prog.n_cells)
        tc, tu, tw = trace_buffers(trace_cells, trace_every, steps, L)
        ev_step = np.zeros(steps, np.int64)
        self._run(steps, self._taps, self.dp.consts, (state.x, state.w, state.e), (lc, lw),
                  (int(trace_every), tc, tu, tw),
                  (ev_step, state.events_per_cell), (int(state.steps), int(self.dp.seed)))
        state.book(steps, ev_step)
        return tu, tw
