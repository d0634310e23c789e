"""Template and chip-program files: HDF5 (h5py), schema version 1, documented in docs/template_files.md.

A template file (root attribute ``format = "cnnchip-template"``) holds a :class:`Template` exactly:

    /nbr      int64   (n, S)        tap -> source cell, -1 absent
    /weights  float64 (L, L, n, S)  N/m
    /mass     float64 (n,)          kg, > 0
    /damping  float64 (n,)          N s/m, >= 0
    /fixed    uint8   (n,)          0/1 (bool accepted on read)
    /rest     float64 (n, 3)        m
    /faces    int64   (m, 3)        vertex ids in [0, n)
    root attrs: format, schema_version, package_version, rows, cols (-1, -1 for a general mesh),
                wrap_cols (0/1)
    /provenance (group): one attribute per provenance key, its value as JSON text

A program file (``format = "cnnchip-program"``) holds every field of a :class:`Program`: the raw
integer words (/coef, /self_coef, /input_coef, /bias, /nbr, /fixed), the exact folded floats
(/coef_float, /self_float, /input_float, /bias_float), root attributes kind, integrator, h,
u_scale, f_scale, rows, cols, a /formats group (one attribute per ChipFormats field: word formats
as strings like ``"s18.14"``, ``""`` for an unset one, modes as their names, acc_bits), and the
/provenance and /report groups (JSON text per attribute).

Writes are atomic (the whole file goes to a temporary file that is renamed over the target).
Loading refuses anything that is not exactly this schema with one line naming the file and the
offending dataset or attribute.
"""
from __future__ import annotations

import json
import os
from dataclasses import Field, fields
from pathlib import Path
from typing import NoReturn
from collections.abc import Callable

import h5py
import numpy as np

from fixedpoint import Format
from templates import __version__
from templates.atomic import atomic_path
from templates.program import (FIRST_ORDER_INTEGRATORS, SECOND_ORDER_INTEGRATORS, ChipFormats, Program,
                               QuantReport)
from templates.template import GRID_SLOTS, Template

__all__ = ["MAX_DAMPING", "MAX_MASS", "MAX_WEIGHT", "MIN_MASS", "bias_format", "file_format", "formats_from_dict",
           "formats_to_dict", "load", "load_program", "PROGRAM_FORMAT", "report_from_dict", "report_to_dict", "save",
           "save_program", "SCHEMA_VERSION", "TEMPLATE_FORMAT"]

SCHEMA_VERSION = 1
TEMPLATE_FORMAT = "cnnchip-template"
PROGRAM_FORMAT = "cnnchip-program"
_FIX = {TEMPLATE_FORMAT: "the file is corrupt, rebuild it with `cnnchip templates build`",
        PROGRAM_FORMAT: "the file is corrupt, rebuild it with `cnnchip export ... --format h5`"}

# dataset -> (kind, shape); a str dimension is a size symbol that must agree across datasets
_TEMPLATE_DATASETS = {
    "nbr": ("int", ("n", "S")),
    "weights": ("float", ("L", "L", "n", "S")),
    "mass": ("float", ("n",)),
    "damping": ("float", ("n",)),
    "fixed": ("bool", ("n",)),
    "rest": ("float", ("n", 3)),
    "faces": ("int", ("m", 3)),
}
_PROGRAM_DATASETS = {
    "nbr": ("int", ("n", "S")),
    "coef": ("int", ("L", "L", "n", "S")),
    "self_coef": ("int", ("L", "n")),
    "input_coef": ("int", ("n",)),
    "bias": ("int", ("L", "n")),
    "fixed": ("bool", ("n",)),
    "coef_float": ("float", ("L", "L", "n", "S")),
    "self_float": ("float", ("L", "n")),
    "input_float": ("float", ("n",)),
    "bias_float": ("float", ("L", "n")),
}
_DTYPE_TEXT = {"int": "int64", "float": "float64", "bool": "uint8 or bool"}


class _Reader:
    """Validating reader of one open file; every failure is one line naming file and object."""

    def __init__(self, path: Path, f: h5py.File, kind: str):
        self.path, self.f, self.kind = path, f, kind
        self.dims: dict[str, tuple[int, str]] = {}

    def fail(self, where: str, what: str, fix: str | None = None) -> NoReturn:
        raise ValueError(f"{self.path}: {where}: {what}; {fix or _FIX[self.kind]}")

    def attr(self, name: str, kind: type) -> object:
        """Root attribute ``name`` checked to be an int, float, bool or str."""
        if name not in self.f.attrs:
            self.fail(f"root attribute {name!r}", "missing")
        v = self.f.attrs[name]
        if isinstance(v, bytes):
            v = v.decode("utf-8", "replace")
        if kind is str:
            if not isinstance(v, str):
                self.fail(f"root attribute {name!r}", f"expected text, got {v!r}")
            return v
        if isinstance(v, np.ndarray) and v.shape == ():
            v = v[()]
        if kind is float and isinstance(v, (float, np.floating, int, np.integer)) and not isinstance(v, bool):
            return float(v)
        if kind in (int, bool) and isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            if kind is bool and int(v) not in (0, 1):
                self.fail(f"root attribute {name!r}", f"expected 0 or 1, got {v!r}")
            return kind(v)
        self.fail(f"root attribute {name!r}", f"expected {kind.__name__}, got {v!r}")

    def json_group(self, name: str) -> dict:
        """Group ``name`` whose attributes are JSON texts -> dict."""
        g = self.f.get(name)
        if not isinstance(g, h5py.Group):
            self.fail(f"/{name}", "missing group")
        out = {}
        for key, raw in g.attrs.items():
            text = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else raw
            try:
                out[key] = json.loads(text)
            except (TypeError, ValueError):
                self.fail(f"/{name}.{key}", f"not JSON text: {str(text)[:40]!r}")
        return out

    def dataset(self, name: str, kind: str, shape: tuple) -> np.ndarray:
        """Dataset ``/name``: present, of ``kind``, of ``shape`` (symbols agree), read into memory."""
        ds = self.f.get(name)
        where = f"/{name}"
        if ds is None:
            self.fail(where, "missing dataset")
        if not isinstance(ds, h5py.Dataset):
            self.fail(where, f"is a {type(ds).__name__}, expected a dataset")
        dt = ds.dtype
        ok = {"int": dt.kind == "i" and dt.itemsize == 8,
              "float": dt.kind == "f" and dt.itemsize == 8,
              "bool": (dt.kind == "u" and dt.itemsize == 1) or dt.kind == "b"}[kind]
        if not ok:
            self.fail(where, f"dtype {dt}, expected {_DTYPE_TEXT[kind]}")
        if ds.ndim != len(shape):
            self.fail(where, f"shape {ds.shape}, expected {len(shape)} dimensions {_shape_text(shape)}")
        for axis, (size, want) in enumerate(zip(ds.shape, shape)):
            if isinstance(want, int):
                if size != want:
                    self.fail(where, f"shape {ds.shape}, expected {_shape_text(shape)} (axis {axis} must be {want})")
            elif want not in self.dims:
                self.dims[want] = (size, where)
            elif self.dims[want][0] != size:
                bound, src = self.dims[want]
                self.fail(where, f"shape {ds.shape} does not match {want}={bound} from {src}")
        try:
            data = ds[()]
        except (OSError, RuntimeError, KeyError) as exc:
            self.fail(where, f"unreadable ({_one_line(exc)})")
        native = {"int": np.int64, "float": np.float64, "bool": np.uint8}[kind]
        return np.ascontiguousarray(data, dtype=native)

    def count(self, name: str, bad: np.ndarray, what: str, values: np.ndarray) -> None:
        """Fail if any ``bad``: '/name: k <what> (first at index i: v)'."""
        if bad.any():
            flat = int(np.flatnonzero(bad.ravel())[0])
            idx = np.unravel_index(flat, bad.shape)
            at = str(int(idx[0])) if len(idx) == 1 else str(tuple(int(i) for i in idx))
            self.fail(f"/{name}", f"{int(bad.sum())} {what} (first at index {at}: {values.ravel()[flat].item()!r})")

    def finite(self, name: str, x: np.ndarray) -> None:
        self.count(name, ~np.isfinite(x), "non-finite values", x)

    def grid(self, n: int, S: int) -> tuple[int, int] | None:
        rows, cols = self.attr("rows", int), self.attr("cols", int)
        if rows == -1 and cols == -1:
            return None
        if rows <= 0 or cols <= 0 or rows * cols != n:
            self.fail("root attributes rows, cols", f"grid {rows}x{cols} does not match n={n} cells from /nbr "
                      "(use -1, -1 for a general mesh)")
        if S != GRID_SLOTS:
            self.fail("/nbr", f"a grid net has {GRID_SLOTS} tap slots, got S={S}")
        return rows, cols


def _shape_text(shape: tuple) -> str:
    return "(" + ", ".join(str(d) for d in shape) + ")"


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _open(path: str | os.PathLike, kind: str) -> tuple[Path, h5py.File]:
    """Open ``path`` read-only, refusing missing files, non-HDF5 and unreadable (truncated) files."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such file; check the path")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        with open(p, "rb") as fh:
            head = fh.read(8)
        what = ("is damaged or truncated (" + _one_line(exc) + ")" if head == b"\x89HDF\r\n\x1a\n"
                else "is not an HDF5 file")
        raise ValueError(f"{p}: {what}; {_FIX[kind]}") from None
    return p, f


def file_format(path: str | os.PathLike) -> str | None:
    """The ``format`` attribute of an HDF5 file (template or program), or None when it has none or
    is not a readable HDF5 file (``load`` / ``load_program`` then say why in one line)."""
    try:
        with h5py.File(path, "r") as f:
            v = f.attrs.get("format")
    except (OSError, ValueError):
        return None
    return v.decode() if isinstance(v, bytes) else (str(v) if v is not None else None)


def _check_header(r: _Reader) -> None:
    if "format" not in r.f.attrs:
        r.fail("root attribute 'format'", f"missing (expected {r.kind!r})", "give a file written by cnnchip")
    fmt = r.attr("format", str)
    if fmt != r.kind:
        other = {TEMPLATE_FORMAT: "load it with templates.files.load", PROGRAM_FORMAT:
                 "load it with templates.files.load_program"}.get(fmt, "give a file written by cnnchip")
        r.fail("root attribute 'format'", f"is {fmt!r}, expected {r.kind!r}", other)
    version = r.attr("schema_version", int)
    if version > SCHEMA_VERSION:
        r.fail("root attribute 'schema_version'", f"{version} was written by a newer cnnchip (this one reads "
               f"up to {SCHEMA_VERSION})", "upgrade cnnchip")
    if version < 1:
        r.fail("root attribute 'schema_version'", f"{version} is not a valid schema version (>= 1)")


def _write_header(f: h5py.File, kind: str, grid: tuple[int, int] | None) -> None:
    f.attrs["format"] = kind
    f.attrs["schema_version"] = np.int64(SCHEMA_VERSION)
    f.attrs["package_version"] = __version__
    rows, cols = grid if grid is not None else (-1, -1)
    f.attrs["rows"] = np.int64(rows)
    f.attrs["cols"] = np.int64(cols)


def _write_json_group(f: h5py.File, name: str, data: dict, where: str) -> None:
    g = f.create_group(name)
    for key, value in data.items():
        try:
            g.attrs[str(key)] = json.dumps(value, sort_keys=True)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {name} entry {key!r} = {value!r} is not JSON-serialisable; "
                             "keep provenance to text, numbers, booleans and lists") from None


def _write(path: str | os.PathLike, fill: Callable[[h5py.File], None]) -> None:
    """Write a whole HDF5 file through ``fill`` into a temporary file, close it, then rename it."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        fill(f)


def save(path: str | os.PathLike, template: Template) -> None:
    """Write ``template`` to ``path`` (schema above), atomically."""
    t = template

    def fill(f: h5py.File) -> None:
        _write_header(f, TEMPLATE_FORMAT, t.grid)
        f.attrs["wrap_cols"] = np.int64(bool(t.wrap_cols))
        f.create_dataset("nbr", data=np.asarray(t.nbr, dtype=np.int64))
        f.create_dataset("weights", data=np.asarray(t.weights, dtype=np.float64))
        f.create_dataset("mass", data=np.asarray(t.mass, dtype=np.float64))
        f.create_dataset("damping", data=np.asarray(t.damping, dtype=np.float64))
        f.create_dataset("fixed", data=np.asarray(t.fixed, dtype=bool).astype(np.uint8))
        f.create_dataset("rest", data=np.asarray(t.rest, dtype=np.float64))
        f.create_dataset("faces", data=np.asarray(t.faces, dtype=np.int64))
        _write_json_group(f, "provenance", t.provenance, str(path))

    _write(path, fill)


MAX_WEIGHT = 1e12         # N/m per tap: a steel plate of 1 m at 1 mm is 2e8
MIN_MASS, MAX_MASS = 1e-15, 1e6      # kg per cell
MAX_DAMPING = 1e12        # N s/m per cell


def load(path: str | os.PathLike) -> Template:
    """Read and validate a template file written by :func:`save`.

    Raises ``ValueError`` with one line naming the file and the offending dataset for: a file that
    is not HDF5 or is truncated, a wrong ``format`` attribute, a newer ``schema_version``, a missing
    dataset, a wrong dtype or shape (n, L, S, m must agree), NaN/inf, non-positive masses,
    negative damping, ``nbr`` outside [-1, n), ``faces`` outside [0, n), ``fixed`` not 0/1.
    """
    p, f = _open(path, TEMPLATE_FORMAT)
    with f:
        r = _Reader(p, f, TEMPLATE_FORMAT)
        _check_header(r)
        d = {name: r.dataset(name, kind, shape) for name, (kind, shape) in _TEMPLATE_DATASETS.items()}
        n, S = d["nbr"].shape
        grid = r.grid(n, S)
        wrap = r.attr("wrap_cols", bool)
        if wrap and (grid is None or grid[1] < 3):
            r.fail("root attribute 'wrap_cols'", "is 1 but the net has no grid of at least 3 columns")
        prov = r.json_group("provenance")
    for name in ("weights", "mass", "damping", "rest"):
        r.finite(name, d[name])
    r.count("mass", d["mass"] <= 0, "non-positive masses (kg, must be > 0)", d["mass"])
    r.count("damping", d["damping"] < 0, "negative damping values (N s/m, must be >= 0)", d["damping"])
    r.count("nbr", (d["nbr"] < -1) | (d["nbr"] >= n), f"values outside [-1, {n})", d["nbr"])
    r.count("faces", (d["faces"] < 0) | (d["faces"] >= n), f"vertex ids outside [0, {n})", d["faces"])
    r.count("fixed", d["fixed"] > 1, "values other than 0/1", d["fixed"])
    # physical ranges: beyond them the folded step overflows float64 (omega^2 = k / m) long before a chip
    r.count("weights", np.abs(d["weights"]) > MAX_WEIGHT, f"tap weights beyond {MAX_WEIGHT:g} N/m", d["weights"])
    r.count("mass", (d["mass"] < MIN_MASS) | (d["mass"] > MAX_MASS),
            f"masses outside [{MIN_MASS:g}, {MAX_MASS:g}] kg", d["mass"])
    r.count("damping", d["damping"] > MAX_DAMPING, f"damping values beyond {MAX_DAMPING:g} N s/m", d["damping"])
    if d["faces"].shape[0] == 0:
        r.fail("/faces", "no triangles: a net needs at least one", "write the net's faces")
    lonely = (d["nbr"] < 0).all(axis=1)
    r.count("nbr", lonely, "cells without any neighbour (every slot -1)", np.arange(n))
    return Template(n_layers=int(d["weights"].shape[0]), grid=grid, wrap_cols=wrap, nbr=d["nbr"],
                    weights=d["weights"], mass=d["mass"], damping=d["damping"], fixed=d["fixed"].astype(bool),
                    rest=d["rest"], faces=d["faces"], provenance=prov)


def save_program(path: str | os.PathLike, program: Program) -> None:
    """Write every field of ``program`` to ``path`` (schema above), atomically."""
    pr = program
    fm = pr.formats

    def fill(f: h5py.File) -> None:
        _write_header(f, PROGRAM_FORMAT, pr.grid)
        f.attrs["kind"] = pr.kind
        f.attrs["integrator"] = pr.integrator
        g = f.create_group("formats")
        for key, value in formats_to_dict(fm).items():
            g.attrs[key] = "" if value is None else (np.int64(value) if isinstance(value, int) else value)
        for key in ("h", "u_scale", "f_scale"):
            f.attrs[key] = np.float64(getattr(pr, key))
        f.attrs["tap_shift"] = np.int64(pr.tap_shift)
        for name, (kind, _) in _PROGRAM_DATASETS.items():
            arr = np.asarray(getattr(pr, name))
            arr = arr.astype(np.uint8) if kind == "bool" else arr.astype(np.int64 if kind == "int" else np.float64)
            f.create_dataset(name, data=arr)
        _write_json_group(f, "provenance", pr.provenance, str(path))
        _write_json_group(f, "report", report_to_dict(pr.report), str(path))

    _write(path, fill)


def report_to_dict(report: QuantReport) -> dict:
    """A :class:`QuantReport` as plain JSON-able values (layer pairs as [p, q] lists)."""
    out = {f.name: getattr(report, f.name) for f in fields(QuantReport)}
    out["zero_layer_pairs"] = [[int(p), int(q)] for p, q in report.zero_layer_pairs]
    return out


def report_from_dict(data: dict, where: str) -> QuantReport:
    """Inverse of :func:`report_to_dict`; ``ValueError`` naming ``where`` for missing/unknown keys."""
    names = [f.name for f in fields(QuantReport)]
    if not isinstance(data, dict) or set(data) != set(names):
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{where}: quantization report has keys {got}, expected {sorted(names)}")
    d = dict(data)
    try:
        d["zero_layer_pairs"] = [(int(p), int(q)) for p, q in d["zero_layer_pairs"]]
    except (TypeError, ValueError):
        raise ValueError(f"{where}: quantization report zero_layer_pairs must be a list of [p, q] pairs") from None
    return QuantReport(**d)


def _format_kind(f: Field) -> str:
    """'format', 'int' or 'str': how a ChipFormats field is written."""
    t = str(f.type)
    return "format" if "Format" in t else ("int" if t in ("int", "<class 'int'>") else "str")


def formats_to_dict(fm: ChipFormats) -> dict:
    """Every field of ``fm`` as plain values: word formats as strings (``"s18.14"``), unset ones None."""
    return {f.name: (str(v) if isinstance(v, Format) else v) for f in fields(ChipFormats)
            for v in [getattr(fm, f.name)]}


def formats_from_dict(data: dict, where: str) -> ChipFormats:
    """Inverse of :func:`formats_to_dict` (None or "" = unset format); one-line ``ValueError``."""
    names = [f.name for f in fields(ChipFormats)]
    if not isinstance(data, dict):
        raise ValueError(f"{where}: chip formats must be a mapping, got {type(data).__name__}")
    data = {"tap_scaling": "none", "noise_shaping": "none", "dither_seed": 0, **data}   # files before these options
    missing = [k for k in names if k not in data]
    unknown = sorted(set(data) - set(names))
    if missing or unknown:
        raise ValueError(f"{where}: chip formats " + (f"miss {missing[0]!r}" if missing else
                                                       f"have unknown key {unknown[0]!r}"))
    kw = {}
    for f in fields(ChipFormats):
        v, kind = data[f.name], _format_kind(f)
        if kind == "format":
            kw[f.name] = Format.parse(v) if v not in (None, "") else None
        elif kind == "int":
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise ValueError(f"{where}: chip formats {f.name} = {v!r} must be an integer")
            kw[f.name] = int(v)
        else:
            kw[f.name] = v if isinstance(v, str) else str(v)
    try:
        return ChipFormats(**kw)
    except ValueError as exc:
        raise ValueError(f"{where}: {_one_line(exc)}") from None


def bias_format(fm: ChipFormats) -> Format:
    """Format of the bias words: ``acc_bits`` wide, coef x state units (frac = coef.frac + state.frac)."""
    return Format(fm.acc_bits, fm.coef.frac_bits + fm.state.frac_bits)


def _chip_formats(r: _Reader) -> ChipFormats:
    g = r.f.get("formats")
    if not isinstance(g, h5py.Group):
        r.fail("/formats", "missing group")
    data = {k: (v.decode() if isinstance(v, bytes) else v.item() if isinstance(v, np.generic) else v)
            for k, v in g.attrs.items()}
    try:
        return formats_from_dict(data, "/formats")
    except ValueError as exc:
        r.fail("/formats", str(exc).removeprefix("/formats: "))


def load_program(path: str | os.PathLike) -> Program:
    """Read and validate a program file written by :func:`save_program` (one-line errors as :func:`load`).

    Besides dtypes and shapes, every raw word must lie in its format's range (taps, self and input
    coefficients in the coef format, bias in the accumulator format), floats must be finite, and
    the integrator must belong to the program kind.
    """
    p, f = _open(path, PROGRAM_FORMAT)
    with f:
        r = _Reader(p, f, PROGRAM_FORMAT)
        _check_header(r)
        fm = _chip_formats(r)
        kind, integrator = r.attr("kind", str), r.attr("integrator", str)
        valid = {"second_order": SECOND_ORDER_INTEGRATORS, "first_order": FIRST_ORDER_INTEGRATORS}
        if kind not in valid:
            r.fail("root attribute 'kind'", f"{kind!r} is not one of {', '.join(valid)}")
        if integrator not in valid[kind]:
            r.fail("root attribute 'integrator'", f"{integrator!r} is not valid for {kind} cells "
                   f"({', '.join(valid[kind])})")
        scal = {k: r.attr(k, float) for k in ("h", "u_scale", "f_scale")}
        tap_shift = r.attr("tap_shift", int) if "tap_shift" in r.f.attrs else 0     # files before block scaling
        for k, v in scal.items():
            if not (np.isfinite(v) and v > 0):
                r.fail(f"root attribute {k!r}", f"{v!r} must be a positive finite number")
        d = {name: r.dataset(name, kind_, shape) for name, (kind_, shape) in _PROGRAM_DATASETS.items()}
        n, S = d["nbr"].shape
        grid = r.grid(n, S)
        prov = r.json_group("provenance")
        rep = r.json_group("report")
    try:
        report = report_from_dict(rep, f"{p}: /report")
    except ValueError as exc:
        raise ValueError(f"{exc}; {_FIX[PROGRAM_FORMAT]}") from None
    for name in ("coef_float", "self_float", "input_float", "bias_float"):
        r.finite(name, d[name])
    r.count("nbr", (d["nbr"] < -1) | (d["nbr"] >= n), f"values outside [-1, {n})", d["nbr"])
    r.count("fixed", d["fixed"] > 1, "values other than 0/1", d["fixed"])
    tap = fm.tap_for(tap_shift)
    for name, fmt in (("coef", tap), ("self_coef", fm.coef), ("input_coef", tap), ("bias", bias_format(fm))):
        x = d[name]
        r.count(name, (x < fmt.min_raw) | (x > fmt.max_raw), f"raw words outside the {fmt} range "
                f"[{fmt.min_raw}, {fmt.max_raw}]", x)
    return Program(kind=kind, integrator=integrator, h=scal["h"], formats=fm, n_layers=int(d["coef"].shape[0]),
                   grid=grid, nbr=d["nbr"], coef=d["coef"], self_coef=d["self_coef"], input_coef=d["input_coef"],
                   bias=d["bias"], fixed=d["fixed"].astype(bool), u_scale=scal["u_scale"],
                   f_scale=scal["f_scale"], coef_float=d["coef_float"], self_float=d["self_float"],
                   input_float=d["input_float"], bias_float=d["bias_float"], report=report, provenance=prov,
                   tap_shift=tap_shift)
