"""Hardware export of a chip :class:`Program`: memory images, a C header, a JSON manifest.

``export(program, out_dir, formats)`` writes, per format:

- ``hex``:  one ``$readmemh`` image per memory (``coef.hex``, ``self_coef.hex``, ``input_coef.hex``,
  ``bias.hex``, ``fixed.hex``, and ``nbr.hex`` only when the chip needs a neighbour table), one word
  per line in two's complement hex of the word's width (18-bit words: 5 digits), after one
  ``//`` comment line that states the memory's width, depth and address layout;
- ``c``:    ``cnn_program.h``, a C99 header with #defines (widths, formats, modes, sizes) and const
  arrays of the words in the narrowest int type;
- ``json``: ``manifest.json``: formats, modes, h, integrator, shapes, the memory list and layouts,
  pruning, the quantization report, provenance and the sha256 of every other exported file;
- ``h5``:   ``program.h5``, the whole program (:func:`templates.files.save_program`).

Address layouts (docs/template_files.md is the reference the RTL reads):

- cells are numbered ``cell = r * cols + c`` (row-major) on a grid, by vertex id otherwise;
- ``coef``: ``addr = cell * words_per_cell + offset[p][q][s]``; within a cell the stored layer
  pairs follow in (p, q) row-major order, each with its kept tap slots ascending;
- ``self_coef`` and ``bias``: ``addr = cell * layers_stored + layer`` (``layers_stored`` is 1 when
  every layer holds the same words); ``input_coef``, ``fixed``: ``addr = cell``;
- ``nbr``: ``addr = cell * S + slot``, signed, -1 = no tap.

Pruning (docs/template_files.md): a layer pair whose taps are all zero has no words and ``offset = -1``; a pair
identical to an earlier one shares its words (``offset`` points at them); a tap slot that is zero
for every cell of a pair is not stored; a memory that is all zero is not written at all; a grid
chip gets no neighbour table when its boundary is one of the named rules (open / wrap /
replicate per axis). The manifest lists everything left out and the bits saved.

Every file is written atomically and the manifest last, so the manifest's checksums expose an
export that stopped halfway. ``read_export(out_dir)`` rebuilds the program from the words and the
manifest; the float fields (``coef_float`` ...) are not exported and come back as the real values
of the quantized words.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fixedpoint import to_float
from templates import __version__
from templates.atomic import write_bytes_atomic
from templates.files import (bias_format, formats_from_dict, formats_to_dict, report_from_dict, report_to_dict,
                             save_program)
from templates.program import BOUNDARY_RULES, Program, grid_boundary, grid_table

__all__ = ["c_header", "export", "export_manifest", "EXPORT_FORMAT", "EXPORT_FORMATS", "HEADER", "hex_image", "MANIFEST", "memories",
           "Memory", "NOT_EXPORTED", "PROGRAM_H5", "read_export", "SCHEMA_VERSION"]

EXPORT_FORMATS = ("hex", "c", "json", "h5")
EXPORT_FORMAT = "cnnchip-export"
SCHEMA_VERSION = 1
MANIFEST = "manifest.json"
HEADER = "cnn_program.h"
PROGRAM_H5 = "program.h5"
NOT_EXPORTED = ("coef_float", "self_float", "input_float", "bias_float")
_FIX = "re-export it with `cnnchip export`"


@dataclass(frozen=True)
class Memory:
    """One exported memory: its words in address order and how to read them."""

    name: str
    words: np.ndarray       # (depth,) int64
    width: int              # bits per word
    signed: bool
    fmt: str                # fixed-point format of the words ("" for masks and indices)
    layout: str             # address formula, one line
    extra: dict = field(default_factory=dict)   # memory-specific layout data (JSON)

    @property
    def bits(self) -> int:
        """Stored bits."""
        return int(self.words.size) * self.width


# --------------------------------------------------------------------------------------- layouts

def _pair_layout(coef: np.ndarray) -> tuple[list[dict], list[dict], list[list[int]], np.ndarray]:
    """Stored pairs (with kept slots and offsets), aliases, zero pairs, and the offset[p][q][s] table."""
    L, _, _, S = coef.shape
    offset = np.full((L, L, S), -1, dtype=np.int64)
    stored, aliases, zero = [], [], []
    k = 0
    for p in range(L):
        for q in range(L):
            taps = coef[p, q]
            if not taps.any():
                zero.append([p, q])
                continue
            twin = next((d["pair"] for d in stored if np.array_equal(coef[d["pair"][0], d["pair"][1]], taps)), None)
            if twin is not None:
                aliases.append({"pair": [p, q], "same_as": twin})
                offset[p, q] = offset[twin[0], twin[1]]
                continue
            slots = [int(s) for s in np.flatnonzero(taps.any(axis=0))]
            stored.append({"pair": [p, q], "slots": slots, "offset": k})
            offset[p, q, slots] = np.arange(k, k + len(slots))
            k += len(slots)
    return stored, aliases, zero, offset


def _per_layer(name: str, arr: np.ndarray, width: int, fmt: str) -> Memory:
    """[cell][layer] memory of an (L, n) array, one layer stored when all layers agree."""
    L = arr.shape[0]
    shared = L > 1 and bool((arr == arr[0]).all())
    words = arr[0] if shared else arr.T.ravel()
    return Memory(name, np.ascontiguousarray(words, dtype=np.int64), width, True, fmt,
                  "addr = cell * layers_stored + layer", {"layers_stored": 1 if shared else L,
                                                          "shared_layers": shared})


def memories(program: Program) -> tuple[list[Memory], dict]:
    """The memories the chip needs for ``program``, in file order, and the pruning record."""
    pr, fm = program, program.formats
    L, n, S = pr.n_layers, pr.n_cells, pr.nbr.shape[1]
    cb, ab = fm.coef.word_bits, fm.acc_bits
    stored, aliases, zero, offset = _pair_layout(pr.coef)
    P = np.array([d["pair"][0] for d in stored for _ in d["slots"]], dtype=np.int64)
    Q = np.array([d["pair"][1] for d in stored for _ in d["slots"]], dtype=np.int64)
    Sl = np.array([s for d in stored for s in d["slots"]], dtype=np.int64)
    wpc = int(Sl.size)
    cand = [
        Memory("coef", np.ascontiguousarray(pr.coef[P, Q, :, Sl].T.ravel(), dtype=np.int64), cb, True,
               str(pr.tap_format), "addr = cell * words_per_cell + offset[p][q][s]",
               {"words_per_cell": wpc, "pairs": stored, "aliases": aliases, "offset": offset.tolist()}),
        _per_layer("self_coef", pr.self_coef, cb, str(fm.coef)),
        Memory("input_coef", np.asarray(pr.input_coef, dtype=np.int64), cb, True, str(pr.tap_format),
               "addr = cell"),
        _per_layer("bias", pr.bias, ab, str(bias_format(fm))),
        Memory("fixed", np.asarray(pr.fixed, dtype=np.int64), 1, False, "", "addr = cell (1 = cell holds its state)"),
    ]
    full_bits = {"coef": L * L * n * S * cb, "self_coef": L * n * cb, "input_coef": n * cb, "bias": L * n * ab,
                 "fixed": n}
    for m in cand:
        lo, hi = (-(1 << (m.width - 1)), (1 << (m.width - 1)) - 1) if m.signed else (0, (1 << m.width) - 1)
        bad = (m.words < lo) | (m.words > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"program {m.name} word {int(m.words[i])} at address {i} does not fit {m.width} bits "
                             f"[{lo}, {hi}]; the program is inconsistent with its chip formats")
    kept = [m for m in cand if m.words.any()]
    left = [{"memory": m.name, "reason": "all words zero: no memory, no path"} for m in cand if not m.words.any()]
    boundary = grid_boundary(pr.nbr, pr.grid) if pr.grid is not None else None
    if boundary is None:
        kept.append(Memory("nbr", np.asarray(pr.nbr, dtype=np.int64).ravel(), max(1, (n - 1).bit_length()) + 1,
                           True, "", "addr = cell * n_slots + slot (-1 = no tap)"))
        full_bits["nbr"] = kept[-1].bits
    else:
        left.append({"memory": "nbr", "reason": f"grid neighbours follow boundary rules rows={boundary['rows']}, "
                                               f"cols={boundary['cols']}"})
    omitted = {f"{d['pair'][0]},{d['pair'][1]}": [s for s in range(S) if s not in d["slots"]] for d in stored}
    stored_bits = sum(m.bits for m in kept)
    pruning = {
        "zero_layer_pairs": zero,
        "shared_layer_pairs": aliases,
        "omitted_slots": {k: v for k, v in omitted.items() if v},
        "memories_left_out": left,
        "grid_boundary": boundary,
        "bits_unpruned": int(sum(full_bits.values())),
        "bits_stored": int(stored_bits),
        "bits_saved": int(sum(full_bits.values()) - stored_bits),
    }
    return kept, pruning


# ------------------------------------------------------------------------------------ hex words

def _digits(width: int) -> int:
    return max(1, -(-width // 4))


def hex_image(mem: Memory) -> bytes:
    """``$readmemh`` text of ``mem``: a ``//`` header line, then one two's complement word per line."""
    D = _digits(mem.width)
    v = mem.words.astype(np.int64).view(np.uint64) & np.uint64((1 << mem.width) - 1)
    shifts = np.arange(D - 1, -1, -1, dtype=np.uint64) * np.uint64(4)
    digits = (v[:, None] >> shifts[None, :]) & np.uint64(15)
    out = np.empty((v.size, D + 1), dtype=np.uint8)
    out[:, :D] = np.frombuffer(b"0123456789abcdef", dtype=np.uint8)[digits]
    out[:, D] = ord("\n")
    sign = "two's complement" if mem.signed else "unsigned"
    fmt = f" ({mem.fmt})" if mem.fmt else ""
    head = (f"// cnnchip {mem.name}: {mem.words.size} words x {mem.width} bits{fmt}, {sign}, "
            f"{D} hex digits per word; {mem.layout}\n")
    return head.encode("ascii") + out.tobytes()


def _parse_hex(text: str, mem: dict, where: str) -> np.ndarray:
    """Words of a hex image (inverse of :func:`hex_image`); ValueError naming ``where``."""
    width, depth, signed = int(mem["width"]), int(mem["depth"]), bool(mem["signed"])
    lines = [ln.split("//", 1)[0].strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    D = _digits(width)
    if len(lines) != depth:
        raise ValueError(f"{where}: {len(lines)} words, the manifest says {depth}; {_FIX}")
    bad_len = [i for i, ln in enumerate(lines) if len(ln) != D]
    if bad_len:
        raise ValueError(f"{where}: word {bad_len[0]} is {lines[bad_len[0]]!r}, expected {D} hex digits; {_FIX}")
    lut = np.full(256, 255, dtype=np.uint8)
    for i, ch in enumerate(b"0123456789abcdef"):
        lut[ch] = i
        lut[ord(chr(ch).upper())] = i
    buf = np.frombuffer("".join(lines).encode("ascii", "replace"), dtype=np.uint8).reshape(depth, D)
    dig = lut[buf]
    if (dig == 255).any():
        i = int(np.flatnonzero((dig == 255).any(axis=1))[0])
        raise ValueError(f"{where}: word {i} {lines[i]!r} is not hex; {_FIX}")
    v = np.zeros(depth, dtype=np.uint64)
    for k in range(D):
        v = (v << np.uint64(4)) | dig[:, k].astype(np.uint64)
    if width < 64 and (v >> np.uint64(width)).any():
        i = int(np.flatnonzero(v >> np.uint64(width))[0])
        raise ValueError(f"{where}: word {i} {lines[i]!r} is wider than {width} bits; {_FIX}")
    raw = v.view(np.int64)
    if signed and width < 64:
        raw = raw - (((raw >> (width - 1)) & 1) << width)
    return raw


# ------------------------------------------------------------------------------------ C header

def _ctype(mem: Memory) -> str:
    need = mem.width if mem.signed else mem.width + 1
    for bits in (8, 16, 32):
        if need <= bits:
            return f"int{bits}_t" if mem.signed else f"uint{bits}_t"
    return "int64_t"


def _c_values(values: np.ndarray, per_line: int = 16) -> str:
    flat = [str(int(v)) for v in np.asarray(values).ravel()]
    return ",\n".join("    " + ", ".join(flat[i:i + per_line]) for i in range(0, len(flat), per_line))


def _c_define(name: str, value: object) -> str:
    if isinstance(value, str):
        return f"#define {name} \"{value}\""
    if isinstance(value, float):
        return f"#define {name} {value!r}"
    return f"#define {name} ({int(value)})" if int(value) < 0 else f"#define {name} {int(value)}"


def c_header(program: Program, mems: list[Memory], pruning: dict) -> str:
    """Text of ``cnn_program.h`` (C99)."""
    pr, fm = program, program.formats
    L, n, S = pr.n_layers, pr.n_cells, pr.nbr.shape[1]
    rows, cols = pr.grid if pr.grid is not None else (-1, -1)
    defs = [
        ("CNN_KIND", pr.kind), ("CNN_SECOND_ORDER", int(pr.kind == "second_order")),
        ("CNN_INTEGRATOR", pr.integrator), ("CNN_CHIP", fm.name), ("CNN_H", float(pr.h)),
        ("CNN_U_SCALE", float(pr.u_scale)), ("CNN_F_SCALE", float(pr.f_scale)),
        ("CNN_N_CELLS", n), ("CNN_N_LAYERS", L), ("CNN_N_SLOTS", S), ("CNN_GRID_ROWS", rows),
        ("CNN_GRID_COLS", cols),
        ("CNN_STATE_BITS", fm.state.word_bits), ("CNN_STATE_FRAC", fm.state.frac_bits),
        ("CNN_STATE_FORMAT", str(fm.state)),
        ("CNN_COEF_BITS", fm.coef.word_bits), ("CNN_COEF_FRAC", fm.coef.frac_bits),
        ("CNN_COEF_FORMAT", str(fm.coef)), ("CNN_TAP_SHIFT", pr.tap_shift),
        ("CNN_TAP_FRAC", pr.tap_format.frac_bits), ("CNN_TAP_FORMAT", str(pr.tap_format)),
        ("CNN_VEL_BITS", fm.vel.word_bits), ("CNN_VEL_FRAC", fm.vel.frac_bits), ("CNN_VEL_FORMAT", str(fm.vel)),
        ("CNN_ACC_BITS", fm.acc_bits), ("CNN_ACC_FRAC", pr.acc_format.frac_bits),
        ("CNN_ACC_FORMAT", str(pr.acc_format)),
        ("CNN_BIAS_FRAC", bias_format(fm).frac_bits),
        ("CNN_ROUNDING", fm.rounding), ("CNN_OVERFLOW", fm.overflow), ("CNN_COEF_ROUNDING", fm.coef_rounding),
        ("CNN_ACC_OVERFLOW", fm.acc_overflow), ("CNN_NOISE_SHAPING", fm.noise_shaping),
        ("CNN_ERROR_FEEDBACK", int(pr.datapath.ef)), ("CNN_DITHER", int(pr.datapath.dither)),
        ("CNN_DITHER_SEED", fm.dither_seed),
    ]
    bnd = pruning["grid_boundary"]
    if bnd is not None:
        defs += [("CNN_BOUNDARY_ROWS", bnd["rows"]), ("CNN_BOUNDARY_COLS", bnd["cols"])]
    present = {m.name: m for m in mems}
    for name in ("coef", "self_coef", "input_coef", "bias", "fixed", "nbr"):
        m = present.get(name)
        up = name.upper()
        defs += [(f"CNN_HAS_{up}", int(m is not None)), (f"CNN_{up}_DEPTH", 0 if m is None else m.words.size),
                 (f"CNN_{up}_WIDTH", 0 if m is None else m.width)]
        if name in ("self_coef", "bias"):
            defs.append((f"CNN_{up}_LAYERS", 0 if m is None else m.extra["layers_stored"]))
    coef = present.get("coef")
    defs.append(("CNN_COEF_WORDS_PER_CELL", 0 if coef is None else coef.extra["words_per_cell"]))
    out = [
        "/* cnn_program.h -- chip program exported by cnnchip " + __version__ + ". Generated; do not edit.",
        " * Address layouts: docs/template_files.md. cell = r * cols + c on a grid, vertex id otherwise.",
        " *   coef:       addr = cell * CNN_COEF_WORDS_PER_CELL + cnn_coef_offset[p][q][s] (-1: zero tap)",
        " *   self_coef:  addr = cell * CNN_SELF_COEF_LAYERS + layer;  bias: cell * CNN_BIAS_LAYERS + layer",
        " *   input_coef, fixed: addr = cell;  nbr: addr = cell * CNN_N_SLOTS + slot (-1: no tap)",
        " * A memory with CNN_HAS_<NAME> 0 is all zero and not exported. */",
        "#ifndef CNN_PROGRAM_H",
        "#define CNN_PROGRAM_H",
        "",
        "#include <stdint.h>",
        "",
        *(_c_define(k, v) for k, v in defs),
        "",
    ]
    if coef is not None:
        rows_pq = [", ".join(str(int(v)) for v in coef.extra["offset"][p][q]) for p in range(L) for q in range(L)]
        body = ",\n".join("    {" + ", ".join("{" + rows_pq[p * L + q] + "}" for q in range(L)) + "}" for p in range(L))
        otype = "int16_t" if coef.extra["words_per_cell"] < 2 ** 15 else "int32_t"
        out += [f"static const {otype} cnn_coef_offset[{L}][{L}][{S}] = {{", body, "};", ""]
    for m in mems:
        out += [f"/* {m.name}: {m.words.size} words x {m.width} bits{' (' + m.fmt + ')' if m.fmt else ''}; "
                f"{m.layout} */",
                f"static const {_ctype(m)} cnn_{m.name}[{m.words.size}] = {{", _c_values(m.words), "};", ""]
    out += ["#endif /* CNN_PROGRAM_H */", ""]
    return "\n".join(out)


def _parse_c_array(text: str, name: str, depth: int, where: str) -> np.ndarray:
    m = re.search(rf"\bcnn_{name}\[(\d+)\]\s*=\s*\{{([^}}]*)\}}", text)
    if m is None or int(m.group(1)) != depth:
        raise ValueError(f"{where}: array cnn_{name}[{depth}] not found; {_FIX}")
    try:
        return np.array([int(v) for v in m.group(2).replace("\n", " ").split(",")], dtype=np.int64)
    except ValueError:
        raise ValueError(f"{where}: array cnn_{name} holds a non-integer; {_FIX}") from None


# --------------------------------------------------------------------------------------- export

def _manifest(program: Program, mems: list[Memory], pruning: dict, formats: tuple[str, ...],
              checksums: dict[str, str]) -> dict:
    pr, fm = program, program.formats
    return {
        "format": EXPORT_FORMAT, "schema_version": SCHEMA_VERSION, "package_version": __version__,
        "exported_formats": list(formats),
        "kind": pr.kind, "integrator": pr.integrator, "h": float(pr.h),
        "u_scale": float(pr.u_scale), "f_scale": float(pr.f_scale),
        "formats": formats_to_dict(fm),
        "tap_shift": int(pr.tap_shift),
        "derived_formats": {"velocity": str(fm.vel), "tap": str(pr.tap_format), "acc": str(pr.acc_format),
                            "bias": str(bias_format(fm))},
        "shapes": {"n_cells": pr.n_cells, "n_layers": pr.n_layers, "n_slots": int(pr.nbr.shape[1]),
                   "grid": list(pr.grid) if pr.grid is not None else None},
        "memories": [{"name": m.name, "file": f"{m.name}.hex" if "hex" in formats else None,
                      "c_array": f"cnn_{m.name}" if "c" in formats else None, "width": m.width,
                      "signed": m.signed, "format": m.fmt, "depth": int(m.words.size), "layout": m.layout,
                      **m.extra} for m in mems],
        "pruning": pruning,
        "report": report_to_dict(pr.report),
        "provenance": pr.provenance,
        "not_exported": list(NOT_EXPORTED),
        "files": checksums,
    }


def export_manifest(program: Program, formats: tuple[str, ...] = ("json",)) -> dict:
    """The manifest an export of ``program`` in ``formats`` writes, built in memory (nothing is
    written; its ``files`` checksums are empty): the memory layout and pruning a tool that maps
    the program (the RTL parameters, the resource model) reads without an export directory."""
    mems, pruning = memories(program)
    return _manifest(program, mems, pruning, tuple(formats), {})


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _old_files(out: Path) -> list[str]:
    """Files a previous manifest in ``out`` listed (plain names only), or [] if there is none."""
    try:
        old = json.loads((out / MANIFEST).read_text())
        return [k for k in old.get("files", {}) if k == os.path.basename(k)] + [MANIFEST]
    except (OSError, ValueError, AttributeError):
        return []


def export(program: Program, out_dir: str | os.PathLike, formats: tuple[str, ...] | list[str] = ("hex", "c", "json"),
           ) -> list[Path]:
    """Write the hardware export of ``program`` into ``out_dir``; returns the files written.

    ``formats``: any of ``hex``, ``c``, ``json``, ``h5`` (see the module docstring). A previous
    export in ``out_dir`` is replaced: files its manifest listed that this one does not write are
    removed once the new manifest is in place.
    """
    formats = tuple(dict.fromkeys(formats))
    bad = [f for f in formats if f not in EXPORT_FORMATS]
    if bad or not formats:
        raise ValueError(f"export format {bad[0] if bad else '(none)'!r} is not known; choose from "
                         f"{', '.join(EXPORT_FORMATS)}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"export directory {str(out)!r} is a file; give a directory")
    stale = _old_files(out)
    mems, pruning = memories(program)
    written: list[Path] = []
    checksums: dict[str, str] = {}

    def put(name: str, data: bytes) -> None:
        write_bytes_atomic(out / name, data)
        checksums[name] = _sha(data)
        written.append(out / name)

    if "hex" in formats:
        for m in mems:
            put(f"{m.name}.hex", hex_image(m))
    if "c" in formats:
        put(HEADER, c_header(program, mems, pruning).encode("ascii"))
    if "h5" in formats:
        save_program(out / PROGRAM_H5, program)
        checksums[PROGRAM_H5] = _sha((out / PROGRAM_H5).read_bytes())
        written.append(out / PROGRAM_H5)
    if "json" in formats:
        doc = _manifest(program, mems, pruning, formats, checksums)
        put(MANIFEST, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode("ascii"))
    for name in stale:
        if name not in checksums:
            (out / name).unlink(missing_ok=True)
    return written


# ----------------------------------------------------------------------------------------- read

def _load_manifest(out: Path) -> dict:
    path = out / MANIFEST
    if not path.is_file():
        raise ValueError(f"{path}: no manifest; read_export needs an export made with the json format")
    try:
        doc = json.loads(path.read_text())
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path}: not valid JSON ({' '.join(str(exc).split())}); {_FIX}") from None
    if not isinstance(doc, dict) or doc.get("format") != EXPORT_FORMAT:
        raise ValueError(f"{path}: format is not {EXPORT_FORMAT!r}; give the directory of a cnnchip export")
    version = doc.get("schema_version")
    if not isinstance(version, int) or version < 1:
        raise ValueError(f"{path}: schema_version {version!r} is not valid; {_FIX}")
    if version > SCHEMA_VERSION:
        raise ValueError(f"{path}: schema_version {version} was written by a newer cnnchip; upgrade cnnchip")
    return doc


def _verify(out: Path, files: dict) -> None:
    for name, digest in files.items():
        p = out / name
        if name != os.path.basename(name) or not p.is_file():
            raise ValueError(f"{p}: listed in {MANIFEST} but missing; {_FIX}")
        if _sha(p.read_bytes()) != digest:
            raise ValueError(f"{p}: sha256 does not match {MANIFEST} (the file changed after export); {_FIX}")


def _words(out: Path, doc: dict, mem: dict) -> np.ndarray:
    if mem.get("file"):
        p = out / mem["file"]
        return _parse_hex(p.read_text(errors="replace"), mem, str(p))
    if mem.get("c_array"):
        p = out / HEADER
        return _parse_c_array(p.read_text(errors="replace"), mem["name"], int(mem["depth"]), str(p))
    raise ValueError(f"{out / MANIFEST}: memory {mem['name']!r} was exported neither as hex nor as C; "
                     "export with --format hex or c")


def _rebuild(out: Path, doc: dict) -> Program:
    sh = doc["shapes"]
    fm = formats_from_dict(doc["formats"], f"{out / MANIFEST}: formats")
    L, n, S = int(sh["n_layers"]), int(sh["n_cells"]), int(sh["n_slots"])
    grid = tuple(int(v) for v in sh["grid"]) if sh["grid"] is not None else None
    mems = {m["name"]: (m, _words(out, doc, m)) for m in doc["memories"]}
    coef = np.zeros((L, L, n, S), dtype=np.int64)
    if "coef" in mems:
        m, w = mems["coef"]
        off = np.asarray(m["offset"], dtype=np.int64).reshape(L, L, S)
        cells = w.reshape(n, int(m["words_per_cell"]))
        p, q, s = np.nonzero(off >= 0)
        coef[p, q, :, s] = cells[:, off[p, q, s]].T

    def per_layer(name: str) -> np.ndarray:
        if name not in mems:
            return np.zeros((L, n), dtype=np.int64)
        m, w = mems[name]
        k = int(m["layers_stored"])
        return np.ascontiguousarray(np.broadcast_to(w.reshape(n, k).T, (L, n)), dtype=np.int64)

    def per_cell(name: str) -> np.ndarray:
        return mems[name][1] if name in mems else np.zeros(n, dtype=np.int64)

    bnd = doc["pruning"]["grid_boundary"]
    if "nbr" in mems:
        nbr = mems["nbr"][1].reshape(n, S)
    elif grid is not None and bnd is not None and bnd["rows"] in BOUNDARY_RULES and bnd["cols"] in BOUNDARY_RULES:
        nbr = grid_table(grid[0], grid[1], bnd["rows"], bnd["cols"])
    else:
        raise ValueError(f"{out / MANIFEST}: no neighbour table and no grid boundary rules; {_FIX}")
    self_coef, bias, input_coef = per_layer("self_coef"), per_layer("bias"), per_cell("input_coef")
    report = report_from_dict(doc["report"], str(out / MANIFEST))
    tap_shift = doc.get("tap_shift", 0)                # manifests before block scaling have none
    if not isinstance(tap_shift, int) or isinstance(tap_shift, bool) or abs(tap_shift) > 62:
        raise ValueError(f"{out / MANIFEST}: tap_shift {tap_shift!r} is not an integer in [-62, 62]; {_FIX}")
    tap = fm.tap_for(tap_shift)
    return Program(kind=doc["kind"], integrator=doc["integrator"], h=float(doc["h"]), formats=fm, n_layers=L,
                   grid=grid, nbr=nbr, coef=coef, self_coef=self_coef, input_coef=input_coef, bias=bias,
                   fixed=per_cell("fixed").astype(bool), u_scale=float(doc["u_scale"]),
                   f_scale=float(doc["f_scale"]), coef_float=to_float(coef, tap),
                   self_float=to_float(self_coef, fm.coef), input_float=to_float(input_coef, tap),
                   bias_float=to_float(bias, bias_format(fm)), report=report, provenance=dict(doc["provenance"]),
                   tap_shift=tap_shift)


def read_export(out_dir: str | os.PathLike) -> Program:
    """Rebuild the :class:`Program` exported into ``out_dir`` (needs ``manifest.json``).

    Verifies the sha256 of every file the manifest lists (a changed or missing file is refused,
    named) and reads the words from the hex images, or from ``cnn_program.h`` when no hex was
    exported. Raw words, formats, modes, h, integrator, scales, grid, neighbour table, fixed mask,
    report and provenance come back exactly; the float fields are the real values of the words.
    """
    out = Path(out_dir)
    doc = _load_manifest(out)
    _verify(out, doc.get("files", {}))
    try:
        return _rebuild(out, doc)
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError(f"{out / MANIFEST}: malformed ({type(exc).__name__}: {exc}); {_FIX}") from None
