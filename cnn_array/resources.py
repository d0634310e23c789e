"""Analytic resource model of the reference RTL on a Lattice ECP5, calibrated against Yosys.

For sweeps, where synthesizing every point would take minutes each, :func:`estimate` predicts from
the RTL parameters (:func:`cnn_array.rtl_verify.rtl_params`) what ``synth_ecp5`` produces:

* **memories** (exact): every memory of the design with its depth, width, ports and contents
  (RAM or ROM) is listed by :func:`memories`; each goes where Yosys's ``memory_libmap`` puts it:
  the cheapest of block RAM (DP16KD / PDPW16KD, cost 128 per block, the best of its 1/2/4/9/18/36-bit
  configurations), distributed RAM (TRELLIS_DPR16X4 16 x 4, cost 4 per cell; RAM only) and soft
  logic (cost 1 per bit of RAM, 1/16 per bit of ROM); memories with an asynchronous or more than
  one write port go to flip-flops. Those costs are Yosys's (techlibs/lattice/*.txt and the pass
  defaults).
* **multipliers** (exact): one CB x OPW-bit product per lane, split by ``mul2dsp`` into 18 x 18
  MULT18X18D blocks (signed chunks of 18 and 17 bits).
* **LUTs, flip-flops, carry cells** (calibrated): linear in counts that follow the RTL's structure
  (lanes, operand and accumulator widths, pipeline registers, halo buffers, tap-list size), with
  coefficients fitted by least squares to the calibration grid (:mod:`cnn_array.synth_grid`);
  ``cnnchip bench synth`` reports the error per resource (docs/synthesis.md).

Public API: :data:`COEF`, :func:`derived`, :func:`reading_lanes`, :func:`memories`, :func:`map_memory`,
:func:`lane_roms`, :func:`program_shape`, :func:`dsp_blocks`, :func:`features`, :func:`estimate`,
:func:`fit`.
"""
from __future__ import annotations

import math

import numpy as np

from cnn_array.rtl_verify import lane_entries
from templates.datapath import remainder_widths

__all__ = ["COEF", "derived", "dsp_blocks", "estimate", "features", "fit", "halo_layers", "lane_roms", "map_memory",
           "memories",
           "program_shape", "reading_lanes"]

BRAM_COST, LUTRAM_COST = 128.0, 4.0
LOGIC_COST_RAM, LOGIC_COST_ROM = 1.0, 1.0 / 16.0
#: DP16KD (true dual port) and PDPW16KD (pseudo dual port, 36 bits) configurations: width -> depth
BRAM_CONFIGS = {1: 16384, 2: 8192, 4: 4096, 9: 2048, 18: 1024}
PDP_CONFIGS = {36: 512}


def _clog2(v: int) -> int:
    return max(0, (int(v) - 1).bit_length())


def _abits(v: int) -> int:
    return _clog2(v) if v > 1 else 1


def derived(p: dict[str, int]) -> dict[str, int]:
    """The RTL's derived widths and sizes (``rtl/cnn_pe.v`` localparams) from its parameters."""
    d = dict(p)
    K, W, SV, L = p["K"], p["W"], p["SV"], p["L"]
    G = W if SV and W < K else K
    ROWS, COLS, P = p["ROWS"], p["COLS"], p["P"]
    SF, VF, CF, TK = p["SF"], p["VF"], p["CF"], p["TK"]
    AF = max(CF + TK + SF, CF + VF)
    SH_U, SH_W = AF - CF - TK - SF, AF - CF - VF
    OPW = max(p["SB"], p["VB"])
    TMAX = p["TMAX"]
    aw0 = max(p["CB"] + OPW - 2 + max(SH_U, SH_W), p["AB"] - 1 + SH_U if p["HAS_BIAS"] else 0) + _clog2(TMAX) + 3
    d.update(G=G, A=_clog2(K), OPW=OPW, AW=min(aw0, 64), NG=-(-TMAX // G), HALO=L * ROWS, NRU=max(G, p["HW"]),
             N=ROWS * COLS, SWS=[(k + 1) * COLS // P - k * COLS // P for k in range(P)],
             LANES=-(-p["BUS_NUM"] // p["BUS_DEN"]), TCL=int(bool(SV or p["HAS_INPUT"])))
    second = p["KIND"] < 2
    ewb, eub = remainder_widths(AF - (VF if second else SF), VF - SF)
    d["EWB"], d["EUB"] = (ewb, eub) if p["EF"] else (1, 1)
    return d


def reading_lanes(rom: np.ndarray, ntaps: np.ndarray, G: int, HW: int = 0) -> int:
    """u copies the lanes need (``rtl_verify.tap_lists`` words, G lanes, HW halo words per cycle):
    a lane whose taps include a template tap (type 3) reads u, and so do the first HW lanes (the
    halo sender); lanes whose neighbour addresses are the same in every (layer, group) share one
    copy (a synthesizer merges the identical memories)."""
    ent = lane_entries(rom, ntaps, G)
    sigs = set()
    for g in range(G):
        if g < HW or ((ent[:, :, g] & 3) == 3).any():
            sigs.add((g if g < HW else -1, tuple(((ent[:, :, g] >> 2) & 0x3FF).ravel().tolist())))
    return len(sigs) + max(HW - G, 0)             # halo-sender copies past the lanes


def halo_layers(rom: np.ndarray, ntaps: np.ndarray, G: int) -> int:
    """Halo layers the lanes can select, summed over lanes: for each lane, the distinct source
    layers q of its template taps in the left or right column of the 3 x 3 stencil (a lane selects
    among M rows of each such layer's halo column; the others never read the halo)."""
    ent = lane_entries(rom, ntaps, G)
    side = ((ent & 3) == 3) & ((((ent >> 8) & 15) % 3) != 1)
    q = (ent >> 2) & 63
    return int(sum(len(set(q[:, :, g][side[:, :, g]].tolist())) for g in range(G)))


def lane_roms(images: dict[str, np.ndarray], P: int, width: int) -> list[list[int]]:
    """Per PE, the width of each distinct lane ROM of ``rtl_verify.lane_images`` (``width``-bit
    words) after synthesis: bit columns constant over the ROM are no storage (Yosys removes them),
    and identical ROMs are one memory."""
    out = []
    for k in range(P):
        seen = {}
        for n in sorted(images):
            if n.startswith(f"tm_p{k:02d}_"):
                w = images[n].astype(np.int64) & ((1 << width) - 1)
                cols = (w[:, None] >> np.arange(width)[None, :]) & 1
                varying = cols.min(axis=0) != cols.max(axis=0)
                seen.setdefault(w.tobytes(), int(varying.sum()))
        out.append([v for v in seen.values() if v > 0])
    return out


def program_shape(case, params: dict[str, int]) -> dict:
    """The program-dependent counts :func:`memories` needs, from an ``rtl_verify.RtlCase`` and its
    parameters: ``u_copies`` (:func:`reading_lanes`) and ``lane_roms`` (:func:`lane_roms`)."""
    from cnn_array.rtl_verify import lane_images, tap_lists
    from templates.export import export_manifest
    d = derived(params)
    rom, ntaps = tap_lists(case.program, export_manifest(case.program))
    return {"u_copies": reading_lanes(rom, ntaps, d["G"], d["HW"] if d["P"] > 1 else 0),
            "halo_layers": halo_layers(rom, ntaps, d["G"]),
            "lane_roms": lane_roms(lane_images(case.program, params, rom, ntaps), d["P"], d["CB"])}


def memories(p: dict[str, int], shape: dict | None = None) -> list[dict]:
    """Every memory of ``cnn_chip`` for parameters ``p``: name, depth, width, kind (ram / rom), read
    ports synchronous or not, write ports, copies. ``shape``: ``{"u_copies": reading_lanes(...),
    "lane_roms": lane_roms(...)}`` of the program (default: every lane, an upper bound)."""
    d = derived(p)
    shape = shape or {}
    L, ROWS, N, G = d["L"], d["ROWS"], d["N"], d["G"]
    out = []

    def add(name: str, depth: int, width: int, kind: str, sync: bool, writes: int, copies: int = 1) -> None:
        out.append({"name": name, "depth": int(depth), "width": int(width), "kind": kind, "sync": sync,
                    "writes": writes, "copies": int(copies)})
    for k, sw in enumerate(d["SWS"]):
        mem = 2 * L * ROWS * sw
        # one copy per distinct reading lane (reading_lanes) plus the cell's own
        used = shape.get("u_copies", max(min(G, d["TMAX"]), d["HW"] if d["P"] > 1 else 0))
        add(f"pe{k}.u", mem, d["SB"], "ram", True, 1, used + 1)
        add(f"pe{k}.w", mem, d["VB"], "ram", True, 1)
        if d["EF"]:
            add(f"pe{k}.ew", L * ROWS * sw, d["EWB"], "ram", True, 1)
            add(f"pe{k}.eu", L * ROWS * sw, d["EUB"], "ram", True, 1)
        add(f"pe{k}.live", ROWS * sw, _abits(ROWS) + _abits(sw), "ram", False, 1)
        if d["P"] > 1:
            add(f"pe{k}.halo", d["HALO"], d["SB"], "ram", False, d["HW"], 2)
        if not d["SV"]:
            add(f"pe{k}.creg", L * d["TMAX"], d["CB"], "ram", False, G)
        add(f"pe{k}.taps", L * d["TMAX"], 12, "rom", False, 0)
        if d["HAS_COEF"] or d["HAS_SELF"] or d["HAS_INPUT"]:
            depth = (ROWS * sw if d["TCL"] else 1) * L * d["NG"]
            for i, width in enumerate(shape["lane_roms"][k] if "lane_roms" in shape else [d["CB"]] * G):
                add(f"pe{k}.lane{i}", depth, width, "rom", True, 0)
        if d["HAS_NBR"]:
            add(f"pe{k}.nbr", N * 9, d["NBW"], "rom", True, 0, G)
        if d["HAS_BIAS"]:
            add(f"pe{k}.bias", N * d["BIAS_LS"], d["AB"], "rom", True, 0)
        if d["HAS_FIXED"]:
            add(f"pe{k}.fixed", N, 1, "rom", True, 0)
        if d["HAS_INPUT"]:
            add(f"pe{k}.force", N * L, d["SB"], "ram", True, d["LANES"])
    return out


def _option(depth: int, width: int, unit_depth: int, unit_width: int, cell_cost: float) -> tuple[float, int]:
    """memory_libmap's cost of depth x width in cells of unit_depth x unit_width, and the cells:
    cell cost per cell, plus 0.5 per read-mux input bit and 0.5 per write-enable demux output
    (passes/memory/memory_libmap.cc, FACTOR_MUX / FACTOR_DEMUX)."""
    rows = math.ceil(depth / unit_depth)
    cost = cell_cost * math.ceil(rows * width / unit_width) + 0.5 * (rows - 1) * width + (0.5 * rows if rows != 1 else 0.0)
    return cost, rows * math.ceil(width / unit_width)     # the cells emitted: whole cells per row


def map_memory(m: dict) -> dict:
    """Where Yosys puts one copy of memory ``m``: ``{"to": bram|lutram|logic|ff, "blocks", "cells",
    "bits"}``, the cheapest option under memory_libmap's costs (block RAM needs synchronous reads,
    distributed RAM holds RAM only, logic costs per bit)."""
    bits = m["depth"] * m["width"]
    if m["writes"] > 1 or (m["kind"] == "ram" and not m["sync"] and m["writes"] == 0):
        return {"to": "ff", "blocks": 0, "cells": 0, "bits": bits}
    options = {"logic": ((LOGIC_COST_ROM if m["kind"] == "rom" else LOGIC_COST_RAM) * bits, 0)}
    if m["sync"]:
        options["bram"] = min(_option(m["depth"], m["width"], d, w, BRAM_COST)
                              for w, d in {**BRAM_CONFIGS, **PDP_CONFIGS}.items())
    if m["kind"] == "ram":
        options["lutram"] = _option(m["depth"], m["width"], 16, 4, LUTRAM_COST)
    to = min(options, key=lambda k: options[k][0])
    cells = options[to][1]
    return {"to": "ff" if to == "logic" and m["kind"] == "ram" else to,
            "blocks": cells if to == "bram" else 0, "cells": cells if to == "lutram" else 0, "bits": bits}


def dsp_blocks(a_bits: int, b_bits: int) -> int:
    """MULT18X18D blocks of one signed a x b-bit multiplier (mul2dsp: 18-bit signed top chunk, 17-bit
    unsigned lower chunks)."""
    def chunks(w: int) -> int:
        return 1 if w <= 18 else 1 + math.ceil((w - 18) / 17)
    if a_bits < 2 or b_bits < 2:
        return 0
    return chunks(a_bits) * chunks(b_bits)


def features(p: dict[str, int], shape: dict | None = None) -> dict[str, float]:
    """The structural counts the calibrated resources are linear in (whole chip). U = min(G, TMAX)
    lanes ever issue a tap; the others' operand logic goes (their multipliers stay); the lanes select
    among H halo columns in all (``shape["halo_layers"]``, default U L)."""
    d = derived(p)
    P, K = d["P"], d["K"]
    U = min(d["G"], d["TMAX"])
    H = (shape or {}).get("halo_layers", U * d["L"])
    halo = d["HALO"] * d["SB"] * 2 if P > 1 else 0              # both halo buffers, bits
    column = d["ROWS"] * d["SB"] * 2 if P > 1 else 0            # one layer's column on both sides
    return {
        "pe": float(P),                                          # per-PE control and issue logic
        "lane": float(P * U),                                    # per lane: decode, boundary rules
        "lane_taps": float(P * U * d["L"] * d["NG"] * 12),       # its share of the tap lists
        "lane_halo": float(P * H * column),                      # the halo words the lanes can select
        "operand": float(P * U * (d["OPW"] + d["CB"])),          # operand / coefficient select
        "tree": float(P * K * d["AW"]),                          # adder tree and accumulator
        "update": float(P * (d["AB"] + d["SB"] + d["VB"])),     # round / saturate stage
        "pipe": float(P * (d["A"] + 1) * (d["SB"] + d["VB"])),  # own words down the pipeline
        "halo": float(P * halo),                                 # halo buffers (flip-flops)
        "shaping": float(P * (d["EF"] + d["DITHER"]) * (d["AB"] + d["SB"] + d["VB"])),  # remainders, dither
    }


#: Calibrated coefficients per resource over :func:`features` plus the memories left to soft logic
#: (``mem_lut``, LUTs per 16 ROM bits) and flip-flops (``mem_ff``, bits): fitted by :func:`fit` (every
#: relative error at most 14 %, their sum smallest) on the
#: 15 points of cnn_array.synth_grid.POINTS (13 grid points, the shipped Fig. 3 and Fig. 4 programs)
#: against Yosys 0.71 ``synth_ecp5`` (``cnnchip bench synth`` prints a refit beside them;
#: docs/synthesis.md has the errors).
COEF: dict[str, dict[str, float]] = {
    "lut": {"lane": 29.8465, "lane_halo": 1.37303, "lane_taps": 0.358614, "mem_lut": 0.574477,
           "operand": 1.38614, "pe": 711.687, "shaping": 0.270756},
    "ff": {"halo": 0.991471, "lane": 44.7385, "lane_halo": 0.0175036, "pe": 212.913, "pipe": 3.20282,
          "shaping": 1.3436, "tree": 0.569772, "update": 2.88742},
    "carry": {"lane": 42.6147, "lane_halo": 0.0277677, "pe": 360.346, "pipe": 0.445605, "shaping": 3.58364},
}


def _terms(p: dict[str, int], shape: dict | None) -> tuple[dict[str, float], dict[str, int]]:
    """(:func:`features` plus the memories left to flip-flops and soft logic, the exact resources)."""
    d = derived(p)
    exact = {"dsp": d["P"] * d["G"] * dsp_blocks(d["CB"], d["OPW"]), "bram_blocks": 0, "bram_bits": 0, "lutram": 0}
    f = features(p, shape)
    f["mem_ff"] = f["mem_lut"] = 0.0
    for m in memories(p, shape):
        where = map_memory(m)
        n = m["copies"]
        if where["to"] == "bram":
            exact["bram_blocks"] += n * where["blocks"]
            exact["bram_bits"] += n * where["bits"]
        elif where["to"] == "lutram":
            exact["lutram"] += n * where["cells"]
        elif where["to"] == "ff":
            f["mem_ff"] += n * where["bits"]
        else:
            f["mem_lut"] += n * where["bits"] / 16.0
    return f, exact


def estimate(p: dict[str, int], shape: dict | None = None,
             coef: dict[str, dict[str, float]] | None = None) -> dict[str, int]:
    """Predicted ECP5 resources of ``cnn_chip`` for RTL parameters ``p`` (``shape``: the program's
    reading lanes and distinct lane ROMs, :func:`program_shape`): lut, ff, carry, dsp,
    bram_blocks, bram_bits, lutram."""
    coef = COEF if coef is None else coef
    f, out = _terms(p, shape)
    for r in ("lut", "ff", "carry"):
        out[r] = int(round(sum(c * f.get(k, 0.0) for k, c in coef.get(r, {}).items())))
    return out


def fit(points: list[tuple[dict[str, int], dict | None, dict[str, int]]],
        cap: float = 0.14) -> dict[str, dict[str, float]]:
    """Non-negative coefficients of lut, ff and carry over the model's terms, from ``(params,
    program shape, synthesized totals)`` triples: the smallest sum of relative errors whose largest
    relative error is at most ``cap`` (a linear program); when no fit reaches ``cap``, the cap is
    the smallest largest error any fit reaches (the minimax fit), plus 1 %."""
    from scipy.optimize import linprog
    rows = [_terms(p, shape)[0] for p, shape, _ in points]
    names = sorted(rows[0])
    X = np.array([[r[n] for n in names] for r in rows])
    n, k = X.shape
    coef = {}
    for res in ("lut", "ff", "carry"):
        y = np.maximum(np.array([float(t[res]) for _, _, t in points]), 1.0)
        A = X / y[:, None]                                   # relative: A c - 1 = error
        # minimax: min t, -t <= A c - 1 <= t
        mm = linprog(np.r_[np.zeros(k), 1.0], A_ub=np.block([[A, -np.ones((n, 1))], [-A, -np.ones((n, 1))]]),
                     b_ub=np.r_[np.ones(n), -np.ones(n)], bounds=[(0, None)] * (k + 1), method="highs")
        lim = max(cap, float(mm.x[k]) + 0.01)
        # min sum e, -e <= A c - 1 <= e, e <= lim
        l1 = linprog(np.r_[np.zeros(k), np.ones(n)],
                     A_ub=np.block([[A, -np.eye(n)], [-A, -np.eye(n)]]), b_ub=np.r_[np.ones(n), -np.ones(n)],
                     bounds=[(0, None)] * k + [(0, lim)] * n, method="highs")
        c = l1.x[:k] if l1.success else mm.x[:k]
        coef[res] = {nm: float(v) for nm, v in zip(names, c) if v > 1e-9}
    return coef
