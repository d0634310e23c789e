"""Build and run the Verilog reference design (``rtl/``) on a program; compare it with the reference.

The RTL loads the ``$readmemh`` images of :func:`templates.export.export` plus a few run files
written here: ``taps.hex`` / ``ntaps.hex`` (each layer's tap list in issue order, from the
manifest's offset table: the controller's program), ``x0.hex`` / ``w0.hex`` (initial state,
``addr = cell * L + layer``), ``nwords.hex`` / ``forces.hex`` (how many words the host writes
before each step and those words, ``{cell * L + layer, force word}``) and ``cnn_config.vh``
(every Verilog parameter). The testbench ``rtl/tb_cnn.v``
dumps every state word and the cycle count of every step; :func:`first_mismatch` compares them
with the reference, the cycle model ``cnn_array.cycle`` (whose totals follow the closed form
``microarch.step_cycles``, docs/microarch.md). The RTL level (``cnn_array.levels.rtl``) runs this
machinery behind the level interface.

Public API: :class:`RtlCase`, :class:`Trace`, :class:`Mismatch`, :func:`case_from_scene`,
:func:`default_scene`, :func:`random_state`, :func:`with_microarch`, :func:`check_supported`,
:func:`tap_lists`, :func:`rtl_params`, :func:`prepare`, :func:`build`, :func:`run_built`,
:func:`simulate`, :func:`reference`, :func:`first_mismatch`, :func:`lint`.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from cnn_array.microarch import MicroArch, active_taps, space_variant
from templates.yamlio import load_yaml
from templates.atomic import write_bytes_atomic, write_text_atomic
from templates.export import Memory, export, export_manifest, hex_image, memories
from templates.datapath import KINDS, Boundary
from templates.program import BOUNDARY_RULES, Program, grid_table

if TYPE_CHECKING:
    from cnn_array.scene import Scene

__all__ = ["build", "case_from_problem", "case_params", "case_from_scene", "check_supported", "DEFAULT_SCENE",
           "default_scene", "first_mismatch", "lint",
           "Mismatch", "prepare", "random_state", "reference", "RTL_DIR", "rtl_params", "RTL_SOURCES", "RtlCase",
           "run_built", "simulate", "SIMULATORS", "tap_lists", "TB_WAIVERS", "TESTBENCH", "Trace", "TYPE_INPUT",
           "TYPE_SELF", "TYPE_TAP", "with_microarch"]

RTL_DIR = Path(__file__).resolve().parents[1] / "rtl"
RTL_SOURCES = ("cnn_chip.v", "cnn_ctrl.v", "cnn_bus.v", "cnn_tmem.v", "cnn_pe.v", "cnn_update.v")
TESTBENCH = "tb_cnn.v"
SIMULATORS = ("iverilog", "verilator")
TYPE_SELF, TYPE_INPUT, TYPE_TAP = 1, 2, 3
#: Verilator warnings waived for the (non-synthesizable) testbench only: its integer loop variables
#: drive narrow address ports. The design itself lints clean under -Wall without waivers.
TB_WAIVERS = ("-Wno-WIDTH",)
DEFAULT_SCENE = """\
# verify-rtl default: a small clamped plane, second order, 3 layers (RTL simulation is slow)
name: rtl-plane-6x6x3
description: 6 x 6 plane, first row clamped, pulled at the far corner
mesh: {generator: plane, rows: 6, cols: 6, size: [0.05, 0.05], dim: 3}
material: {E: 1.0e4, nu: 0.3, thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}
operator: navier
fixed: {rows: [0]}
loads:
  - {vertex: 35, force: [0.0, 0.2, 0.05], profile: {kind: ramp, t_ramp: 0.002}}
chip: falcon-fpga
integrator: symplectic_euler
dt: 2.0e-4
duration: 0.004
model: fixed
outputs: [u, v]
"""


@dataclass
class RtlCase:
    """What one RTL run simulates: a grid program on a micro-architecture, from a state, with loads."""

    name: str
    program: Program
    ma: MicroArch
    x0: np.ndarray            # (L, n) int64 initial u (or x) words
    w0: np.ndarray            # (L, n) int64 initial w words
    load_cells: np.ndarray    # (n_loads,) int64 cells the host writes forces to
    load_words: np.ndarray    # (steps, n_loads, L) int64 force words (state format)
    steps: int

    def host_words(self) -> np.ndarray:
        """(steps,) words the host writes before each step: all n_loads x L force words of a
        second-order program when any of them changed since its last write (zeros before the
        first), else none -- the host rule of the cycle model (``cnn_array.cycle``)."""
        if self.program.kind != "second_order" or self.load_cells.size == 0:
            return np.zeros(self.steps, np.int64)
        # the host's last write always equals the previous step's words (written or unchanged)
        prev = np.concatenate([np.zeros_like(self.load_words[:1]), self.load_words[:-1]])
        changed = (self.load_words != prev).reshape(self.steps, -1).any(axis=1)
        return np.where(changed, self.load_words[0].size, 0).astype(np.int64)


@dataclass
class Trace:
    """Per-step result of a model: words after each step and the step's cycle count."""

    u: np.ndarray             # (steps, L, n) int64
    w: np.ndarray             # (steps, L, n) int64
    cycles: np.ndarray        # (steps,) int64 cycles at the chip clock
    events: np.ndarray | None  # (steps,) saturation/wrap events, None when the model has none
    source: str               # what produced it
    selfcheck: str = ""       # the RTL testbench's verdict line ("tb_cnn: PASS ..." / "tb_cnn: FAIL ...")

    @property
    def selfcheck_failed(self) -> bool:
        """Whether the testbench's own checks (cycle counters, closed form, fixed cells) failed."""
        return bool(self.selfcheck) and "PASS" not in self.selfcheck


@dataclass(frozen=True)
class Mismatch:
    """The first disagreement between the reference and the RTL."""

    step: int                 # 0-based step
    what: str                 # "u", "w", "cycles" or "events"
    cell: int | None
    layer: int | None
    expected: int
    got: int

    def __str__(self) -> str:
        at = f"step {self.step}" + (f", cell {self.cell}, layer {self.layer}" if self.cell is not None else "")
        return f"{at}: {self.what} expected {self.expected}, got {self.got}"


# ----------------------------------------------------------------------------------- scenes

def default_scene() -> Scene:
    """The small inline plane scene verify-rtl runs without a SCENE argument."""
    from cnn_array.scene import load_scene
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rtl-plane-6x6x3.yaml"
        path.write_text(DEFAULT_SCENE)
        return load_scene(str(path))


def _resized_scene(name: str | None, rows: int | None, cols: int | None) -> Scene:
    """Load a scene; with rows/cols, regenerate a generator mesh (loads and fixed ids follow the
    grid position, clamped into the new grid) or crop an image scene's input."""
    from cnn_array.scene import load_scene, resolve
    if name is None:
        text, where = DEFAULT_SCENE, "rtl-plane-6x6x3"
    else:
        path = resolve(name)
        text, where = path.read_text(), str(path)
    if rows is None and cols is None:
        return default_scene() if name is None else load_scene(name)
    data = load_yaml(text, where)
    if "template" in data:
        sc = load_scene(name)
        R, C = rows or sc.image.shape[0], cols or sc.image.shape[1]
        if sc.image.shape[0] < R or sc.image.shape[1] < C or R < 3 or C < 3:
            raise ValueError(f"{where}: --rows/--cols {R} x {C} must lie in 3..{sc.image.shape[0]} x "
                             f"3..{sc.image.shape[1]} (the input image is cropped)")
        sc.image = sc.image[:R, :C].copy()
        return sc
    mesh = data.get("mesh", {})
    if not (isinstance(mesh, dict) and "rows" in mesh and "cols" in mesh and "generator" in mesh):
        raise ValueError(f"{where}: --rows/--cols need a generated grid mesh (mesh: {{generator, rows, cols}})")
    old_c = int(mesh["cols"])
    R, C = int(rows or mesh["rows"]), int(cols or mesh["cols"])

    def move(v: object) -> object:
        if not isinstance(v, int):
            return v
        r, c = divmod(v, old_c)
        return min(r, R - 1) * C + min(c, C - 1)

    mesh["rows"], mesh["cols"] = R, C
    for ld in data.get("loads", []) or []:
        if isinstance(ld, dict):
            ld["vertex"] = move(ld.get("vertex"))
    fixed = data.get("fixed")
    if isinstance(fixed, dict) and isinstance(fixed.get("ids"), list):
        fixed["ids"] = sorted({move(v) for v in fixed["ids"]})
    if isinstance(fixed, dict) and isinstance(fixed.get("rows"), list):
        fixed["rows"] = [r for r in fixed["rows"] if isinstance(r, int) and -R <= r < R]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{data.get('name', 'scene')}-{R}x{C}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return load_scene(str(path))


def case_from_scene(name: str | None = None, steps: int | None = None, rows: int | None = None,
                    cols: int | None = None, ma: MicroArch | None = None, chip: str | None = None) -> RtlCase:
    """The RTL case of a scene (None: the inline default): its program on its chip (or ``chip``),
    the chip's micro-architecture (or ``ma``), initial state and the host's force words for
    ``steps`` steps (default: 20, at most the scene's length)."""
    from cnn_array.chips import load_chip
    from cnn_array.problem import run_steps, scene_problem
    sc = _resized_scene(name, rows, cols)
    chip = load_chip(chip or sc.chip)
    if chip.formats is None or (chip.microarch is None and ma is None):
        raise ValueError(f"chip {chip.name}: verify-rtl needs a digital chip with a microarch section")
    ma = ma or chip.microarch
    S = min(20, run_steps(sc)) if steps is None else int(steps)
    # no stability check: the comparison is exact either way
    return case_from_problem(scene_problem(sc, chip), ma, S, f"{sc.name} on {chip.name}")


def case_from_problem(p, ma: MicroArch, steps: int, label: str) -> RtlCase:
    """The RTL case of a problem (``cnn_array.problem.Problem``) on ``ma`` for ``steps`` steps: its
    initial words and the host's force words."""
    prog = p.program
    L = prog.n_layers
    if steps < 1:
        raise ValueError(f"--steps {steps}: give at least 1 step")
    x0 = p.initial_words()
    x0 = np.zeros((L, prog.n_cells), np.int64) if x0 is None else x0.reshape(L, -1)
    if prog.kind == "second_order" and len(p.loads):
        cells, words = p.loads.cells, prog.force_words(p.loads.sample(0, steps, prog.h))
    else:
        cells, words = np.zeros(0, np.int64), np.zeros((steps, 0, L), np.int64)
    return RtlCase(f"{label} (P={ma.pes}, K={ma.multipliers_per_pe})", prog, ma, np.asarray(x0, np.int64),
                   np.zeros((L, prog.n_cells), np.int64), np.asarray(cells, np.int64), np.asarray(words, np.int64),
                   steps)


def random_state(case: RtlCase, seed: int, fraction: float = 0.125) -> RtlCase:
    """``case`` starting from uniform random words in +-``fraction`` of the state and velocity ranges
    (fixed cells included: they must hold them), so every tap of every cell matters from step 1."""
    rng = np.random.default_rng(seed)
    f = case.program.formats
    L, n = case.x0.shape

    def draw(fmt) -> np.ndarray:
        hi = max(1, int(fmt.max_raw * fraction))
        return rng.integers(-hi, hi, (L, n), endpoint=True).astype(np.int64)
    w0 = draw(f.vel) if case.program.kind == "second_order" else case.w0
    return dataclasses.replace(case, x0=draw(f.state), w0=w0, name=f"{case.name}, random state (seed {seed})")


# ------------------------------------------------------------------------------ parameters

def _bus_ratio(ma: MicroArch, words: int = 0) -> tuple[int, int]:
    """Bus bandwidth as NUM/DEN words per cycle; refuses a rate whose float closed form
    ceil(words / rate) differs from the exact count the RTL's credit counter produces."""
    wpc = ma.bus_words_per_cycle
    fr = Fraction(wpc).limit_denominator(256)
    if float(fr) != wpc or fr.numerator > 4096:
        raise ValueError(f"microarch bus.words_per_cycle={wpc!r} is not a ratio of small integers "
                         "(e.g. 0.25, 0.5, 2); the RTL bus needs an exact NUM/DEN")
    if words and math.ceil(words / wpc) != -(-words * fr.denominator // fr.numerator):
        raise ValueError(f"microarch bus.words_per_cycle={wpc!r}: the closed form ceil({words} / {wpc}) = "
                         f"{math.ceil(words / wpc)} in floating point, the exact {fr} gives "
                         f"{-(-words * fr.denominator // fr.numerator)}; use a power-of-two fraction such as 0.125")
    return fr.numerator, fr.denominator


def _boundary(prog: Program, manifest: dict) -> tuple[str, str, bool]:
    """(row rule, column rule, needs the nbr validity mask) the RTL resolves neighbours with."""
    bnd = manifest["pruning"]["grid_boundary"]
    if bnd is not None:
        return bnd["rows"], bnd["cols"], False
    rows, cols = prog.grid
    have = prog.nbr >= 0
    for rr in BOUNDARY_RULES:
        for cr in BOUNDARY_RULES:
            t = grid_table(rows, cols, rr, cr)
            if np.array_equal(np.where(have, prog.nbr, -1), np.where(have, t, -1)) and not (have & (t < 0)).any():
                return rr, cr, True
    raise ValueError("the program's neighbour table is not a 3 x 3 grid stencil under open/wrap/replicate "
                     "boundaries; the RTL maps grid programs only (docs/microarch.md, Scope)")


def check_supported(prog: Program, ma: MicroArch, host_words: int = 0) -> None:
    """Refuse what the RTL does not implement, with one line naming it and the fix
    (``host_words``: words of one host write)."""
    if prog.grid is None or prog.nbr.shape[1] != 9:
        raise ValueError("the RTL maps grid programs only (chip cell (r, c) = vertex r*N + c, 3 x 3 taps); "
                         "a general mesh runs in the functional model only")
    rows, cols = prog.grid
    f = prog.formats
    if prog.integrator not in KINDS:
        raise ValueError(f"integrator {prog.integrator!r} is not in the RTL; use one of {', '.join(KINDS)}")
    if rows < 2 or cols < 2:
        raise ValueError(f"grid {rows} x {cols}: the RTL needs at least 2 rows and 2 columns")
    if ma.pes > cols:
        raise ValueError(f"pes={ma.pes} exceeds the {cols} grid columns: every PE needs a column stripe; "
                         f"lower microarch.pes")
    if ma.pes > 99 or ma.multipliers_per_pe > 99:
        raise ValueError(f"pes={ma.pes}, multipliers_per_pe={ma.multipliers_per_pe}: the RTL names its lane "
                         "ROM files with two digits each; use at most 99")
    if prog.n_layers > 64:
        raise ValueError(f"{prog.n_layers} layers: the RTL tap list holds at most 64")
    for what, fm in (("state", f.state), ("velocity", f.vel), ("coef", f.coef)):
        if not 2 <= fm.word_bits <= 62:
            raise ValueError(f"{what} format {fm}: the RTL needs 2..62-bit words")
    if f.coef.word_bits + max(f.state.word_bits, f.vel.word_bits) > 63:
        raise ValueError(f"coef {f.coef} x state {f.state}: the product must fit 63 bits in the RTL multiplier")
    if f.state.word_bits + (prog.n_cells * prog.n_layers - 1).bit_length() > 63:
        raise ValueError(f"state {f.state} on {prog.n_cells} cells x {prog.n_layers} layers: a host word "
                         "{address, force} must fit 63 bits")
    dp = prog.datapath
    shifts = {"accumulator cast": dp.d, "w -> u cast": dp.dv, "sh_u": dp.sh_u, "sh_w": dp.sh_w}
    for what, d in shifts.items():
        if abs(d) > 62:
            raise ValueError(f"{what} shifts by {d} bits; the RTL supports |shift| <= 62 (narrow the formats)")
    T = active_taps(prog)
    if (T == 0).any():
        p = int(np.flatnonzero(T == 0)[0])
        raise ValueError(f"layer {p} has no taps (T_p = 0): a zero-cycle update is not in the RTL; "
                         "drop the layer or give it a self coefficient")
    _bus_ratio(ma, host_words)


def tap_lists(prog: Program, manifest: dict) -> tuple[np.ndarray, np.ndarray]:
    """Each layer's tap list in issue order (docs/microarch.md): (L, TMAX) packed ROM words
    ``off << 12 | s << 8 | q << 2 | type`` and (L,) counts T_p."""
    L = prog.n_layers
    mems = {m["name"]: m for m in manifest["memories"]}
    off = np.asarray(mems["coef"]["offset"], np.int64).reshape(L, L, 9) if "coef" in mems else np.full((L, L, 9), -1)
    lists = []
    for p in range(L):
        taps = []
        if (prog.self_coef[p] != 0).any():
            taps.append(TYPE_SELF)
        if prog.kind == "second_order" and "input_coef" in mems:
            taps.append(TYPE_INPUT)
        for q in range(L):
            for s in range(9):
                if off[p, q, s] >= 0:
                    taps.append(int(off[p, q, s]) << 12 | s << 8 | q << 2 | TYPE_TAP)
        lists.append(taps)
    counts = np.array([len(t) for t in lists], np.int64)
    if (off >= 1 << 20).any():
        raise ValueError(f"{int(off.max()) + 1} coefficient words per cell: the RTL tap list addresses at most 2**20")
    if not np.array_equal(counts, active_taps(prog)):
        raise ValueError(f"tap lists {counts.tolist()} disagree with microarch.active_taps "
                         f"{active_taps(prog).tolist()}; the export and the closed form are inconsistent")
    tmax = max(1, int(counts.max()))
    rom = np.zeros((L, tmax), np.int64)
    for p, t in enumerate(lists):
        rom[p, :len(t)] = t
    return rom, counts


def rtl_params(prog: Program, ma: MicroArch, manifest: dict, steps: int, host_words: int,
               write_words: int = 0) -> dict[str, int]:
    """Every Verilog parameter of ``tb_cnn`` / ``cnn_chip`` for this program and micro-architecture
    (``host_words``: all host words of the run; ``write_words``: words of one host write)."""
    check_supported(prog, ma, write_words)
    f, dp = prog.formats, prog.datapath
    rows, cols = prog.grid
    L = prog.n_layers
    mems = {m["name"]: m for m in manifest["memories"]}
    rr, cr, use_nbr = _boundary(prog, manifest)
    rom, _ = tap_lists(prog, manifest)
    num, den = _bus_ratio(ma)
    return {
        "ROWS": rows, "COLS": cols, "L": L, "P": ma.pes, "K": ma.multipliers_per_pe,
        "W": ma.template_words_per_cycle, "SV": int(space_variant(prog)), "D": ma.pipeline_depth,
        "B": ma.barrier_cycles, "HW": ma.halo_words_per_cycle, "BUS_LAT": ma.bus_latency_cycles,
        "BUS_NUM": num, "BUS_DEN": den,
        "SB": f.state.word_bits, "SF": f.state.frac_bits, "VB": f.vel.word_bits, "VF": f.vel.frac_bits,
        "CB": f.coef.word_bits, "CF": f.coef.frac_bits, "TK": prog.tap_shift, "EF": int(dp.ef),
        "DITHER": int(dp.dither), "SEED": int(dp.seed),
        "AB": f.acc_bits, "KIND": dp.kind,
        "RMODE": dp.rounding, "OMODE": dp.overflow, "AMODE": dp.acc_overflow,
        "BND_R": int(Boundary.of(rr)), "BND_C": int(Boundary.of(cr)),
        "TMAX": rom.shape[1],
        "BIAS_LS": int(mems["bias"]["layers_stored"]) if "bias" in mems else 1,
        "NBW": int(mems["nbr"]["width"]) if "nbr" in mems else 2,
        "HAS_COEF": int("coef" in mems), "HAS_SELF": int("self_coef" in mems),
        "HAS_INPUT": int("input_coef" in mems and prog.kind == "second_order"),
        "HAS_BIAS": int("bias" in mems), "HAS_FIXED": int("fixed" in mems), "HAS_NBR": int(use_nbr and "nbr" in mems),
        "STEPS": steps, "NFT": host_words,
    }


# --------------------------------------------------------------------------------- run files

def _image(path: Path, name: str, words: np.ndarray, width: int, layout: str) -> None:
    """A ``$readmemh`` image in the export's own format (templates.export.hex_image)."""
    mem = Memory(name, np.ascontiguousarray(np.asarray(words, np.int64).ravel()), width, True, "", layout)
    write_bytes_atomic(path, hex_image(mem))


def lane_entries(rom: np.ndarray, ntaps: np.ndarray, G: int) -> np.ndarray:
    """The tap-list words of :func:`tap_lists` as issued by G lanes: ``[layer, group, lane]`` (tap
    ``group * G + lane``), 0 past each list."""
    L, tmax = rom.shape
    ng = -(-tmax // G)
    pad = np.zeros((L, ng * G), np.int64)
    pad[:, :tmax] = rom
    pad[np.arange(ng * G)[None, :] >= ntaps[:, None]] = 0
    return pad.reshape(L, ng, G)


def _lanes(params: dict[str, int], rom: np.ndarray, ntaps: np.ndarray) -> tuple[int, np.ndarray]:
    """(G, :func:`lane_entries`) of the RTL parameters."""
    G = params["W"] if params["SV"] and params["W"] < params["K"] else params["K"]
    return G, lane_entries(rom, ntaps, G)


def lane_taps(params: dict[str, int], rom: np.ndarray, ntaps: np.ndarray) -> dict[str, np.ndarray]:
    """Each lane's share of the tap lists, ``{tp_l<gg>.hex: words}``: word ``layer * NG + group`` is
    ``s << 8 | q << 2 | type`` of tap ``group * G + lane`` (0 past the list), read by ``rtl/cnn_pe.v``."""
    G, ent = _lanes(params, rom, ntaps)
    return {f"tp_l{g:02d}.hex": (ent[:, :, g] & 0xFFF).ravel() for g in range(G)}


def lane_images(prog: Program, params: dict[str, int], rom: np.ndarray, ntaps: np.ndarray) -> dict[str, np.ndarray]:
    """The lane ROM images of ``rtl/cnn_tmem.v``, ``{file name: words}``: PE k's lane g holds, at
    word ``(local cell * L + layer) * NG + group``, the coefficient word of tap ``group * G + g``
    of the layer's tap list for that cell of its stripe (0 past the list), taken from the export's
    coef / self_coef / input_coef memories (:func:`templates.export.memories`)."""
    rows, cols = prog.grid
    L, P = params["L"], params["P"]
    G, ent = _lanes(params, rom, ntaps)                         # [layer, group, lane]
    every_cell = bool(params["SV"] or params["HAS_INPUT"])
    mems = {m.name: m for m in memories(prog)[0]}
    typ, off = ent & 3, ent >> 12
    wpc = int(mems["coef"].extra["words_per_cell"]) if "coef" in mems else 1
    sls = len(mems["self_coef"].words) // prog.n_cells if "self_coef" in mems else 1
    layer = np.arange(L)[:, None, None]

    def take(name: str, addr: np.ndarray) -> np.ndarray:
        return mems[name].words[addr] if name in mems else np.zeros(addr.shape, np.int64)
    out = {}
    for k in range(P):
        c0, c1 = k * cols // P, (k + 1) * cols // P
        r, cl = np.divmod(np.arange(rows * (c1 - c0)), c1 - c0)
        cells = (r * cols + c0 + cl) if every_cell else np.zeros(1, np.int64)
        cell = cells[:, None, None, None]
        words = np.where(typ == TYPE_TAP, take("coef", cell * wpc + off), 0)
        words = np.where(typ == TYPE_SELF, take("self_coef", cell * sls + (layer if sls > 1 else 0)), words)
        words = np.where(typ == TYPE_INPUT, take("input_coef", np.broadcast_to(cell, words.shape)), words)
        for g in range(G):
            out[f"tm_p{k:02d}_l{g:02d}.hex"] = words[..., g].ravel()
    return out


def _case_params(case: RtlCase) -> tuple[dict, dict[str, int], np.ndarray]:
    """(the export's manifest, the RTL parameters, the host words per step) of ``case``, in
    memory; refuses what the RTL does not implement (``check_supported``)."""
    counts = case.host_words()
    check_supported(case.program, case.ma, int(counts.max(initial=0)))   # its one line before the export's
    manifest = export_manifest(case.program)
    return manifest, rtl_params(case.program, case.ma, manifest, case.steps, int(counts.sum()),
                                int(counts.max(initial=0))), counts


def case_params(case: RtlCase) -> dict[str, int]:
    """The parameters :func:`prepare` returns for ``case``, without writing its run files (what
    the resource model needs: ``cnn_array.costs``, ``cnn_array.synth_grid``)."""
    return _case_params(case)[1]


def prepare(case: RtlCase, run_dir: str | os.PathLike) -> dict[str, int]:
    """Write the export and the run files of ``case`` into ``run_dir``; returns the parameters."""
    out = Path(run_dir)
    prog = case.program
    manifest, params, counts = _case_params(case)       # refused before anything is written
    out.mkdir(parents=True, exist_ok=True)
    export(prog, out, formats=("hex", "json"))
    rom, ntaps = tap_lists(prog, manifest)
    L, n = prog.n_layers, prog.n_cells
    sb, vb = params["SB"], params["VB"]
    for name, words in lane_taps(params, rom, ntaps).items():
        _image(out / name, name[:-4], words, 12, "addr = layer * NG + group; s << 8 | q << 2 | type of tap group * G + lane")
    _image(out / "ntaps.hex", "ntaps", ntaps, 16, "addr = layer; T_p")
    for name, words in lane_images(prog, params, rom, ntaps).items():
        _image(out / name, name[:-4], words, params["CB"],
               "addr = (local cell * L + layer) * NG + group; coefficient of tap group * G + lane")
    _image(out / "nwords.hex", "nwords", counts, 32, "addr = step; host words written before the step")
    _image(out / "x0.hex", "x0", case.x0.T, sb, "addr = cell * L + layer; initial u (or x)")
    _image(out / "w0.hex", "w0", case.w0.T, vb, "addr = cell * L + layer; initial w")
    if counts.sum():
        faw = max(1, (n * L - 1).bit_length())
        addr = (case.load_cells[None, :, None] * L + np.arange(L)[None, None, :])
        addr = np.broadcast_to(addr, case.load_words.shape)
        mask = (1 << sb) - 1
        words = (addr.astype(np.uint64) << np.uint64(sb)) | (case.load_words.astype(np.uint64) & np.uint64(mask))
        words = words[counts > 0]
        _image(out / "forces.hex", "forces", words.view(np.int64), faw + sb,
               "host words {cell * L + layer, force word}, in step order")
    cfg = "".join(f"localparam integer {k} = {v};\n" for k, v in params.items())
    write_text_atomic(out / "cnn_config.vh", "// cnnchip verify-rtl: parameters of this run (generated)\n" + cfg)
    return params


# ------------------------------------------------------------------------------- simulators

def _need(tool: str) -> str:
    exe = shutil.which(tool)
    if exe is None:
        raise ValueError(f"simulator {tool!r} not found on PATH; install it (apt-get install {tool}) "
                         f"or choose --simulator {'verilator' if tool == 'iverilog' else 'iverilog'}")
    return exe


def _run(cmd: list[str], cwd: Path, what: str, timeout: float = 1800) -> str:
    try:
        res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise ValueError(f"{what} timed out after {timeout:.0f} s ({' '.join(cmd[:2])} ...)") from None
    if res.returncode != 0:
        tail = " | ".join((res.stderr or res.stdout).strip().splitlines()[-3:])
        raise ValueError(f"{what} failed (exit {res.returncode}): {tail}")
    return res.stdout


def _sources() -> list[str]:
    return [str(RTL_DIR / f) for f in RTL_SOURCES]


def _verilator_runtime_cache() -> Path:
    """Folder of the Verilator runtime objects (verilated*.o), compiled once per Verilator and
    C++ compiler version."""
    ver = "".join(subprocess.run([tool, "--version"], capture_output=True, text=True).stdout
                  for tool in ("verilator", os.environ.get("CXX", "g++")) if shutil.which(tool))
    key = hashlib.sha256(ver.encode()).hexdigest()[:12]
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "cnnchip" / f"verilator-runtime-{key}"


def build(sim: str, run_dir: str | os.PathLike, opt: str = "-O1") -> list[str]:
    """Compile the design and testbench for ``run_dir`` (which holds cnn_config.vh); returns the
    command that runs the simulation (in ``run_dir``). ``opt``: the C++ optimisation of the
    Verilator model (-O1 builds in about half the time of -O2 and simulates nearly as fast)."""
    out = Path(run_dir)
    if sim == "iverilog":
        _need("iverilog")
        _need("vvp")
        _run(["iverilog", "-g2005", "-I", str(RTL_DIR), "-I", str(out), "-s", "tb_cnn", "-o",
              str(out / "tb_cnn.vvp"), *_sources(), str(RTL_DIR / TESTBENCH)], out, "iverilog compile")
        return ["vvp", "-n", str(out / "tb_cnn.vvp")]
    if sim != "verilator":
        raise ValueError(f"unknown simulator {sim!r}; choose from {', '.join(SIMULATORS)}")
    _need("verilator")
    obj = out / "obj_dir"
    _run(["verilator", "--cc", "--exe", "--main", "--timing", "--default-language", "1364-2005",
          "-Wno-fatal", "-Wno-lint", "-Wno-style", "--top-module", "tb_cnn", "-I" + str(RTL_DIR),
          "-I" + str(out), "--Mdir", str(obj), "-o", "tb_cnn", *_sources(), str(RTL_DIR / TESTBENCH)],
         out, "verilator")
    cache = _verilator_runtime_cache()
    cached = sorted(cache.glob("verilated*.o")) if cache.is_dir() else []
    for f in cached:                          # newer than the fresh makefile, so make keeps them
        shutil.copyfile(f, obj / f.name)
        d = f.with_suffix(".d")
        if d.is_file():
            shutil.copyfile(d, obj / d.name)
    _run(["make", "-s", "-C", str(obj), "-f", "Vtb_cnn.mk", f"-j{os.cpu_count() or 2}", f"OPT_FAST={opt}",
          f"OPT_SLOW={opt}"], out, "verilator C++ build")
    if not cached:
        cache.mkdir(parents=True, exist_ok=True)
        for f in obj.glob("verilated*.[od]"):          # copy, then rename: another build may read
            tmp = cache / f".{f.name}.{os.getpid()}"
            shutil.copyfile(f, tmp)
            os.replace(tmp, cache / f.name)
    return [str(obj / "tb_cnn")]


def _parse_dump(path: Path, L: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    lines = path.read_text().splitlines()
    heads = [ln.split() for ln in lines[0::3]]
    u = np.array([ln.split()[1:] for ln in lines[1::3]], np.int64).reshape(-1, n, L).transpose(0, 2, 1)
    w = np.array([ln.split()[1:] for ln in lines[2::3]], np.int64).reshape(-1, n, L).transpose(0, 2, 1)
    h = np.array([[int(x) for x in hd[1:5]] for hd in heads], np.int64).reshape(-1, 4)
    return u, w, h[:, 1], h[:, 2], h[:, 3]


def run_built(cmd: list[str], run_dir: str | os.PathLike, case: RtlCase, sim: str) -> Trace:
    """Run a built simulation in ``run_dir`` and read its dump; the testbench verdict (its own
    checks: chip and testbench cycle counters, closed form, fixed cells) goes into ``selfcheck``."""
    out = Path(run_dir)
    (out / "dump.txt").unlink(missing_ok=True)
    log = _run(cmd, out, f"{sim} simulation")
    lines = [ln for ln in log.splitlines() if ln.startswith("tb_cnn:")]
    if not lines:
        raise ValueError(f"{sim} simulation ended without the testbench verdict: {log.strip()[-200:]}")
    L, n = case.program.n_layers, case.program.n_cells
    u, w, cyc, _chip_cyc, ev = _parse_dump(out / "dump.txt", L, n)
    if u.shape[0] != case.steps:
        raise ValueError(f"{out / 'dump.txt'}: {u.shape[0]} steps dumped, expected {case.steps}; "
                         f"testbench: {' | '.join(lines[:3])}")
    verdict = lines[-1] if "PASS" in lines[-1] else " | ".join(lines[:4])
    return Trace(u, w, cyc, ev, f"RTL ({sim})", verdict)


def simulate(case: RtlCase, sim: str = "iverilog", work: str | os.PathLike | None = None) -> Trace:
    """Export, build and run the RTL on ``case``; ``work`` keeps the run folder (default: a temp dir)."""
    if work is not None:
        run_dir = Path(work)
        prepare(case, run_dir)
        return run_built(build(sim, run_dir), run_dir, case, sim)
    with tempfile.TemporaryDirectory(prefix="cnnchip-rtl-") as tmp:
        prepare(case, tmp)
        return run_built(build(sim, tmp), tmp, case, sim)


# -------------------------------------------------------------------------------- reference

def reference(case: RtlCase) -> Trace:
    """What the RTL must reproduce: the cycle model's words and cycle counts per step (its
    compiled path; its totals follow the closed form of docs/microarch.md)."""
    from cnn_array.cycle import CycleModel
    cm = CycleModel(case.program, case.ma)
    tr = cm.advance(cm.initial(case.x0, case.w0), case.steps, case.load_cells, case.load_words,
                    record_states=True)
    return Trace(tr.x, tr.w, np.asarray(tr["total"], np.int64), np.asarray(tr["events"], np.int64),
                 "cycle model (cnn_array.cycle, compiled path)")


def first_mismatch(ref: Trace, got: Trace) -> Mismatch | None:
    """The first disagreement, step by step: u words (cell, layer), w words, cycles, events."""
    steps = min(ref.u.shape[0], got.u.shape[0])
    for k in range(steps):
        for what, a, b in (("u", ref.u[k], got.u[k]), ("w", ref.w[k], got.w[k])):
            bad = np.argwhere((a != b).T)          # (cell, layer), cell-major
            if bad.size:
                i, p = (int(v) for v in bad[0])
                return Mismatch(k, what, i, p, int(a[p, i]), int(b[p, i]))
        if ref.cycles[k] != got.cycles[k]:
            return Mismatch(k, "cycles", None, None, int(ref.cycles[k]), int(got.cycles[k]))
        if ref.events is not None and got.events is not None and ref.events[k] != got.events[k]:
            return Mismatch(k, "events", None, None, int(ref.events[k]), int(got.events[k]))
    if ref.u.shape[0] != got.u.shape[0]:
        return Mismatch(steps, "steps", None, None, int(ref.u.shape[0]), int(got.u.shape[0]))
    return None


# ------------------------------------------------------------------------------------- lint

def lint(params: dict[str, int] | None = None, testbench_dir: str | os.PathLike | None = None) -> str:
    """``verilator --lint-only -Wall`` on the synthesizable design (top cnn_chip, ``params`` as -G
    overrides; STEPS/NFT are ignored). With ``testbench_dir`` (a run folder holding cnn_config.vh)
    lint tb_cnn instead, with the waivers TB_WAIVERS. Returns the output; ValueError on warnings."""
    _need("verilator")
    design = {k: v for k, v in (params or {}).items() if k not in ("STEPS", "NFT")}
    if testbench_dir is None:
        cmd = ["verilator", "--lint-only", "-Wall", "--default-language", "1364-2005", "-I" + str(RTL_DIR),
               "--top-module", "cnn_chip", *(f"-G{k}={v}" for k, v in design.items()), *_sources()]
    else:
        cmd = ["verilator", "--lint-only", "-Wall", "--timing", "--timescale", "1ns/1ns", "--default-language", "1364-2005",
               *TB_WAIVERS, "-I" + str(RTL_DIR), "-I" + str(testbench_dir), "--top-module", "tb_cnn",
               *_sources(), str(RTL_DIR / TESTBENCH)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    text = (res.stdout + res.stderr).strip()
    if res.returncode != 0 or re.search(r"%(Warning|Error)", text):
        first = next((ln for ln in text.splitlines() if ln.startswith("%")), text[:200])
        raise ValueError(f"verilator lint: {first}")
    return text


def with_microarch(ma: MicroArch, pes: int | None = None, multipliers: int | None = None) -> MicroArch:
    """``ma`` with P and/or K replaced; the pipeline deepens to 5 + ceil(log2 K) when K needs it."""
    k = multipliers or ma.multipliers_per_pe
    need = 5 + (int(k - 1).bit_length() if k > 1 else 0)
    return dataclasses.replace(ma, pes=pes or ma.pes, multipliers_per_pe=k,
                               pipeline_depth=max(ma.pipeline_depth, need))
