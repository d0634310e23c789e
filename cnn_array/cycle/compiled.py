"""Compiled run path of the cycle model: one numba call walks the schedule step by step.

For each step it does what the hardware does, in the hardware's order, and accounts every cycle
to its cause: the host bus writes changed force words (HOST_IN), the halo exchange (HALO), then
PE by PE, cell by cell in sweep order, layer by layer. Each issue cycle issues the next min(K, W)
taps (streamed programs: template memory delivers W coefficient words per cycle) or K taps
(coefficients in registers); a cycle that does not bring its (cell, layer) a whole K-tap packet
closer to done is a template-bandwidth stall, exactly max(ceil(T/K), ceil(T/W)) - ceil(T/K) per
update. That issue sequence is the same for every cell of a layer, so it is walked once per layer
per call and each update adds its cycles and stalls. The products are
summed in a 64-bit guard accumulator seeded with the bias, fitted, rounded and written back
exactly as the pipeline's accumulate and round/saturate stages do. The step closes with the
pipeline drain (D - 1), the barrier and the bank swap.

The cell kind, the rounding/overflow modes and the word formats (the program's ``Datapath``)
are frozen in as compile-time constants (``walker``): one specialisation per chip arithmetic and
integrator.
"""
from __future__ import annotations

from functools import cache

import numpy as np
from numba import njit

from fixedpoint.kernels import cast_word, dither_offset, ef_remainder, fit_word
from fixedpoint.modes import EV_NONE
from cnn_array.cycle.schedule import TAP_INPUT, TAP_SELF
from cnn_array.models.fixed import record_trace
from templates.datapath import KIND_CHUA_YANG, KIND_FSR, KIND_SYMPLECTIC, Datapath

__all__ = ["F_BARRIER", "F_COMPUTE", "F_EVENTS", "F_FILL", "F_HALO", "F_HOST", "F_HWORDS", "F_IMBAL", "F_MACS",
           "F_TOTAL", "F_TSTALL", "FIELDS", "walker"]

#: Fields of a per-step cycle record, in column order.
FIELDS = ("total", "compute", "template_stall", "fill", "halo", "barrier", "host_io", "imbalance", "macs",
          "host_words", "events")
(F_TOTAL, F_COMPUTE, F_TSTALL, F_FILL, F_HALO, F_BARRIER, F_HOST, F_IMBAL, F_MACS, F_HWORDS,
 F_EVENTS) = range(len(FIELDS))


@cache
def walker(dp: Datapath, K: int, W: int, streamed: bool):
    """The compiled walk for one program's ``Datapath`` (modes, shifts and word ranges fold into
    the code as constants); so do K, W and whether coefficients stream (the packet arithmetic
    divides by K). One specialisation per chip configuration and integrator, the same rule as
    the stencil back end of the functional model.
    """
    kind, rmode, omode, acc_omode = dp.modes
    sh_u, sh_w, d, dv, s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits, one = dp.consts
    ef, dither, seed = dp.ef, dp.dither, dp.seed

    @njit(cache=True)
    def walk(steps, k0, sched, coefs, state, loads, timing, recs, trace, ev_cell):
        """Advance ``steps`` steps in place on state = (x, w, force, last_words, e), e (2, L, n) the
        error-feedback remainders (used with ``Datapath.ef``, read and written by the update stage
        like x and w); ``k0`` the steps done before this call (the dither's step index); fill the records
        recs = (rec (steps, FIELDS), states x, w after each step or empty); sched = (n_taps,
        tap_kind, tap_q, tap_s, nbr, fixed, pe_ptr, pe_cell); coefs = (coef_words, input_coef,
        bias); timing = (halo, fill, barrier, bus latency, bus words per cycle)."""
        n_taps, tap_kind, tap_q, tap_s, nbr, fixed, pe_ptr, pe_cell = sched
        coef_words, input_coef, bias = coefs
        x, w, force, last_words, e_reg = state
        load_cells, load_words = loads
        halo, fill, barrier, bus_lat, bus_bw = timing
        rec, rec_x, rec_w = recs
        second = kind < 2
        L, n = x.shape
        P = pe_ptr.size - 1
        nl = load_cells.size
        xn = np.empty_like(x)
        wn = np.empty_like(w)
        y = np.empty_like(x)
        # issue schedule of one (cell, layer) update: each cycle issues min(K, W) taps (streamed)
        # or K (registers); a cycle that brings the update no whole K-packet closer is a
        # template stall. The same for every cell of a layer, so it is walked once here.
        layer_cycles = np.zeros(L, np.int64)
        layer_stalls = np.zeros(L, np.int64)
        width = min(K, W) if streamed else K
        for p in range(L):
            T = n_taps[p]
            a = 0
            while a < T:
                take = min(width, T - a)
                if (T - a + K - 1) // K == (T - a - take + K - 1) // K:
                    layer_stalls[p] += 1
                layer_cycles[p] += 1
                a += take
        for k in range(steps):
            # HOST_IN: the host writes the n_loads x L force words when any of them changed
            changed = False
            for t in range(nl):
                for p in range(L):
                    if load_words[k, t, p] != last_words[t, p]:
                        changed = True
            words = 0
            if changed:
                words = nl * L
                for t in range(nl):
                    for p in range(L):
                        force[p, load_cells[t]] = load_words[k, t, p]
                        last_words[t, p] = load_words[k, t, p]
            host = bus_lat + np.int64(np.ceil(words / bus_bw)) if words > 0 else 0
            # operands: u (second order) or the output y = f(x) (first order; y = x for FSR)
            for p in range(L):
                for i in range(n):
                    if kind == KIND_CHUA_YANG:
                        y[p, i] = min(max(x[p, i], -one), one)
                    xn[p, i] = x[p, i]
                    wn[p, i] = w[p, i]
            ops = y if kind == KIND_CHUA_YANG else x
            # COMPUTE: PE by PE, cell by cell, layer by layer, packet by packet
            c_max = np.int64(-1)
            c_min = np.int64(1) << 62
            crit_stall = 0
            macs = 0
            n_ev = 0
            for pe in range(P):
                cyc = 0
                stall = 0
                for e in range(pe_ptr[pe], pe_ptr[pe + 1]):
                    i = pe_cell[e]
                    row = i if streamed else 0
                    for p in range(L):
                        T = n_taps[p]
                        # products by binary point: taps on u / y / F, and the self tap on w;
                        # aligned to the accumulator once the update's packets are issued
                        base_u = bias[p, i]
                        base_w = 0
                        for t in range(T):
                            tk = tap_kind[p, t]
                            if tk == TAP_SELF:
                                if second:
                                    base_w += coef_words[row, p, t] * w[p, i]
                                else:
                                    base_u += coef_words[row, p, t] * x[p, i]
                            elif tk == TAP_INPUT:
                                c = coef_words[row, p, t] if streamed else input_coef[i]
                                base_u += c * force[p, i]
                            else:
                                src = nbr[i, tap_s[p, t]]
                                if src >= 0:
                                    base_u += coef_words[row, p, t] * ops[tap_q[p, t], src]
                        cyc += layer_cycles[p]
                        stall += layer_stalls[p]
                        acc = (base_u << sh_u) + (base_w << sh_w)
                        macs += T
                        if fixed[i]:
                            continue                 # unpruned sweep: computed, not written back
                        if ef:
                            acc += e_reg[0, p, i]
                        if dither:
                            acc += dither_offset(seed, k0 + k, 2 * (p * n + i), d)
                        acc, ev1 = fit_word(acc, a_lo, a_hi, a_bits, acc_omode)
                        ev3 = EV_NONE
                        if second:
                            new, ev2 = cast_word(acc, d, v_lo, v_hi, v_bits, rmode, omode)
                            wn[p, i] = new
                            step_w = new if kind == KIND_SYMPLECTIC else w[p, i]
                            if ef:
                                e_reg[0, p, i] = ef_remainder(acc, new, d, ev2)
                                step_w += e_reg[1, p, i]
                            if dither:
                                step_w += dither_offset(seed, k0 + k, 2 * (p * n + i) + 1, dv)
                            du, ev4 = cast_word(step_w, dv, s_lo, s_hi, s_bits, rmode, omode)
                            if ef:
                                e_reg[1, p, i] = ef_remainder(step_w, du, dv, ev4)
                            xn[p, i], ev3 = fit_word(x[p, i] + du, s_lo, s_hi, s_bits, omode)
                            ev3 = ev3 if ev3 != EV_NONE else ev4
                        else:
                            new, ev2 = cast_word(acc, d, s_lo, s_hi, s_bits, rmode, omode)
                            xn[p, i] = min(max(new, -one), one) if kind == KIND_FSR else new
                        ev = (ev1 != EV_NONE) + (ev2 != EV_NONE) + (ev3 != EV_NONE)
                        if ev:
                            ev_cell[i] += ev
                            n_ev += ev
                if cyc > c_max:
                    c_max = cyc
                    crit_stall = stall
                if cyc < c_min:
                    c_min = cyc
            # BARRIER: the banks swap
            x[:, :] = xn
            w[:, :] = wn
            rec[k, F_COMPUTE] = c_max
            rec[k, F_TSTALL] = crit_stall
            rec[k, F_FILL] = fill
            rec[k, F_HALO] = halo
            rec[k, F_BARRIER] = barrier
            rec[k, F_HOST] = host
            rec[k, F_IMBAL] = c_max - c_min
            rec[k, F_MACS] = macs
            rec[k, F_HWORDS] = words
            rec[k, F_EVENTS] = n_ev
            rec[k, F_TOTAL] = host + halo + c_max + fill + barrier
            if rec_x.shape[0] > 0:
                rec_x[k] = x
                rec_w[k] = w
            record_trace(k, x, w, trace)
        return steps

    return walk
