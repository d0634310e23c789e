"""Fast path of the fixed-point functional model for grid programs: streamed 3 x 3 stencil planes.

Same arithmetic, interface and results as ``cnn_array.models.fixed`` (bit-identical words, events
and traces; ``tests/test_stencil.py``); the fixed level (``cnn_array.levels.fixed``) picks this path when the program is
a grid with per-axis boundary rules. Each layer's state sits in a padded array (one halo cell
around the grid, filled by the rules of ``templates.program.grid_boundary``), flattened with a row
pitch of ``cols + 2``: the neighbour (dr, dc) of flat index i is i + dr * pitch + dc for every
cell, so one tap of the template is one contiguous, vectorisable multiply-add over a block of the
array (the halo columns ride along and are discarded). Taps that are zero for every cell are
absent, space-invariant ones are registers (docs/microarch.md), the others are planes of
coefficient words (int16, with the few wider words' remainders added cell by cell); bundles of
nine planes (three source words feeding three layers) run in one pass. A step runs block by
block (rows split over the machine's cores on large nets): the taps accumulate into the
block's accumulator rows (L2-resident), which are then finalised (accumulator fit, rounding
casts, update, events) before the next block.

Two arithmetic back ends share the loop: float64 words, used whenever every raw word and partial
sum provably stays below 2**52 (exact, and it vectorises: AVX2 has no 64-bit integer multiply,
min/max or arithmetic shift), and int64 words otherwise (e.g. 28-bit words with 28-bit taps).
On a CPU with AVX512-VNNI the bundles of a second-order net run as int16 pair dot products
instead (``cnn_array.models.dot16``: two taps per int32 lane, exact under a bound checked per
program), and their sums join the same accumulators.
Layout and measured speed: docs/fixed_point_model.md, docs/performance.md.
"""
from __future__ import annotations

import math
import time
import warnings
from functools import cache

import numpy as np
import numba
from numba import njit, prange

from cnn_array.halo import fill_halo
from cnn_array.models import dot16
from cnn_array.models.dot16 import LANES, acc_pitch, tile
from cnn_array.models.kernel_choice import SPLIT, KernelChoice
from cnn_array.models.spin_barrier import (SYNC_WORDS, TEAM_WORDS, barrier, job_done, post_job,
                                          rendezvous, wait_done, wait_job)
from cnn_array.models.team import Team
from cnn_array.models.fixed import FixedModel, FixedState, gather_rows, load_arrays, si_rows, trace_buffers
from fixedpoint.kernels import dither_offset, ef_remainder, quantize_scaled
from fixedpoint.kernels_f64 import EXACT_F64, cast_any, cast_sum_any, fit_any, rescale_any
from fixedpoint.modes import EV_NONE
from templates.datapath import KIND_CHUA_YANG, KIND_FSR, KIND_SYMPLECTIC, Boundary
from templates.program import Program, grid_boundary, register_cell

__all__ = ["BLOCK", "PARALLEL_CELLS", "StencilModel", "block_length"]

_F64 = np.dtype(np.float64)
_N_PARTS = 20                       # int64 arrays packed into the kernel's first constant argument
_N_WORDS = 4                        # word arrays packed into its second
_HEAD = _N_PARTS + 1 + _N_WORDS + 1  # the first's header: the bounds of both argument's parts
# coefficient planes are int16 when at most this share of their words is wider: the wider words'
# remainders (word - int16 part) are added after the bundles, one by one (exact integer sums in
# any order, under the bound ``_bounds`` checks); the bundle loop streams half the bytes of float32
NARROW_SHARE = 1 / 32
PARALLEL_CELLS = 4096               # nets at least this large split blocks over the machine's cores
# about this many flat words per block: its accumulators (3 layers: 96 KB) stay in L2. Larger than
# an L1-sized block (1024) because each block sets up its plane views and loops afresh: 4096 ran
# 7-10 % faster on one thread at 2500-10000 cells, 7 % on the 512 x 512 EDGE card, the same at
# 128 x 128 x 3 on two threads (docs/performance.md)
BLOCK = 4096
ABANDONED = -2                     # the kernel's first result when the split kernel's threads did not all start
# the accumulator rows of a block (one per layer, n words each) must not start just below one
# another modulo 4 KiB: a load whose address matches an earlier store's in its low 12 bits is held
# back as if it overlapped it (4K aliasing), and in the bundle loop every accumulator load follows
# the store to the row before. Blocks of 4095 words (128 x 128 x 3 on two threads: rows 8 bytes
# apart modulo 4096) ran 1.25x (two threads) to 1.45x (one) slower than blocks of 4128
# (docs/performance.md)
ALIAS_BYTES = 4096
ALIAS_MARGIN = 256


def block_length(span: int, nb: int, rows: int, itemsize: int = 8) -> int:
    """Words per block when ``span`` words are cut into ``nb`` blocks and each block holds
    ``rows`` accumulator rows of ``itemsize``-byte words: the smallest length from ceil(span / nb)
    up that keeps every pair of rows at least ``ALIAS_MARGIN`` bytes from the same address modulo
    ``ALIAS_BYTES`` and still cuts the span into ``nb`` blocks (else ceil(span / nb) itself)."""
    base = max(1, -(-span // nb))
    for n in range(base, base + ALIAS_BYTES // itemsize):
        if -(-span // n) != -(-span // base):
            break
        gaps = [(k * n * itemsize) % ALIAS_BYTES for k in range(1, rows)]
        if all(ALIAS_MARGIN <= g <= ALIAS_BYTES - ALIAS_MARGIN for g in gaps):
            return n
    return base


@njit(cache=True)
def _fill_halo(src, R, C, rrule, crule):
    """Complete the one-cell halo of the padded layers src (L, (R + 2) * (C + 2) or more: a tile of
    ``dot16`` may read past the end), row pitch C + 2, with the shared halo fill (``cnn_array.halo``; open cells hold 0)."""
    for q in range(src.shape[0]):
        fill_halo(src[q, :(R + 2) * (C + 2)].reshape(R + 2, C + 2), R, C, rrule, crule, 0)


@njit(cache=True)
def _pack(x, w, xs, ws, R, C, r0, r1, lo, hi, wlo, whi, narrow, load_words):
    """Copy state words x, w (L, R * C) into the interiors of the padded layers xs[0], ws[0] (row
    pitch C + 2), and of xs[1], ws[1] too for the rows outside [r0, r1) that no step writes.

    Returns (flat index of a state word outside [lo, hi], of a w word outside [wlo, whi]; -1 if
    none) and whether an input word of ``load_words`` is outside [lo, hi]. ``narrow``: every word
    in range fits 32 bits, so the conversions go through int32 (AVX2 has vector int32 <-> float64
    conversions but none for int64)."""
    P = C + 2
    bad_x = -1
    bad_w = -1
    for p in range(x.shape[0]):
        # per-layer 1-D views indexed from range() loops: no per-row slices (they cost more than
        # the copy on small nets), and the inner loops still vectorise
        xp, wp = x[p], w[p]
        for buf in range(2):
            xd, wd = xs[buf, p], ws[buf, p]
            for r in range(R):
                if buf == 1 and r0 <= r < r1:
                    continue
                i = (r + 1) * P + 1
                j = r * C
                n_bad = 0                 # counted branch-free (vectorises), located only if any
                for c in range(C):
                    xd[i + c] = np.int32(xp[j + c]) if narrow else xp[j + c]
                    wd[i + c] = np.int32(wp[j + c]) if narrow else wp[j + c]
                    n_bad += (xp[j + c] < lo) | (xp[j + c] > hi) | (wp[j + c] < wlo) | (wp[j + c] > whi)
                if n_bad:
                    for c in range(C):
                        if bad_x < 0 and (xp[j + c] < lo or xp[j + c] > hi):
                            bad_x = p * R * C + j + c
                        if bad_w < 0 and (wp[j + c] < wlo or wp[j + c] > whi):
                            bad_w = p * R * C + j + c
    lw = load_words.ravel()
    bad_in = False
    for i in range(lw.size):
        bad_in |= (lw[i] < lo) | (lw[i] > hi)
    return bad_x, bad_w, bad_in


@njit(cache=True)
def _unpack(xs, ws, x, w, R, C, ev_flat, ev_cell, second_order, narrow, any_events):
    """Copy the interiors of the padded layers xs, ws back to x, w (L, R * C) (w for second-order
    cells only), add the per-cell events ev_flat (compute range of the flat layout) to ev_cell and
    clear ev_flat for the next call. ``narrow`` as in ``_pack``; ``any_events``: the steps booked
    some (else ev_flat is all 0 and is left alone)."""
    P = C + 2
    for p in range(x.shape[0]):
        xsp, wsp, xp, wp = xs[p], ws[p], x[p], w[p]      # 1-D views, as in _pack
        for r in range(R):
            i = (r + 1) * P + 1
            j = r * C
            for c in range(C):
                xp[j + c] = np.int64(np.int32(xsp[i + c])) if narrow else np.int64(xsp[i + c])
            if second_order:
                for c in range(C):
                    wp[j + c] = np.int64(np.int32(wsp[i + c])) if narrow else np.int64(wsp[i + c])
    if not any_events:
        return
    for r in range(R):
        i = r * P
        j = r * C
        for c in range(C):
            ev_cell[j + c] += ev_flat[i + c]
            ev_flat[i + c] = 0


@njit(cache=True, inline="always")
def _compute_index(cell, C):
    """Compute-range index of grid cell(s) ``cell`` of a C-column grid (index 0 is row 1, col 1 of
    the padded layout, pitch C + 2); works on an int or an int array."""
    return (cell // C) * (C + 2) + cell % C


@njit(cache=True, inline="always")
def _out(v, one, kind):
    """The word a neighbour sees: the output y = f(x) of a Chua-Yang cell, else the state itself."""
    return min(max(v, -one), one) if kind == KIND_CHUA_YANG else v


@njit(cache=True, inline="always")
def _cell_w(b0, wo, sc, modes, c, acc_check):
    """New velocity word of a second-order cell from its tap sum b0, old w word and self
    coefficient, and its event count (accumulator fit, w cast): the first half of ``_cell``."""
    rmode, omode, acc_omode = modes
    sc_u, sc_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one = c
    if acc_check:
        a, e1 = fit_any(b0 * sc_u + (sc * wo) * sc_w, a_lo, a_hi, a_bits, acc_omode)
        nw, e2 = cast_any(a, d, v_lo, v_hi, v_bits, rmode, omode)
        return nw, np.int64(e1 != EV_NONE) + np.int64(e2 != EV_NONE)
    nw, e2 = cast_sum_any(b0, sc_u, sc * wo, sc_w, d, v_lo, v_hi, v_bits, rmode, omode)
    return nw, np.int64(e2 != EV_NONE)


@njit(cache=True, inline="always")
def _cell_x(xo, v, modes, c, du_check):
    """New state word of a second-order cell from its old word and the velocity word ``v`` it
    moves by (the new one for symplectic Euler, else the old), and its event count (u increment
    fit, state fit): the second half of ``_cell``."""
    rmode, omode, acc_omode = modes
    sc_u, sc_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one = c
    e4 = EV_NONE
    if du_check:
        du, e4 = cast_any(v, dv, s_lo, s_hi, s_bits, rmode, omode)
    else:
        du = rescale_any(v, dv, rmode)
    nx, e3 = fit_any(xo + du, s_lo, s_hi, s_bits, omode)
    return nx, np.int64((e3 | e4) != EV_NONE)


@njit(cache=True, inline="always")
def _cell(b0, xo, wo, sc, kind, modes, c, checks):
    """New (x, w) words of one cell from its tap sum b0, old words and self coefficient; events.

    ``modes`` = (rounding, overflow, accumulator overflow) codes; ``c`` = the format constants of
    ``_kernel`` (power-of-two alignments, drop amounts, ranges); ``checks`` = (accumulator fit,
    fit of the w -> u rescale): each False when the caller proved it can never trigger (compiled
    out). A second-order cell is ``_cell_w`` then ``_cell_x``.
    """
    acc_check, du_check = checks
    if kind >= 2:
        rmode, omode, acc_omode = modes
        sc_u, sc_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one = c
        a = (b0 + sc * xo) * sc_u
        e1 = EV_NONE
        if acc_check:
            a, e1 = fit_any(a, a_lo, a_hi, a_bits, acc_omode)
        nx, e2 = cast_any(a, d, s_lo, s_hi, s_bits, rmode, omode)
        if kind == KIND_FSR:
            nx = min(max(nx, -one), one)
        return nx, wo, np.int64(e1 != EV_NONE) + np.int64(e2 != EV_NONE)
    nw, ew = _cell_w(b0, wo, sc, modes, c, acc_check)
    nx, ex = _cell_x(xo, nw if kind == KIND_SYMPLECTIC else wo, modes, c, du_check)
    return nx, nw, ew + ex


@njit(cache=True, inline="always")
def _cell_shaped(b0, xo, wo, ewo, euo, dw, du_in, sc, kind, modes, c, ef):
    """``_cell`` of a second-order cell with noise-shaped casts (docs/fixed_point_model.md): the
    error-feedback remainders ``ewo``, ``euo`` (0 without ``ef``) and the dither offsets ``dw``,
    ``du_in`` (0 without dither) join the two casts' inputs; returns (x, w, e_w, e_u, events).
    Both fits are always checked (the remainders and offsets widen the proven ranges)."""
    rmode, omode, acc_omode = modes
    sc_u, sc_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one = c
    a, e1 = fit_any(b0 * sc_u + (sc * wo) * sc_w + ewo + dw, a_lo, a_hi, a_bits, acc_omode)
    nw, e2 = cast_any(a, d, v_lo, v_hi, v_bits, rmode, omode)
    s = (nw if kind == KIND_SYMPLECTIC else wo) + euo + du_in
    du, e4 = cast_any(s, dv, s_lo, s_hi, s_bits, rmode, omode)
    nx, e3 = fit_any(xo + du, s_lo, s_hi, s_bits, omode)
    new_ew = ef_remainder(a, nw, d, e2) if ef else a - a
    new_eu = ef_remainder(s, du, dv, e4) if ef else s - s
    return nx, nw, new_ew, new_eu, np.int64(e1 != EV_NONE) + np.int64(e2 != EV_NONE) + np.int64((e3 | e4) != EV_NONE)


@njit(cache=True)
def _copy_remainders(src, dst, R, C, into):
    """Remainders (2, L, R * C) into (``into``) or out of the padded buffers dst (2, L, (R + 2) *
    (C + 2)) of a step, interiors only."""
    P = C + 2
    for j in range(src.shape[0]):
        for p in range(src.shape[1]):
            for r in range(R):
                for col in range(C):
                    if into:
                        dst[j, p, (r + 1) * P + col + 1] = src[j, p, r * C + col]
                    else:
                        src[j, p, r * C + col] = np.int64(dst[j, p, (r + 1) * P + col + 1])


@cache
def _kernel(modes: tuple, noise: tuple, f64: bool, layout: tuple, parallel: bool, narrow: bool, dot16: bool):
    """Compile the stencil step loop for one set of compile-time choices.

    ``modes`` = ``Datapath.modes`` (cell kind, rounding, overflow, accumulator overflow codes) and
    ``noise`` = (error feedback, dither) are frozen in: they choose branches. ``f64`` selects
    float64 words (exact under the bound the caller checked) or int64 words. ``layout`` = (per-cell
    self coefficients, a bias plane, accumulator fit needed, fit of the u increment needed) removes
    branches and work a program does not need; ``narrow``: every state and velocity word fits 32
    bits (int32 conversions in pack and unpack; the caller passes int32 state buffers then,
    ``StencilModel.state_dtype``); ``dot16``: the bundles' tap sums run as int16 pair dot products
    (``cnn_array.models.dot16``: one destination triple, int32 state buffers, the accumulators
    proven to fit int32). The word formats (shifts, ranges, widths) and the
    dither seed are run-time values (``Datapath.consts`` in the kernel's constants): every word
    length of a study runs the same compiled loop (the format helpers' powers of two are shifts that
    hoist out of the loops, ``fixedpoint.kernels_f64.pow2``; the values held in registers cost the
    one-thread second-order step 8-11 %, docs/performance.md). One specialisation per cell kind
    and modes, back end and layout.

    The closure holds plain values only and calls module-level helpers: numba's on-disk cache keys
    a closure on the pickles of its cell values, and a dispatcher among them (its pickle carries a
    random per-process id) would make every process compile afresh (``tests/test_stencil.py``
    checks the key).
    """
    word = np.float64 if f64 else np.int64
    kind, rmode, omode, acc_omode = modes
    ef, dither = noise
    shaped = ef or dither
    has_self_plane, has_bias, acc_check, du_check = layout
    modes = (rmode, omode, acc_omode)
    checks = (acc_check, du_check)

    # nogil on the one-thread kernel only: a team's threads run it at once; the split kernel's
    # step measured 2 % slower with it (128 x 128 x 3, 40 interleaved calls, three runs)
    @njit(cache=True, parallel=parallel, nogil=not parallel, fastmath={"contract"} if f64 else False)
    def run(steps, geom, consts, bufs, io, loads, events, trace, team):
        """Advance ``steps`` steps on the caller's words io = (x, w); the groups are built by
        ``StencilModel`` (geometry, the packed constants: plane plan, masks and coefficient planes,
        padded buffers, loads, event counters, trace). Returns (bad state word, bad w word, bad input word) as ``_pack``, the
        number of held rows (-1 - i: row i is NaN, no step ran), the clipped input words and the
        sum of the per-step events (clipped words not included, as in ``ev_step``).

        ``loads`` = (compute index, input coefficient and words (steps, n_loads, L) of the loaded
        cells, held): with rows in ``held``'s force (n, 3) N (``StencilModel.advance_held``) the
        loads are gathered from it here instead, quantized once (``Program.force_words``) and held
        over every step, the clipped words booked as events of their cells, and the SI state
        written into held's (u, v) after the steps; one call per haptic tick.

        ``team`` = (role, size, job words, idle spins): (0, 1, ...) runs the steps on the calling
        thread (the split kernel: on the region's threads). On the one-thread kernel, size > 1
        makes the call the master of a persistent team (``cnn_array.models.team``): it posts the
        steps, loaded rows and first step to the team's workers (role 1 .. size - 1, each a thread
        of its own that called this with the same buffers; the master gathers the force into
        them) and runs its share of the blocks with them; a worker's
        call runs every job posted to it, waiting ``idle spins`` reads between jobs before it
        sleeps, until a job of -1 steps. A team runs held ticks only."""
        shape, blk, c_lo, c_hi, rrule, crule, r0, r1, threads = geom
        L, R2, P = shape
        # the program's constants, packed in a few groups (``StencilModel._pack_consts``: one
        # argument each costs the dispatcher about 0.2 us per call)
        ints, wconst, planes, pairs, self_const, fmt, seed = consts
        # the formats (Datapath.consts); shifts as multiplies by powers of two (exact in both back
        # ends; sh_u, sh_w >= 0: the accumulator has the finest binary point)
        sh_u, sh_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one_raw = fmt
        c = (word(np.int64(1) << sh_u), word(np.int64(1) << sh_w), d, dv, word(s_lo), word(s_hi), s_bits,
             word(v_lo), word(v_hi), v_bits, word(a_lo), word(a_hi), a_bits, word(one_raw))
        one = word(one_raw)
        h = ints[:_HEAD]
        pl_start, pl_streamed, pl_row = ints[h[0]:h[1]], ints[h[1]:h[2]], ints[h[2]:h[3]]
        pl_q, pl_off = ints[h[3]:h[4]], ints[h[4]:h[5]]
        # explicit shapes: a -1 in a reshape makes numba's parallel lowering emit an invalid name
        nbn = (h[6] - h[5]) // 3
        bn_dst, bn_q = ints[h[5]:h[6]].reshape((nbn, 3)), ints[h[6]:h[7]].reshape((nbn, 3))
        bn_off, bn_row = ints[h[7]:h[8]].reshape((nbn, 3)), ints[h[8]:h[9]].reshape((nbn, 3, 3))
        bn_set, lay_set, live_mask = ints[h[9]:h[10]], ints[h[10]:h[11]], ints[h[11]:h[12]]
        still_k, still_start = ints[h[12]:h[13]], ints[h[13]:h[14]]
        wide_k, wide_p, wide_q, wide_off = ints[h[14]:h[15]], ints[h[15]:h[16]], ints[h[16]:h[17]], ints[h[17]:h[18]]
        wide_start = ints[h[18]:h[19]]
        npr = (h[20] - h[19]) // 2
        pr_plan = ints[h[19]:h[20]].reshape((npr, 2))   # (flat index of both sources in a step's x at o = 0)
        pl_value = wconst[h[21]:h[22]]
        self_plane = wconst[h[22]:h[23]].reshape((L, (h[23] - h[22]) // L))
        bias = wconst[h[23]:h[24]].reshape((L, (h[24] - h[23]) // L))
        wide_rest = wconst[h[24]:h[25]]
        xs, ws, ev_flat, es, sync, ev_blk = bufs
        state_x, state_w, state_e, k_start = io
        load_k, load_coef, load_words, held = loads
        force, in_coef, hold_cells, hold_vals, f_scale, frac, f_lim, si_u, si_v, cu, cw, hh = held
        ev_step, ev_cell = events
        trace_every, trace_k, trace_u, trace_w = trace
        # numba's on-disk cache keys a closure on its cell values but not on decorator flags: the
        # reference makes ``parallel`` a cell, so the serial and parallel variants do not collide
        parallel  # noqa: B018
        role, team_n, team_words, idle_spins = team
        worker = role > 0
        n_loads = load_k.size
        holding = force.shape[0] > 0
        if holding and not worker:                      # the tick's loaded rows, as the host writes them
            n_loads = gather_rows(force, L, hold_cells, hold_vals)
            if n_loads < 0:
                return -1, -1, False, n_loads, 0, 0
            for t in range(n_loads):
                i = hold_cells[t]
                load_k[t] = _compute_index(i, P - 2)
                load_coef[t] = in_coef[i]
                if quantize_scaled(hold_vals[t], f_scale, frac, s_lo, s_hi, s_bits, rmode, load_words[0, t]) >= 0:
                    return -1, -1, False, -1 - i, 0, 0
        n_cells = (R2 - 2) * (P - 2)
        # compute range: flat indices P + 1 + c_lo .. P + c_hi (compute index 0 is row 1, col 1)
        nb = (c_hi - c_lo + blk - 1) // blk
        if not worker:
            # the caller's words into the padded buffers (one call per advance: dispatch costs)
            bad_x, bad_w, bad_in = _pack(state_x, state_w, xs, ws, R2 - 2, P - 2, r0, r1, s_lo, s_hi, v_lo, v_hi,
                                         narrow, load_words)
            if bad_x >= 0 or bad_w >= 0 or bad_in:
                return bad_x, bad_w, bad_in, n_loads, 0, 0  # refused before any step ran
            _fill_halo(xs[0], R2 - 2, P - 2, rrule, crule)
            if shaped:                                      # remainders into both step buffers
                _copy_remainders(state_e, es[0], R2 - 2, P - 2, True)
                _copy_remainders(state_e, es[1], R2 - 2, P - 2, True)
            # events per block of a step (ev_blk, shared by the threads). Outside the region below
            # only plain loops: with parallel=True numba makes an array expression or a reduction
            # (np.zeros, .sum()) a parallel region of its own, and each region costs a wake-up of
            # the waiting threads
            for b in range(nb):
                ev_blk[b] = 0
            if team_n > 1:
                # a team's master: its workers have left the last job's barriers before the barrier
                # words are cleared (a worker still waiting there would miss its wake-up)
                wait_done(team_words, team_n - 1)
            for i in range(SYNC_WORDS):
                sync[i] = 0
            if team_n > 1:              # ... then the steps to its waiting workers
                post_job(team_words, steps, n_loads, k_start)
        # one parallel region per call: the split kernel's threads take fixed runs of blocks and
        # meet twice a step at a spinning barrier (``spin_barrier``: the region's start can cost
        # more than a step on a virtual host); the one-thread kernel runs the same loops once, or
        # (a team) on its own thread beside the team's workers, which loop here over their jobs
        n_thr = min(threads, nb) if parallel else 1
        for tid in prange(n_thr):
            seen = 0                                    # (a team worker: the jobs it has taken)
            while True:
                nl, ks, hl = n_loads, k_start, holding  # the job's loaded cells, first step, held force
                if worker:
                    my_steps, nl, ks = wait_job(team_words, seen, idle_spins)
                    seen += 1
                    if my_steps < 0:
                        break
                    me, nt, hl = role, team_n, True
                elif parallel:
                    # the steps run only once every thread of the region is in, else in none of
                    # them (the model then reruns the call on one thread)
                    me, nt = tid, n_thr
                    my_steps = steps if n_thr == 1 or rendezvous(sync, n_thr) else 0
                else:
                    me, nt, my_steps = 0, team_n, steps
                b_lo = me * nb // nt
                b_hi = (me + 1) * nb // nt
                gen = 0
                for k in range(my_steps):
                    cur = k & 1
                    x = xs[cur]
                    xn = xs[1 - cur]
                    w = ws[cur]
                    wn = ws[1 - cur]
                    for b in range(b_lo, b_hi):
                        # every inner loop runs over 1-D views with a range() index: numba then drops its
                        # negative-index checks and the loops vectorise (4x faster than 2-D indexing)
                        k0 = c_lo + b * blk
                        n = min(blk, c_hi - k0)
                        o = k0 + P + 1
                        acc = np.empty((L, acc_pitch(n, 8) if dot16 else n), dtype=word)
                        blk_ev = 0
                        hot = ev_blk[b] > 0                     # events in this block last step
                        for p in range(L):
                            if has_bias:
                                acc[p, :n] = bias[p, k0:k0 + n]
                            elif lay_set[p] == 0:
                                acc[p, :] = 0
                        # bundles: 3 source words (layer, offset) feed 3 destination layers, 9 planes in
                        # one pass: each source word is loaded once for three taps and each accumulator
                        # once for three, which is what bounds this loop (load ports, not multipliers)
                        if dot16:
                            # the bundles' taps as int16 pair dot products, sixteen cells a tile
                            # (``dot16``: the tail tile's lanes past n land in the row's spare columns)
                            first = bn_set[0] != 0 and not has_bias
                            d0, d1, d2 = bn_dst[0, 0], bn_dst[0, 1], bn_dst[0, 2]
                            xflat = x.ravel()
                            for t in range(0, n, LANES):
                                tile(acc, xflat, pairs, pr_plan, d0, d1, d2, o, (k0 - c_lo + t) // LANES, t, first)
                        for u in range(0 if dot16 else bn_dst.shape[0]):
                            a0 = acc[bn_dst[u, 0]]
                            a1 = acc[bn_dst[u, 1]]
                            a2 = acc[bn_dst[u, 2]]
                            x0 = x[bn_q[u, 0], o + bn_off[u, 0]:o + bn_off[u, 0] + n]
                            x1 = x[bn_q[u, 1], o + bn_off[u, 1]:o + bn_off[u, 1] + n]
                            x2 = x[bn_q[u, 2], o + bn_off[u, 2]:o + bn_off[u, 2] + n]
                            c00 = planes[bn_row[u, 0, 0], k0:k0 + n]
                            c01 = planes[bn_row[u, 0, 1], k0:k0 + n]
                            c02 = planes[bn_row[u, 0, 2], k0:k0 + n]
                            c10 = planes[bn_row[u, 1, 0], k0:k0 + n]
                            c11 = planes[bn_row[u, 1, 1], k0:k0 + n]
                            c12 = planes[bn_row[u, 1, 2], k0:k0 + n]
                            c20 = planes[bn_row[u, 2, 0], k0:k0 + n]
                            c21 = planes[bn_row[u, 2, 1], k0:k0 + n]
                            c22 = planes[bn_row[u, 2, 2], k0:k0 + n]
                            if bn_set[u] != 0 and not has_bias:
                                # the first bundle into these layers sets their accumulators (no zeroing pass)
                                for t in range(n):
                                    y0 = _out(word(x0[t]), one, kind)
                                    y1 = _out(word(x1[t]), one, kind)
                                    y2 = _out(word(x2[t]), one, kind)
                                    a0[t] = word(c00[t]) * y0 + word(c01[t]) * y1 + word(c02[t]) * y2
                                    a1[t] = word(c10[t]) * y0 + word(c11[t]) * y1 + word(c12[t]) * y2
                                    a2[t] = word(c20[t]) * y0 + word(c21[t]) * y1 + word(c22[t]) * y2
                            else:
                                for t in range(n):
                                    y0 = _out(word(x0[t]), one, kind)
                                    y1 = _out(word(x1[t]), one, kind)
                                    y2 = _out(word(x2[t]), one, kind)
                                    # left to right: with contraction each product is one fused multiply-add
                                    a0[t] = a0[t] + word(c00[t]) * y0 + word(c01[t]) * y1 + word(c02[t]) * y2
                                    a1[t] = a1[t] + word(c10[t]) * y0 + word(c11[t]) * y1 + word(c12[t]) * y2
                                    a2[t] = a2[t] + word(c20[t]) * y0 + word(c21[t]) * y1 + word(c22[t]) * y2
                        # the remainders of plane words wider than the planes' int16 (a few cells)
                        for f in range(wide_start[b], wide_start[b + 1]):
                            t = wide_k[f] - k0
                            acc[wide_p[f], t] += wide_rest[f] * _out(word(x[wide_q[f], o + wide_off[f] + t]), one, kind)
                        for p in range(L):
                            ap = acc[p]
                            # the other streamed planes three at a time, then space-invariant taps (registers)
                            j_end = pl_start[p] + pl_streamed[p]
                            j = pl_start[p]
                            while j < j_end:
                                c0 = planes[pl_row[j], k0:k0 + n]
                                x0 = x[pl_q[j], o + pl_off[j]:o + pl_off[j] + n]
                                if j + 3 <= j_end:
                                    c1 = planes[pl_row[j + 1], k0:k0 + n]
                                    x1 = x[pl_q[j + 1], o + pl_off[j + 1]:o + pl_off[j + 1] + n]
                                    c2 = planes[pl_row[j + 2], k0:k0 + n]
                                    x2 = x[pl_q[j + 2], o + pl_off[j + 2]:o + pl_off[j + 2] + n]
                                    for t in range(n):
                                        ap[t] = (ap[t] + word(c0[t]) * _out(word(x0[t]), one, kind)
                                                 + word(c1[t]) * _out(word(x1[t]), one, kind)
                                                 + word(c2[t]) * _out(word(x2[t]), one, kind))
                                    j += 3
                                else:
                                    for t in range(n):
                                        ap[t] += word(c0[t]) * _out(word(x0[t]), one, kind)
                                    j += 1
                            # registers three at a time too: one accumulator load and store per three taps
                            j_end = pl_start[p + 1]
                            while j < j_end:
                                xq = x[pl_q[j], o + pl_off[j]:o + pl_off[j] + n]
                                cv = pl_value[j]
                                if j + 3 <= j_end:
                                    xq1 = x[pl_q[j + 1], o + pl_off[j + 1]:o + pl_off[j + 1] + n]
                                    xq2 = x[pl_q[j + 2], o + pl_off[j + 2]:o + pl_off[j + 2] + n]
                                    cv1 = pl_value[j + 1]
                                    cv2 = pl_value[j + 2]
                                    for t in range(n):
                                        ap[t] = (ap[t] + cv * _out(word(xq[t]), one, kind) + cv1 * _out(word(xq1[t]), one, kind)
                                                 + cv2 * _out(word(xq2[t]), one, kind))
                                    j += 3
                                else:
                                    for t in range(n):
                                        ap[t] += cv * _out(word(xq[t]), one, kind)
                                    j += 1
                            for t in range(nl):                    # input words of the loaded cells
                                kk = load_k[t] - k0
                                if kk >= 0 and kk < n:
                                    ap[kk] += word(load_coef[t] * load_words[0 if hl else k, t, p])
                            xp = x[p, o:o + n]
                            xnp = xn[p, o:o + n]
                            wp = w[p, o:o + n]
                            wnp = wn[p, o:o + n]
                            scp = self_plane[p, k0:k0 + n] if has_self_plane else self_plane[p, 0:1]
                            # every cell of the block is updated without a per-cell branch (vectorises);
                            # fixed cells and halo columns get their words back afterwards; events are
                            # booked per live cell in a block that had some last step, else counted and
                            # (usually none) booked only if there are any
                            lm = live_mask[k0:k0 + n]
                            evb = ev_flat[k0:k0 + n]
                            flagged = 0
                            # two loops on purpose: one loop with the `hot` test inside does not vectorise
                            # (measured 1.2x slower at 128 x 128 x 3, 1.8x on 512 x 512 EDGE)
                            if shaped:
                                # noise-shaped casts (second order): remainders and dither offsets per
                                # cell, events booked per live cell as they come
                                ewp = es[cur, 0, p, o:o + n]
                                eup = es[cur, 1, p, o:o + n]
                                ewn = es[1 - cur, 0, p, o:o + n]
                                eun = es[1 - cur, 1, p, o:o + n]
                                for t in range(n):
                                    dw = word(0)
                                    dq = word(0)
                                    if dither:                  # global cell of padded flat index o + t
                                        cell = ((o + t) // P - 1) * (P - 2) + (o + t) % P - 1
                                        g = 2 * (p * n_cells + cell)
                                        dw = word(dither_offset(seed, ks + k, g, d))
                                        dq = word(dither_offset(seed, ks + k, g + 1, dv))
                                    nx, nw, e0, e1, e = _cell_shaped(ap[t], word(xp[t]), word(wp[t]), ewp[t], eup[t], dw, dq,
                                                                     scp[t] if has_self_plane else self_const, kind, modes, c,
                                                                     ef)
                                    xnp[t] = nx
                                    wnp[t] = nw
                                    ewn[t] = e0
                                    eun[t] = e1
                                    e &= lm[t]
                                    evb[t] += e
                                    blk_ev += e
                            elif kind < 2 and hot:
                                # second order: the w words in one pass, then the x words from them, the
                                # same arithmetic as ``_cell`` (two short dependency chains per cell keep
                                # more cells in flight than one long one: the one-thread step runs 5 %
                                # faster)
                                for t in range(n):
                                    nw, e = _cell_w(ap[t], word(wp[t]), scp[t] if has_self_plane else self_const, modes, c,
                                                    acc_check)
                                    wnp[t] = nw
                                    e &= lm[t]
                                    evb[t] += e
                                    blk_ev += e
                                for t in range(n):
                                    nx, e = _cell_x(word(xp[t]), word(wnp[t]) if kind == KIND_SYMPLECTIC else word(wp[t]), modes,
                                                    c, du_check)
                                    xnp[t] = nx
                                    e &= lm[t]
                                    evb[t] += e
                                    blk_ev += e
                            elif kind < 2:
                                for t in range(n):
                                    nw, e = _cell_w(ap[t], word(wp[t]), scp[t] if has_self_plane else self_const, modes, c,
                                                    acc_check)
                                    wnp[t] = nw
                                    flagged += e
                                for t in range(n):
                                    nx, e = _cell_x(word(xp[t]), word(wnp[t]) if kind == KIND_SYMPLECTIC else word(wp[t]), modes,
                                                    c, du_check)
                                    xnp[t] = nx
                                    flagged += e
                            elif hot:
                                # the block had events last step (a net that saturates keeps doing so):
                                # book them per live cell as they come instead of counting them twice
                                for t in range(n):
                                    nx, nw, e = _cell(ap[t], word(xp[t]), word(wp[t]),
                                                      scp[t] if has_self_plane else self_const, kind, modes, c, checks)
                                    xnp[t] = nx
                                    e &= lm[t]
                                    evb[t] += e
                                    blk_ev += e
                            else:
                                for t in range(n):
                                    nx, nw, e = _cell(ap[t], word(xp[t]), word(wp[t]),
                                                      scp[t] if has_self_plane else self_const, kind, modes, c, checks)
                                    xnp[t] = nx
                                    flagged += e
                            for f in range(still_start[b], still_start[b + 1]):
                                t = still_k[f] - k0
                                xnp[t] = xp[t]
                                if kind < 2:
                                    wnp[t] = wp[t]
                                if shaped:
                                    es[1 - cur, 0, p, o + t] = es[cur, 0, p, o + t]
                                    es[1 - cur, 1, p, o + t] = es[cur, 1, p, o + t]
                            if flagged:
                                # rare: a quiet block has events; recount them per live cell from the same
                                # inputs (the old words and the tap sums are still there)
                                for t in range(n):
                                    e = _cell(ap[t], word(xp[t]), word(wp[t]), scp[t] if has_self_plane else self_const,
                                              kind, modes, c, checks)[2] & lm[t]
                                    evb[t] += e
                                    blk_ev += e
                        ev_blk[b] = blk_ev
                    gen = barrier(sync, nt, gen, me)
                    if me == 0:                     # the step's serial part, between two barriers
                        _fill_halo(xn, R2 - 2, P - 2, rrule, crule)
                        n_ev = 0
                        for b in range(nb):
                            n_ev += ev_blk[b]
                        ev_step[k] = n_ev
                        if trace_every > 0 and (k + 1) % trace_every == 0:        # as fixed.record_trace
                            row = (k + 1) // trace_every - 1
                            if row < trace_u.shape[0]:
                                wt = wn if kind < 2 else ws[0]
                                for p in range(L):
                                    for t in range(trace_k.size):
                                        trace_u[row, p, t] = np.int64(xn[p, trace_k[t]])
                                        trace_w[row, p, t] = np.int64(wt[p, trace_k[t]])
                    gen = barrier(sync, nt, gen, me)
                if not worker:
                    break
                job_done(team_words)          # (its writes are in: the step's last barrier)
        if worker:
            return -1, -1, False, 0, 0, 0
        if n_thr > 1 and sync[0] < 0:
            return ABANDONED, -1, False, n_loads, 0, 0  # no step ran
        ev_total = 0
        for k in range(steps):
            ev_total += ev_step[k]
        # first-order cells have no w: kept as given
        _unpack(xs[steps & 1], ws[steps & 1], state_x, state_w, R2 - 2, P - 2, ev_flat, ev_cell, kind < 2, narrow,
                ev_total > 0)
        if shaped:
            _copy_remainders(state_e, es[steps & 1], R2 - 2, P - 2, False)
        clipped = 0
        if holding:
            # a force beyond the input range saturates its word: an event of its cell each step
            # (as ``Driver`` books a schedule's clipped forces)
            for t in range(n_loads):
                for q in range(L):
                    if abs(hold_vals[t, q]) > f_lim:
                        ev_cell[hold_cells[t]] += steps
                        clipped += steps
            if si_u.shape[0] > 0:
                si_rows(state_x, state_w, cu, cw, hh, si_u, si_v, narrow)
        return bad_x, bad_w, bad_in, n_loads, clipped, ev_total

    return run


def _int16_planes(planes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``planes`` (rows, M) as int16 plus (row, column, remainder word) of each word beyond int16,
    by column, when those are at most ``NARROW_SHARE`` of the words; else ``planes`` and none."""
    none = np.zeros(0, np.int64)
    if planes.dtype.itemsize <= 2:
        return planes, none, none, none
    i16 = np.iinfo(np.int16)
    wide = (planes < i16.min) | (planes > i16.max)
    if np.count_nonzero(wide) > NARROW_SHARE * planes.size:
        return planes, none, none, none
    narrow = np.clip(planes, i16.min, i16.max).astype(np.int16)
    cols, rows = np.nonzero(wide.T)                     # by column (compute index), then row
    rest = planes[rows, cols].astype(np.int64) - narrow[rows, cols]
    return narrow, rows.astype(np.int64), cols.astype(np.int64), rest


def _narrowest(words: np.ndarray) -> np.dtype:
    """Narrowest signed integer dtype holding every word (the coefficient stream is the step's traffic)."""
    m = int(np.abs(words).max()) if words.size else 0
    for dt in (np.int8, np.int16, np.int32):
        if m <= np.iinfo(dt).max:
            return np.dtype(dt)
    return np.dtype(np.int64)


class StencilModel:
    """Bit-exact fixed-point model of a grid program, streamed as 3 x 3 stencil planes.

    ``StencilModel.applicable(prog)`` says whether the program's tap table follows per-axis
    boundary rules (every shipped grid net and card does); otherwise use ``FixedModel``.
    Attributes a reader may want: ``f64`` (which back end runs), ``planes`` (the streamed
    coefficient planes: int16 when at most ``NARROW_SHARE`` of their words are wider, else the
    narrowest type that holds them), ``wide`` (the wider words' remainders, added cell by cell:
    compute index, destination layer, source layer, source offset, start per block, remainder),
    ``bn_*`` (bundles of nine planes run in one pass), ``pair_dots`` (the bundles run as int16
    pair dot products, ``_pair_plan``; the constructor's ``pair_dots`` False keeps the float64
    bundles, True insists), ``pl_scalar`` (which
    of the other taps are registers), ``parallel`` (rows may be split over the cores: the
    constructor's ``parallel``, or by default nets of ``PARALLEL_CELLS`` cells or more on a machine
    with more than one numba thread), ``choice`` (by default on such nets: the
    ``kernel_choice.KernelChoice`` that times the calls and runs the faster of the one-thread and
    the split kernel; None when ``parallel`` was given), ``rows_run`` (the grid rows a step
    computes: whole fixed rows at either end are left out), ``state_dtype`` (the padded state
    buffers' words: int32 when every state and velocity word fits 32 bits). A held tick split over the cores
    (``advance_held``) runs on the model's team of threads (``cnn_array.models.team``, started at
    the first such tick): the caller and workers that wait in the kernel between ticks.

    The model owns the padded state buffers a call runs on, so one model serves one caller at a
    time (two threads advancing the same model at once would share them); states are the caller's.
    """

    def __init__(self, prog: Program, parallel: bool | None = None, pair_dots: bool | None = None):
        bnd = grid_boundary(prog.nbr, prog.grid) if prog.grid is not None else None
        if bnd is None:
            raise ValueError("stencil model: the program is not a grid with per-axis boundary rules; use FixedModel")
        self.prog = prog
        self.dp = prog.datapath
        R, C = self.rows, self.cols = prog.grid
        self.rrule, self.crule = int(Boundary.of(bnd["rows"])), int(Boundary.of(bnd["cols"]))
        L = prog.n_layers
        P = self.pitch = C + 2
        self.shape = (L, R + 2, P)
        # one layer's padded state words in ``_xs`` and ``_ws`` (a dot16 tile may read LANES past the end)
        self._layer_words = (R + 2) * P + LANES
        M = R * P - 2
        pl = self._taps(prog, P)
        self.f64, acc_max = self._bounds(pl)
        word = np.float64 if self.f64 else np.int64
        # bundles: three (source layer, offset) groups that each feed the same three destination
        # layers (every group of a fully coupled 3-layer net); the other planes stream per layer
        groups: dict[tuple, dict] = {}
        for t in pl:
            if not t[1]:
                groups.setdefault((t[2], t[3]), {})[t[0]] = t
        by_dst: dict[tuple, list] = {}
        for key, g in groups.items():
            if len(g) == 3:
                by_dst.setdefault(tuple(sorted(g)), []).append(key)
        bundles = [(dst, keys[i:i + 3]) for dst, keys in by_dst.items() for i in range(0, len(keys) - 2, 3)]
        in_bundle = {id(groups[k][p]) for dst, keys in bundles for k in keys for p in dst}
        rest = [t for t in pl if id(t) not in in_bundle]
        rest.sort(key=lambda t: (t[0], t[1]))                # by layer; streamed planes first
        # streamed planes, in the narrowest dtype that holds their words exactly: float32 (one
        # conversion instruction, exact to 24 bits) on the float64 path, else an integer dtype
        streamed = [groups[k][p] for dst, keys in bundles for p in dst for k in keys] + [t for t in rest if not t[1]]
        big = max((float(np.abs(t[5]).max()) for t in streamed), default=0.0)
        dt = np.dtype(np.float32) if self.f64 and big < 2 ** 24 else \
            _narrowest(np.concatenate([t[5] for t in streamed]) if streamed else np.zeros(0, np.int64))
        # (a program of register taps only gets one row of zeros, never read)
        planes = np.zeros((len(streamed), M) if streamed else (1, 1), dt)
        row = {}
        for r, t in enumerate(streamed):
            planes[r] = self._flat(t[5].reshape(R, C))
            row[id(t)] = r
        # int16 planes when few words are wider (``NARROW_SHARE``): (plane row, compute index,
        # remainder) of those words, by compute index
        self.planes, wide_r, wide_k, wide_rest = _int16_planes(planes)
        self.bn_dst = np.array([dst for dst, keys in bundles], np.int64).reshape(-1, 3)
        self.bn_q = np.array([[k[0] for k in keys] for dst, keys in bundles], np.int64).reshape(-1, 3)
        self.bn_off = np.array([[k[1] for k in keys] for dst, keys in bundles], np.int64).reshape(-1, 3)
        self.bn_row = np.array([[[row[id(groups[k][p])] for k in keys] for p in dst] for dst, keys in bundles],
                               np.int64).reshape(-1, 3, 3)
        # a bundle whose three layers no earlier bundle feeds sets their accumulators instead of
        # adding to zeros (without a bias plane); those layers skip the zeroing pass
        self.bn_set = np.zeros(len(bundles), np.bool_)
        self.lay_set = np.zeros(L, np.bool_)
        fed = set()
        for u, (dst, _) in enumerate(bundles):
            self.bn_set[u] = not fed & set(dst)
            self.lay_set[list(dst)] = self.lay_set[list(dst)] | self.bn_set[u]
            fed |= set(dst)
        self.pl_p = np.array([t[0] for t in rest], np.int64)
        self.pl_scalar = np.array([t[1] for t in rest], np.bool_)
        self.pl_start = np.searchsorted(self.pl_p, np.arange(L + 1)).astype(np.int64)
        self.pl_streamed = np.array([int((~self.pl_scalar[self.pl_p == p]).sum()) for p in range(L)], np.int64)
        self.pl_row = np.array([row.get(id(t), -1) for t in rest], np.int64)
        self.pl_q = np.array([t[2] for t in rest], np.int64)
        self.pl_off = np.array([t[3] for t in rest], np.int64)
        self.pl_value = np.array([t[4] for t in rest], np.int64).astype(word)
        self.n_taps = len(pl)
        sc = prog.self_coef
        has_self_plane = not bool((sc == sc.flat[0]).all())
        self.self_const = word(sc.flat[0])
        self.self_plane = np.stack([self._flat(sc[p].reshape(R, C)) for p in range(L)]).astype(word) \
            if has_self_plane else np.zeros((L, 1), word)
        has_bias = bool(prog.bias.any())
        self.bias = np.stack([self._flat(prog.bias[p].reshape(R, C)) for p in range(L)]).astype(word) \
            if has_bias else np.zeros((L, 1), word)
        threads = numba.get_num_threads()
        if parallel is None:        # auto: large nets measure both kernels and run the faster
            self.parallel = prog.n_cells >= PARALLEL_CELLS and threads > 1
            self.choice = KernelChoice() if self.parallel else None
        else:
            self.parallel, self.choice = bool(parallel), None
        # rows of fixed cells only, at either end of the grid, are left out of the compute range
        # (their words never change; their neighbours still read them)
        live_rows = np.flatnonzero((~prog.fixed).reshape(R, C).any(axis=1))
        self.rows_run = (int(live_rows[0]), int(live_rows[-1]) + 1) if live_rows.size else (0, 0)
        r0, r1 = self.rows_run
        self.span = (r0 * P, (r1 - 1) * P + C) if r1 > r0 else (0, 0)
        span = self.span[1] - self.span[0]
        self.pair_dots, self.pr_plan, self.pairs = self._pair_plan(pair_dots)
        # blocks of about BLOCK words, as many per thread (the rows are split statically); with
        # pair dots a whole number of tiles, so that a tile's index in the tile-major pair planes,
        # (k0 - c_lo + t) / LANES, is exact
        threads = threads if self.parallel else 1
        nb = threads * max(1, round(span / BLOCK / threads))
        self.block = block_length(span, nb, L, np.dtype(word).itemsize)
        if self.pair_dots:
            self.block = -(-self.block // LANES) * LANES
        live = self._flat((~prog.fixed).reshape(R, C))
        self.live_mask = np.where(live, -1, 0).astype(np.int64)    # all ones for a live cell, 0 fixed or halo
        # cells whose words a step leaves alone (fixed cells, halo columns), by block
        self.still_k = np.flatnonzero(~live).astype(np.int64)
        n_blocks = -(-span // self.block)
        bounds = np.minimum(self.span[0] + self.block * np.arange(n_blocks + 1), self.span[1])
        self.still_start = np.searchsorted(self.still_k, bounds).astype(np.int64)
        # the wide words' remainders, by block: (compute index, destination and source layer,
        # source offset, start per block; remainder words)
        tap = np.array([(t[0], t[2], t[3]) for t in streamed], np.int64).reshape(-1, 3)[wide_r]
        self.wide = (wide_k, tap[:, 0].copy(), tap[:, 1].copy(), tap[:, 2].copy(),
                     np.searchsorted(wide_k, bounds).astype(np.int64), wide_rest.astype(word))
        # padded state words of two steps (advance), one flat array per layer: int32 when every
        # state and velocity word fits 32 bits (half the state traffic: at 100 x 100 a thread's
        # half of the net then nearly fits its L2, docs/performance.md), else the kernel's words
        sw = np.int32 if self.dp.narrow else word
        self.state_dtype = np.dtype(sw)
        self._xs = np.zeros((2, L, self._layer_words), sw)
        self._ws = np.zeros((2, L, self._layer_words), sw)
        self._ev_flat = np.zeros(M, np.int64)                # events per cell of the compute range
        # error-feedback remainders of two steps (noise-shaped programs), padded like the state
        self._es = np.zeros((2, 2, L, (R + 2) * P) if self.dp.shaped else (2, 2, 1, 1), word)
        self._load_key: bytes | None = None
        self._load_cache: tuple[np.ndarray, np.ndarray] = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._warned_abandoned = False      # (a split call that ran on one thread: said once)
        self._calls = 0                     # (threads auto: calls so far)
        shaped = self.dp.shaped                              # both fits always checked (_cell_shaped)
        self.layout = (has_self_plane, has_bias, shaped or acc_max > self.dp.a_hi, shaped or self._du_may_overflow())
        # (the one-thread and the split kernel; a kernel compiles or loads at its first call)
        self._runs = tuple(_kernel(self.dp.modes, (self.dp.ef, self.dp.dither), self.f64, self.layout, split,
                                   self.dp.narrow, self.pair_dots) for split in (False, True))
        # the kernel's argument groups that do not change between calls
        self._geom = (self.shape, self.block, self.span[0], self.span[1], self.rrule, self.crule, *self.rows_run,
                      threads)
        self._consts = self._pack_consts()
        self._bufs = (self._xs, self._ws, self._ev_flat, self._es, np.zeros(SYNC_WORDS, np.int64),
                      np.zeros(max(n_blocks, 1), np.int64))        # (events per block of a step)
        # the team argument of a call on the calling thread alone; the held split tick's team of
        # threads (``cnn_array.models.team``), started at its first call
        self._solo = (0, 1, np.zeros(TEAM_WORDS, np.int64), 0)
        self._team: Team | None = None
        # held loads (advance_held): gather buffers for every cell, made at the first held call;
        # ``advance`` passes empty ones (the kernel reads them only when a force is held)
        n = prog.n_cells
        self._hold: tuple | None = None
        none, no_cells = np.zeros((0, 3)), np.zeros(0, np.int64)
        self._not_held = (none, no_cells, no_cells, np.zeros((0, L)), 1.0, 0, 0.0, none, none, 1.0, 1.0, 1.0)
        self.no_trace = trace_buffers(None, 0, 0, L)    # (cells, x, w) of a call that records nothing
        self._no_trace = (0, *self.no_trace)
        self._team_size = min(threads, n_blocks)     # (the held split tick's threads)
        f = prog.formats          # force words and the SI state of a held tick (advance_held)
        self._held_shape = (n, L)
        self._held_consts = (float(prog.f_scale), f.state.frac_bits, math.ldexp(prog.u_scale, -f.state.frac_bits),
                             math.ldexp(prog.u_scale, -f.vel.frac_bits), float(prog.h))

    def _pack_consts(self) -> tuple:
        """The kernel's constants: int64 parts (a header of _HEAD offsets: the bounds of the
        _N_PARTS plan, bundle, mask, still-cell and wide-word arrays that follow it, then the
        bounds of the _N_WORDS parts of the word array), the words (register taps, self and bias
        planes, the remainders of the wide plane words), the coefficient planes, the self
        coefficient, the formats (``Datapath.consts``) and the dither seed."""
        ints = [self.pl_start, self.pl_streamed, self.pl_row, self.pl_q, self.pl_off, self.bn_dst, self.bn_q,
                self.bn_off, self.bn_row, self.bn_set, self.lay_set, self.live_mask, self.still_k, self.still_start,
                *self.wide[:5], self.pr_plan]
        words = [self.pl_value, self.self_plane, self.bias, self.wide[5]]
        assert len(ints) == _N_PARTS and len(words) == _N_WORDS
        head = np.concatenate([np.cumsum([0] + [a.size for a in ints]) + _HEAD, np.cumsum([0] + [a.size for a in words])])
        packed = np.concatenate([head] + [np.asarray(a, np.int64).ravel() for a in ints]).astype(np.int64)
        wconst = np.concatenate([np.asarray(a).ravel() for a in words]).astype(self.pl_value.dtype)
        return (packed, wconst, self.planes, self.pairs, self.self_const, *self.dp.run_time())

    def _pair_plan(self, wanted: bool | None) -> tuple[bool, np.ndarray, np.ndarray]:
        """(whether the bundles run as int16 pair dot products, their plan, the pair planes).

        They do (``cnn_array.models.dot16``) when ``wanted`` is not False, the CPU has the
        instructions, every bundle feeds the same three layers of a second-order net, the planes
        are int16, the state buffers int32 and both int32 sums provably exact; ``wanted`` True
        and any of that missing is refused. The plan has a row per pair of bundle sources: the
        flat index of each in the padded state words (layer x a layer's length + offset); pair k's
        coefficient words for the three destination layers are rows 3 k .. 3 k + 2 of the pair
        planes' tiles (``dot16.pair_planes``). An odd source pairs with a zero plane."""
        none = (False, np.zeros((0, 2), np.int64), np.zeros((1, 1, 1), np.int32))
        if wanted is False:
            return none
        dst = {tuple(d) for d in self.bn_dst}
        why = ("the CPU lacks AVX512-VNNI" if not dot16.available() else
               "the net is not second order" if self.prog.kind != "second_order" else
               "it has no bundles (three source words into three layers)" if not dst else
               "its bundles do not all feed the same three layers" if len(dst) != 1 else
               "its coefficient planes are not int16" if self.planes.dtype != np.int16 else
               "its state words do not fit int32" if not self.dp.narrow else "")
        if not why:         # the bound last: the largest per-cell |coefficient| sum of a destination
            sums = max(float(np.abs(self.planes[self.bn_row[:, j, :].ravel()].astype(np.int64)).sum(axis=0).max())
                       for j in range(3))
            why = "" if dot16.fits(sums, max(-self.dp.s_lo, self.dp.s_hi)) else "its tap sums could leave int32"
        if why:
            if wanted:
                raise ValueError(f"stencil model: pair_dots=True, but {why}; leave pair_dots at None (auto)")
            return none
        src = [(int(self.bn_q[u, i]), int(self.bn_off[u, i]), [int(self.bn_row[u, j, i]) for j in range(3)])
               for u in range(len(self.bn_q)) for i in range(3)]
        if len(src) % 2:
            src.append((src[-1][0], src[-1][1], [-1, -1, -1]))     # (its plane words are zero)
        stride = self._layer_words
        plan, rows = [], []
        for k in range(0, len(src), 2):
            (q0, f0, r0), (q1, f1, r1) = src[k], src[k + 1]
            plan.append((q0 * stride + f0, q1 * stride + f1))
            rows += [(r0[j], r1[j]) for j in range(3)]
        return True, np.array(plan, np.int64), dot16.pair_planes(self.planes, np.array(rows, np.int64),
                                                                 self.planes.shape[1] + dot16.LANES, self.span[0])

    @staticmethod
    def _taps(prog: Program, P: int) -> list[tuple]:
        """The taps a step multiplies, as (layer p, register, source layer q, flat offset, register
        word, per-cell words or None for a register): a tap zero for every cell is left out, one
        with the same word in every cell that has it is a register. A space-invariant program reads
        its register set off its ``register_cell``."""
        L = prog.n_layers
        out = []
        ref = register_cell(prog)
        if ref is not None:
            for p in range(L):
                for q in range(L):
                    for s in range(9):
                        if prog.coef[p, q, ref, s]:
                            out.append((p, True, q, (s // 3 - 1) * P + s % 3 - 1, int(prog.coef[p, q, ref, s]), None))
            return out
        present = prog.nbr >= 0
        for p in range(L):
            for q in range(L):
                for s in range(9):
                    col = prog.coef[p, q, :, s]
                    if not col.any():
                        continue          # zero for every cell: no plane, no multiply
                    vals = col[present[:, s]]
                    scalar = bool(vals.size) and bool((vals == vals[0]).all())
                    out.append((p, scalar, q, (s // 3 - 1) * P + s % 3 - 1, int(vals[0]) if scalar else 0,
                                None if scalar else col))
        return out

    def bytes_per_step(self) -> int:
        """Bytes a step streams over its compute range: the coefficient planes (the bundles' pair
        planes when they run as pair dot products), per-cell self and
        bias words, the state read and written (x, and w for second-order cells; ``state_dtype``),
        padded layout."""
        L, S = self.prog.n_layers, self.span[1] - self.span[0]
        bundles = self.pairs.itemsize * self.pairs.shape[1] if self.pair_dots else \
            self.planes.itemsize * 9 * len(self.bn_dst)                  # (per cell)
        words = (bundles + self.planes.itemsize * int(self.pl_streamed.sum())) * S
        words += self.wide[0].size * (8 * 5 + 8)          # the wide words' remainders and their indices
        per_cell = (self.self_plane.itemsize if self.layout[0] else 0) + (self.bias.itemsize if self.layout[1] else 0)
        words += L * S * per_cell
        state = 2 if self.prog.kind == "second_order" else 1
        return words + 2 * state * L * S * self._xs.itemsize

    def macs_per_step(self) -> int:
        """Multiply-accumulates a step needs: every tap of every live cell, plus its self term
        (fixed cells and the halo columns the loop also computes, and discards, are not counted)."""
        return (self.n_taps + self.prog.n_layers) * int((~self.prog.fixed).sum())

    def _flat(self, a: np.ndarray) -> np.ndarray:
        """(R, C) per-cell values -> the compute range of the padded flat layout (halo entries 0)."""
        R, C, P = self.rows, self.cols, self.pitch
        out = np.zeros((R, P), a.dtype)
        out[:, 1:C + 1] = a
        return out.ravel()[1:R * P - 1]    # compute index 0 is padded flat index P + 1 (row 1, col 1)

    def _bounds(self, pl: list) -> tuple[bool, float]:
        """(float64 path exact, largest |accumulator| any step can produce) from the program's words.

        The float64 path needs every raw word and partial sum below 2**52 in magnitude; the bound
        is the sum over a layer's taps of max |coefficient| x max |source word|, plus bias, input
        and self terms, aligned to the accumulator (and any left shift of a later cast).
        """
        p, f = self.prog, self.prog.formats
        s_max = float(2 ** (f.state.word_bits - 1))                 # |state word| and |input word|
        w_max = float(2 ** (f.vel.word_bits - 1))
        taps = np.zeros(p.n_layers)
        for t in pl:
            taps[t[0]] += (abs(float(t[4])) if t[1] else float(np.abs(t[5]).max())) * s_max
        taps += float(np.abs(p.bias).max(initial=0)) + float(np.abs(p.input_coef).max(initial=0)) * s_max
        sc = float(np.abs(p.self_coef).max(initial=0))
        if p.kind == "first_order":
            acc = float(((taps + sc * s_max) * 2.0 ** self.dp.sh_u).max())
        else:
            acc = float((taps * 2.0 ** self.dp.sh_u + sc * w_max * 2.0 ** self.dp.sh_w).max())
        d, dv = self.dp.d, self.dp.dv
        if self.dp.shaped:                  # remainders and dither: up to 1.5 output LSB more per cast
            acc += 2.0 ** (d + 1)
            w_max += 2.0 ** (dv + 1)
        worst = max(acc * 2.0 ** max(0, -d), w_max * 2.0 ** max(0, -dv))   # left shifts too
        return max(f.state.word_bits, f.vel.word_bits) <= 52 and worst < EXACT_F64, acc

    def _du_may_overflow(self) -> bool:
        """Whether a w word rescaled to the state's fractional bits (the u increment) can leave
        the state format: False when the rescaled velocity range, rounded outward, fits it."""
        f = self.prog.formats
        if self.prog.kind == "first_order":
            return False
        dv = self.dp.dv
        lo = -f.state.max_raw if f.overflow == "saturate_sym" else f.state.min_raw
        return math.floor(f.vel.min_raw / 2.0 ** dv) < lo or math.ceil(f.vel.max_raw / 2.0 ** dv) > f.state.max_raw

    @staticmethod
    def applicable(prog: Program) -> bool:
        """Whether the program can run on the stencil path: a grid with per-axis boundary rules."""
        return prog.grid is not None and grid_boundary(prog.nbr, prog.grid) is not None

    # the same state words and input quantization as the CSR model (they depend on the program only)
    def left_out(self) -> list[str]:
        """What this model leaves out of a step, as report lines: zero taps (no plane),
        whole rows of fixed cells at the ends of the grid (outside the compute range)."""
        R, C = self.prog.grid
        r0, r1 = self.rows_run
        out = [f"{self.prog.n_layers ** 2 * 9 - self.n_taps} of {self.prog.n_layers ** 2 * 9} stencil tap planes "
               "(zero for every cell)"] if self.n_taps < self.prog.n_layers ** 2 * 9 else []
        if r0 > 0 or r1 < R:
            out.append(f"{R - (r1 - r0)} grid rows of fixed cells outside the compute range "
                       f"({(R - (r1 - r0)) * C} cells; rows computed: {r0}..{r1 - 1})")
        return out

    initial = FixedModel.initial
    force_words = FixedModel.force_words

    def _load_index(self, lc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(compute-range index, input coefficient) of each loaded cell; the last answer is kept
        (a haptic loop loads the same contact cell tick after tick)."""
        key = lc.tobytes()
        if self._load_key != key:
            k = _compute_index(lc, self.cols)
            coef = self.prog.input_coef[lc].astype(np.int64) if self.prog.kind == "second_order" \
                else np.zeros(lc.size, np.int64)
            self._load_key, self._load_cache = key, (k, coef)
        return self._load_cache

    def advance(self, state: FixedState, steps: int, load_cells: np.ndarray | None = None,
                load_words: np.ndarray | None = None, trace_every: int = 0,
                trace_cells: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Run ``steps`` steps in place; the interface and results of ``FixedModel.advance``.

        load_words (steps, n_loads, L) are raw input words (a cell listed twice takes its last
        word); returns the traces (rows, L, n_trace) of x and w every ``trace_every`` steps.
        """
        p, L = self.prog, self.prog.n_layers
        C, P = self.cols, self.pitch
        lc, lw = load_arrays(load_cells, load_words, steps, L, p.n_cells, known=self._load_key)
        tc, tu, tw = trace_buffers(trace_cells, trace_every, steps, L)
        if lc.size > 1:
            last = lc.size - 1 - np.unique(lc[::-1], return_index=True)[1]     # last occurrence of each cell
            lc, lw = lc[last], lw[:, last]
        lw = np.ascontiguousarray(lw)           # one kernel specialisation whatever the caller passed
        load_k, load_coef = self._load_index(lc)
        # one kernel call packs the state into the padded buffers (they persist between calls: no
        # allocation or page faults per call), checks every word, runs the steps and unpacks
        ev = np.zeros(steps, np.int64)
        bad = self._call(
            steps, self._geom, self._consts, self._bufs, (state.x, state.w, state.e, int(state.steps)),
            (load_k, load_coef, lw, self._not_held),
            (ev, state.events_per_cell), (int(trace_every), (tc // C + 1) * P + tc % C + 1 if tc.size else tc, tu, tw))
        self._refuse(state, *bad[:3])
        state.book(steps, ev)
        return tu, tw

    def advance_held(self, state: FixedState, steps: int, force: np.ndarray, force_limit: float,
                     u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, int, int, int]:
        """Run ``steps`` steps with the forces ``force`` ((n, 3) N, float64, C order) held on its
        non-zero rows, in one kernel call (a haptic tick): the same words and events as ``advance``
        fed ``force_words`` of those rows every step. A force component beyond ``force_limit`` N (the
        input range) saturates its word and counts as an event of its cell in each step; the SI
        state is written into u (m) and v (m/s), (n, 3) each (second-order programs).

        Returns (events per step, loaded rows, clipped words, sum of the events per step); loaded
        rows -1 - i when row i holds a NaN (no step ran, the state is unchanged)."""
        n, L = self._held_shape
        for name, a in (("force", force), ("u", u), ("v", v)):      # the kernel does not check bounds
            if not ((a.dtype is _F64 or a.dtype == _F64) and a.ndim == 2 and a.shape[0] == n and a.shape[1] >= L
                    and a.flags.c_contiguous):
                raise ValueError(f"stencil model: advance_held needs {name} as a C-order float64 ({n}, 3) array, "
                                 f"got {a.dtype} {a.shape}")
        f_scale, frac, lsb_u, lsb_w, h = self._held_consts
        if self._hold is None:
            self._hold = (np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros((1, n, L), np.int64),
                          np.zeros(n, np.int64), np.zeros((n, L)),
                          np.ascontiguousarray(self.prog.input_coef, np.int64) if self.prog.kind == "second_order"
                          else np.zeros(n, np.int64))
        hk, hc, hw, cells, vals, in_coef = self._hold
        ev = np.zeros(steps, np.int64)
        bad_x, bad_w, bad_in, n_loads, clipped, total = self._call(
            steps, self._geom, self._consts, self._bufs, (state.x, state.w, state.e, int(state.steps)),
            (hk, hc, hw, (force, in_coef, cells, vals, f_scale, frac, float(force_limit), u, v, lsb_u, lsb_w, h)),
            (ev, state.events_per_cell), self._no_trace, held=True)
        if n_loads < 0:
            return ev, n_loads, 0, 0
        if bad_x >= 0 or bad_w >= 0 or bad_in:
            self._refuse(state, bad_x, bad_w, bad_in)
        state.book(steps, ev)
        return ev, n_loads, clipped, total

    def _call(self, steps: int, *args: object, held: bool = False) -> tuple:
        """One kernel call of ``steps`` steps: the split or the one-thread kernel as ``parallel``
        says, or (threads auto on a large net) the one ``choice`` picks, timed for it. A held
        tick (``held``) runs split on the model's team of threads instead of a parallel region."""
        c = self.choice
        if c is None:
            out = self._run(int(self.parallel), steps, args, held)
        else:
            self._calls += 1
            if self._calls == 2:
                # a zero-step call loads (or compiles) the one-thread kernel at the second call (a
                # run of one call never needs it), not in the middle of a run at its first probe (a
                # real-time loop would miss ticks); it packs and unpacks the same words, books nothing
                self._runs[0](0, *args, self._solo)
            k = c.pick()
            t0 = time.perf_counter()
            out = self._run(k, steps, args, held)
            c.record(k, time.perf_counter() - t0, steps)
        if out[0] == ABANDONED:
            # the region had fewer threads than it was built for (numba.set_num_threads lowered,
            # or a scheduler that ran two of its iterations on one thread): no step ran
            if not self._warned_abandoned:
                warnings.warn(f"stencil model: the split kernel's {self._geom[-1]} threads did not all start "
                              "within about 0.1 s, so the call ran on one thread (same words); pass "
                              "threads='one' (parallel=False) to skip the split kernel", RuntimeWarning, stacklevel=3)
                self._warned_abandoned = True
            out = self._run(0, steps, args, held)
        return out

    def _run(self, k: int, steps: int, args: tuple, held: bool) -> tuple:
        """Kernel ``k`` (one thread or split) for one call; a held split call on the team."""
        if k != SPLIT:
            return self._runs[0](steps, *args, self._solo)
        if not held or self._team_size < 2:
            return self._runs[1](steps, *args, self._solo)
        if self._team is None or not self._team.alive:
            geom, consts, bufs, io, loads = args[:5]
            # the workers' own arguments: the shared buffers, no caller's arrays (they use none)
            blank = tuple(np.zeros_like(a[..., :0]) if isinstance(a, np.ndarray) else a for a in io)
            self._team = Team(self._runs[0], (geom, consts, bufs, blank, (*loads[:3], self._not_held),
                                              (np.zeros(0, np.int64), np.zeros(0, np.int64)), self._no_trace),
                              self._team_size)
        return self._runs[0](steps, *args, self._team.master)

    def _refuse(self, state: FixedState, bad_x: int, bad_w: int, bad_in: bool) -> None:
        """ValueError naming the first word a call refused (the kernel ran no step then)."""
        p, f = self.prog, self.prog.formats
        if bad_in:
            raise ValueError(f"stencil model: input words outside the state format {f.state}; "
                             "quantize forces with force_words")
        for name, bad, words, fmt in (("state", bad_x, state.x, f.state), ("velocity", bad_w, state.w, f.vel)):
            if bad >= 0:
                raise ValueError(f"stencil model: {name} word {int(words.flat[bad])} of layer {bad // p.n_cells}, "
                                 f"cell {bad % p.n_cells} is outside the {name} format {fmt}")

