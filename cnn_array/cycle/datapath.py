"""One processing element of the stepped interpreter: memories, line buffer, sequencer, pipeline.

Pipeline (D stages; signals are named by stage): ``fetch`` (the sequencer issues the next
min(K, W) taps of its (cell, layer) — min(K) with coefficients in registers —: coefficient words
from template memory (W words per cycle) or registers, operands from the line buffer or the input
memory, latched into ``fetch_*``), ``mul`` (K products aligned to the accumulator,
``mul_prod<j>``; D - 5 - ceil(log2 K) extra multiplier pipeline stages ``mul2``, ``mul3``, ...),
``tree1`` .. ``tree<ceil(log2 K)>`` (pairwise adder tree; the last level's sum is ``tree_sum``),
``acc`` (64-bit guard accumulator ``acc_value``, seeded with the bias on a (cell, layer)'s first
packet), ``rnd`` (fit into acc_bits, round/saturate into the velocity or state word: ``rnd_word``,
new state ``rnd_u``, ``rnd_w``) and write-back (wires ``wb_valid``, ``wb_addr``, ``wb_u``, ...)
into the bank that is not being read. There is no back-pressure: stalls happen only at issue.
"""
from __future__ import annotations

import math

import numpy as np

from fixedpoint.kernels import cast_word, dither_offset, ef_remainder, fit_word
from fixedpoint.modes import EV_NONE
from cnn_array.cycle.hdl import Module, wrap64
from cnn_array.cycle.schedule import TAP_INPUT, TAP_SELF, Schedule
from templates.datapath import KIND_CHUA_YANG, KIND_FSR, KIND_SYMPLECTIC

__all__ = ["COMPUTE", "PE", "StageRegs"]

COMPUTE = 3        # controller state code (see cnn_array.cycle.system)
_CTRL = {"valid": 1, "cell": 32, "layer": 8, "first": 1, "last": 1, "wb_en": 1, "bias": 64, "xold": 64, "wold": 64}


class StageRegs:
    """The tag registers every pipeline stage carries: ``<stage>_valid``, ``_cell``, ``_layer``, ..."""

    def __init__(self, mod: Module, stage: str):
        self.r = {f: mod.reg(f"{stage}_{f}", wd) for f, wd in _CTRL.items()}

    def q(self, f: str) -> int:
        """This cycle's value of field ``f``."""
        return self.r[f].q

    def follow(self, src: StageRegs) -> None:
        """Take the previous stage's tags at the edge (the packet moves one stage on)."""
        for f, reg in self.r.items():
            reg.d = src.r[f].q


class PE(Module):
    """Processing element ``k``: owns columns [c0, c1) and sweeps them row by row."""

    def __init__(self, k: int, s: Schedule, chip):
        super().__init__(f"pe{k}")
        self.k, self.s, self.chip = k, s, chip
        p, ma = s.prog, s.ma
        self.K, self.W = ma.multipliers_per_pe, ma.template_words_per_cycle
        self.c0, self.c1 = (int(v) for v in s.stripes[k])
        self.width = self.c1 - self.c0
        L, M = p.n_layers, s.rows
        self.cells = s.pe_cell[s.pe_ptr[k]:s.pe_ptr[k + 1]]
        self.ghost = {col: (0 if side == "left" else self.width + 1) for side, col, _ in s.ghosts[k]}
        # memories: two state banks (u or x; w), bias, template stream, saturation-event counters
        self.x_bank = self.mem("x_bank", (2, L, M, self.width + 2))
        self.w_bank = self.mem("w_bank", (2, L, M, self.width + 2))
        self.bias = self.mem("bias_mem", (L, p.n_cells))       # addressed by cell; holds the stripe's
        self.events = self.mem("event_mem", (p.n_cells,))
        # error-feedback remainders (velocity cast, w -> u cast) per cell and layer, read by the
        # round stage and written back with the state words (noise_shaping: error_feedback)
        self.ef = self.mem("ef_mem", (2, L, p.n_cells)) if s.dp.ef else None
        self.bias.data[:, self.cells] = p.bias[:, self.cells]
        T = s.n_taps
        if s.streamed:                                         # per swept cell and layer: T_p words
            lens = np.tile(T, len(self.cells))
            self.base = (np.cumsum(lens) - lens).reshape(len(self.cells), L)
            self.tmpl = self.mem("tmpl_mem", (max(1, int(lens.sum())),), read_words=self.W)
            for e, i in enumerate(self.cells):
                for q in range(L):
                    self.tmpl.data[self.base[e, q]:self.base[e, q] + T[q]] = s.coef_words[i, q, :T[q]]
        self.coef_regs = [tuple(int(v) for v in s.coef_words[0, q, :T[q]]) for q in range(L)]
        # sequencer and performance counters
        self.seq_idx = self.reg("seq_idx", 32)
        self.seq_layer = self.reg("seq_layer", 8)
        self.seq_tap = self.reg("seq_tap", 8)
        self.issued = self.wire("issue_taps", 8)             # taps issued this cycle
        self.tmpl_stall = self.wire("tmpl_stall", 1)
        self.lb_row = self.reg("lb_row", 16)                 # line buffer: rows lb_row - 1 .. lb_row + 1
        self.cnt_busy = self.reg("cnt_busy", 32)
        self.cnt_stall = self.reg("cnt_stall", 32)
        self.cnt_macs = self.reg("cnt_macs", 32)
        self.cnt_events = self.reg("cnt_events", 32)
        # pipeline registers, named by stage
        K = self.K
        self.levels = math.ceil(math.log2(K)) if K > 1 else 0
        n_mul = ma.pipeline_depth - 5 - self.levels + 1
        self.fetch = StageRegs(self, "fetch")
        self.fetch_coef = [self.reg(f"fetch_coef{j}", 64) for j in range(K)]
        self.fetch_opnd = [self.reg(f"fetch_opnd{j}", 64) for j in range(K)]
        self.fetch_shift = [self.reg(f"fetch_shift{j}", 8) for j in range(K)]
        names = ["mul"] + [f"mul{e + 2}" for e in range(n_mul - 1)]
        self.mul = [(StageRegs(self, nm), [self.reg(f"{nm}_prod{j}", 64) for j in range(K)]) for nm in names]
        self.tree = []
        n_sum = K
        for lv in range(1, self.levels + 1):
            n_sum = (n_sum + 1) // 2
            self.tree.append((StageRegs(self, f"tree{lv}"), [self.reg(f"tree{lv}_sum{j}", 64) for j in range(n_sum)]))
        self.tree_sum = self.wire("tree_sum", 64)
        self.acc = StageRegs(self, "acc")
        self.acc_value = self.reg("acc_value", 64)
        self.rnd = StageRegs(self, "rnd")
        self.rnd_word = self.reg("rnd_word", 64)
        self.rnd_u = self.reg("rnd_u", 64)
        self.rnd_w = self.reg("rnd_w", 64)
        self.rnd_events = self.reg("rnd_events", 2)
        self.rnd_ew = self.reg("rnd_ew", 64)
        self.rnd_eu = self.reg("rnd_eu", 64)
        self.wb_valid = self.wire("wb_valid", 1)
        self.wb_addr = self.wire("wb_addr", 32)
        self.wb_layer = self.wire("wb_layer", 8)
        self.wb_u = self.wire("wb_u", 64)
        self.wb_w = self.wire("wb_w", 64)
        dp = s.dp
        self.modes = (dp.rounding, dp.overflow, dp.acc_overflow)
        self.fmt = (dp.s_lo, dp.s_hi, dp.s_bits, dp.v_lo, dp.v_hi, dp.v_bits, dp.a_lo, dp.a_hi, dp.a_bits)

    # ---- structure -------------------------------------------------------------------------
    def lcol(self, col: int) -> int:
        """Local bank column of global column ``col``: 1..width for the stripe, 0 / width+1 ghosts."""
        if self.c0 <= col < self.c1:
            return col - self.c0 + 1
        if col in self.ghost:
            return self.ghost[col]
        raise RuntimeError(f"PE {self.k}: column {col} is neither in its stripe nor a ghost column")

    def load_state(self, x: np.ndarray, w: np.ndarray) -> None:
        """Reset: both banks hold the initial words of the stripe and its ghost columns."""
        M, N = self.s.rows, self.s.cols
        xs, ws = x.reshape(-1, M, N), w.reshape(-1, M, N)
        for col in list(range(self.c0, self.c1)) + list(self.ghost):
            for b in (0, 1):
                self.x_bank.data[b, :, :, self.lcol(col)] = xs[:, :, col]
                self.w_bank.data[b, :, :, self.lcol(col)] = ws[:, :, col]

    def load_ef(self, e: np.ndarray) -> None:
        """Reset: the error-feedback memory holds the remainders ``e`` (2, L, n) of the stripe's cells."""
        if self.ef is not None:
            self.ef.data[:, :, self.cells] = e[:, :, self.cells]

    def peek_ef(self, e: np.ndarray) -> None:
        """Backdoor read of the stripe's error-feedback remainders into ``e`` (2, L, n)."""
        if self.ef is not None:
            e[:, :, self.cells] = self.ef.data[:, :, self.cells]

    def peek_state(self, bank: int, x: np.ndarray, w: np.ndarray) -> None:
        """Backdoor read of bank ``bank``'s stripe into x, w (L, n) (testbench; costs no cycles)."""
        M, N = self.s.rows, self.s.cols
        xs, ws = x.reshape(-1, M, N), w.reshape(-1, M, N)
        xs[:, :, self.c0:self.c1] = self.x_bank.data[bank, :, :, 1:self.width + 1]
        ws[:, :, self.c0:self.c1] = self.w_bank.data[bank, :, :, 1:self.width + 1]

    def done(self, start: bool) -> bool:
        """Whether this PE has issued its whole sweep (combinational, from this cycle's registers)."""
        return (0 if start else self.seq_idx.q) >= len(self.cells)

    def in_flight(self) -> bool:
        """Whether a packet is in any stage before write-back."""
        regs = [self.fetch, self.acc] + [m for m, _ in self.mul] + [t for t, _ in self.tree]
        return any(r.q("valid") for r in regs)

    def _state_word(self, bank, rsel: int, layer: int, cell: int, row: int) -> int:
        """A word through the line buffer: rows row - 1 .. row + 1 (mod M) are resident."""
        r, c = divmod(cell, self.s.cols)
        if (r - row) % self.s.rows not in (0, 1, self.s.rows - 1):
            raise RuntimeError(f"PE {self.k}: line buffer at row {row} has no row {r}")
        return bank.read((rsel, layer, r, self.lcol(c)))

    # ---- one cycle ---------------------------------------------------------------------------
    def comb(self) -> None:
        ctl = self.chip.ctl
        start = ctl.state.q == COMPUTE and ctl.cycle.q == 0
        rsel = ctl.bank_sel.q
        self._issue(ctl.state.q == COMPUTE, start, rsel)
        self._multiply()
        self._tree()
        self._accumulate()
        self._round()
        self._write_back(start, 1 - rsel)

    def _issue(self, compute: bool, start: bool, rsel: int) -> None:
        s = self.s
        idx, p, tap = (0, 0, 0) if start else (self.seq_idx.q, self.seq_layer.q, self.seq_tap.q)
        busy, stall, macs = (0, 0, 0) if start else (self.cnt_busy.q, self.cnt_stall.q, self.cnt_macs.q)
        self.cnt_busy.d, self.cnt_stall.d, self.cnt_macs.d = busy, stall, macs
        self.fetch.r["valid"].d = 0
        if not compute or idx >= len(self.cells):
            return
        i = int(self.cells[idx])
        row = i // s.cols
        self.lb_row.d = row
        T, K = int(s.n_taps[p]), self.K
        take = min(self.W if s.streamed else K, K, T - tap)
        end = tap + take
        if s.streamed:                                       # template memory: W words per cycle
            words = [self.tmpl.read(int(self.base[idx, p]) + tap + j) for j in range(take)]
        else:
            words = self.coef_regs[p][tap:end]
        self.issued.v = take
        # a template stall: this cycle brings the (cell, layer) no whole K-tap packet closer to done
        tstall = -(-(T - tap) // K) == -(-(T - end) // K)
        self.tmpl_stall.v = int(tstall)
        self.cnt_busy.d, self.cnt_stall.d, self.cnt_macs.d = busy + 1, stall + int(tstall), macs + take
        second = s.second_order
        xb, wb, inmem = self.x_bank, self.w_bank, self.chip.inmem
        for j in range(K):
            t = tap + j
            coef = opnd = shift = 0
            if t < end:
                kind = int(s.tap_kind[p, t])
                coef, shift = words[j], s.dp.sh_u
                if kind == TAP_SELF:
                    opnd = self._state_word(wb if second else xb, rsel, p, i, row)
                    shift = s.dp.sh_w if second else s.dp.sh_u
                elif kind == TAP_INPUT:
                    opnd = inmem.force.read((p, i))
                    coef = words[j] if s.streamed else inmem.b.read(i)
                else:
                    src = int(s.prog.nbr[i, s.tap_s[p, t]])
                    if src >= 0:                              # absent neighbours are masked to 0
                        opnd = self._state_word(xb, rsel, int(s.tap_q[p, t]), src, row)
                        if s.dp.kind == KIND_CHUA_YANG:          # first-order output y = f(x)
                            opnd = min(max(opnd, -s.dp.one), s.dp.one)
            self.fetch_coef[j].d, self.fetch_opnd[j].d, self.fetch_shift[j].d = coef, opnd, shift
        tags = self.fetch.r
        tags["valid"].d, tags["cell"].d, tags["layer"].d = 1, i, p
        tags["first"].d, tags["last"].d, tags["wb_en"].d = int(tap == 0), int(end == T), int(not s.prog.fixed[i])
        tags["bias"].d = self.bias.read((p, i)) if tap == 0 else 0
        tags["xold"].d = self._state_word(xb, rsel, p, i, row)
        tags["wold"].d = self._state_word(wb, rsel, p, i, row)
        if end < T:
            self.seq_idx.d, self.seq_layer.d, self.seq_tap.d = idx, p, end
        elif p + 1 < s.n_layers:
            self.seq_idx.d, self.seq_layer.d, self.seq_tap.d = idx, p + 1, 0
        else:
            self.seq_idx.d, self.seq_layer.d, self.seq_tap.d = idx + 1, 0, 0

    def _multiply(self) -> None:
        tags, prod = self.mul[0]
        tags.follow(self.fetch)
        for j in range(self.K):
            prod[j].d = wrap64((self.fetch_coef[j].q * self.fetch_opnd[j].q) << self.fetch_shift[j].q)
        for (tags, prod), (ptags, pprod) in zip(self.mul[1:], self.mul[:-1]):
            tags.follow(ptags)
            for j in range(self.K):
                prod[j].d = pprod[j].q

    def _tree(self) -> None:
        src_tags, vals = self.mul[-1]
        for tags, sums in self.tree:
            tags.follow(src_tags)
            for j in range(len(sums)):
                a = vals[2 * j].q
                sums[j].d = wrap64(a + vals[2 * j + 1].q) if 2 * j + 1 < len(vals) else a
            src_tags, vals = tags, sums
        self.tree_sum.v = vals[0].q

    def _accumulate(self) -> None:
        src, vals = (self.tree[-1] if self.tree else self.mul[-1])
        self.acc.follow(src)
        if src.q("valid"):
            base = (src.q("bias") << self.s.dp.sh_u) if src.q("first") else self.acc_value.q
            self.acc_value.d = wrap64(base + vals[0].q)
            self.acc.r["valid"].d = src.q("last")

    def _round(self) -> None:
        self.rnd.follow(self.acc)
        if not self.acc.q("valid"):
            return
        s = self.s
        rmode, omode, aomode = self.modes
        s_lo, s_hi, s_bits, v_lo, v_hi, v_bits, a_lo, a_hi, a_bits = self.fmt
        xold, wold = self.acc.q("xold"), self.acc.q("wold")
        acc = self.acc_value.q
        where = (self.acc.q("layer"), self.acc.q("cell"))
        index = where[0] * s.prog.n_cells + where[1]
        if self.ef is not None:
            acc += self.ef.read((0, *where))
        if s.dp.dither and s.second_order:
            acc += int(dither_offset(s.dp.seed, self.chip.step_index(), 2 * index, s.dp.d))
        acc, ev1 = fit_word(acc, a_lo, a_hi, a_bits, aomode)
        ev3 = EV_NONE
        if s.second_order:
            new, ev2 = cast_word(acc, s.dp.d, v_lo, v_hi, v_bits, rmode, omode)
            step_w = new if s.dp.kind == KIND_SYMPLECTIC else wold
            if self.ef is not None:
                self.rnd_ew.d = int(ef_remainder(acc, new, s.dp.d, ev2))
                step_w = step_w + self.ef.read((1, *where))
            if s.dp.dither:
                step_w = step_w + int(dither_offset(s.dp.seed, self.chip.step_index(), 2 * index + 1, s.dp.dv))
            du, ev4 = cast_word(step_w, s.dp.dv, s_lo, s_hi, s_bits, rmode, omode)
            if self.ef is not None:
                self.rnd_eu.d = int(ef_remainder(step_w, du, s.dp.dv, ev4))
            u, ev3 = fit_word(xold + int(du), s_lo, s_hi, s_bits, omode)
            ev3 = ev3 if ev3 != EV_NONE else ev4
            w = new
        else:
            new, ev2 = cast_word(acc, s.dp.d, s_lo, s_hi, s_bits, rmode, omode)
            u = min(max(int(new), -s.dp.one), s.dp.one) if s.dp.kind == KIND_FSR else new
            w = wold
        self.rnd_word.d, self.rnd_u.d, self.rnd_w.d = int(new), int(u), int(w)
        self.rnd_events.d = int(ev1 != EV_NONE) + int(ev2 != EV_NONE) + int(ev3 != EV_NONE)

    def _write_back(self, start: bool, wsel: int) -> None:
        count = 0 if start else self.cnt_events.q
        self.cnt_events.d = count
        if not self.rnd.q("valid"):
            return
        cell, layer = self.rnd.q("cell"), self.rnd.q("layer")
        self.wb_valid.v, self.wb_addr.v, self.wb_layer.v = 1, cell, layer
        self.wb_u.v, self.wb_w.v = self.rnd_u.q, self.rnd_w.q
        if not self.rnd.q("wb_en"):
            return                                            # unpruned sweep of a fixed cell
        r, c = divmod(cell, self.s.cols)
        self.x_bank.write((wsel, layer, r, self.lcol(c)), self.rnd_u.q)
        self.w_bank.write((wsel, layer, r, self.lcol(c)), self.rnd_w.q)
        if self.ef is not None:
            self.ef.write((0, layer, cell), self.rnd_ew.q)
            self.ef.write((1, layer, cell), self.rnd_eu.q)
        ev = self.rnd_events.q
        if ev:
            self.events.write(cell, self.events.read(cell) + ev)
            self.cnt_events.d = count + ev
