"""Chip configurations as YAML data: shipped ones by name, or a path (docs/microarch.md)."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from fixedpoint import Format, OVERFLOW, ROUNDING
from templates.program import NOISE_SHAPINGS, TAP_SCALINGS, ChipFormats
from cnn_array.chips.energy_table import ChipEnergy
from cnn_array.memory import ChipMemory
from cnn_array.microarch import MicroArch
from cnn_array.schema import Doc

__all__ = ["Chip", "HERE", "load_chip", "names"]

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Chip:
    """A chip configuration: its arithmetic (``formats``) and the rest of its YAML, validated."""

    name: str
    kind: str                      # "digital" | "analog"
    description: str
    formats: ChipFormats | None    # None for analog arrays
    source: str                    # file it was loaded from
    microarch: MicroArch | None = None   # digital chips with a micro-architecture section
    extra: dict = field(default_factory=dict)   # sections other models read (analog)
    memory: ChipMemory | None = None     # on-chip memories per PE (None: unbounded; docs/tiling.md)
    energy: ChipEnergy | None = None     # per-action energies (None: not priced; docs/energy.md)


def names() -> list[str]:
    """Names of the shipped chips."""
    return sorted(p.stem for p in HERE.glob("*.yaml"))


def _format(doc: Doc, key: str) -> Format:
    txt = doc.text(key)
    try:
        return Format.parse(txt)
    except ValueError as exc:
        doc.fail(key, "a signed fixed-point format like s16.12", txt) if "format" in str(exc) else None
        raise ValueError(f"{doc.where}: {doc.path}.{key}: {exc}") from None


def load_chip(name_or_path: str | Path) -> Chip:
    """Load a shipped chip by name or a chip YAML by path, validated with one-line errors. A file
    is parsed once while it is unchanged (same size and modification time); the chip is shared,
    so its ``extra`` sections are not to be modified."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        p = HERE / f"{name_or_path}.yaml"
        if not p.is_file():
            raise ValueError(f"unknown chip {str(name_or_path)!r}; shipped chips: {', '.join(names())} "
                             "(or give a path to a chip YAML)")
    try:
        st = p.stat()
    except OSError:
        return _parse(p)          # Doc.load names what is wrong with the path
    return _parse_unchanged(p, st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=32)
def _parse_unchanged(p: Path, _mtime_ns: int, _size: int) -> Chip:
    return _parse(p)


def _parse(p: Path) -> Chip:
    """The chip of YAML file ``p``, validated."""
    doc = Doc.load(p)
    doc.check_keys({"name", "kind", "description", "arithmetic", "microarch", "analog", "integrator", "memory",
                    "energy"})
    kind = doc.text("kind", choices=("digital", "analog"))
    formats = None
    if kind == "digital":
        ar = doc.sub("arithmetic")
        ar.check_keys({"state", "coef", "velocity", "acc_bits", "rounding", "overflow", "coef_rounding",
                       "acc_overflow", "tap_scaling", "noise_shaping", "dither_seed"})
        try:
            formats = ChipFormats(
                name=doc.text("name"), state=_format(ar, "state"), coef=_format(ar, "coef"),
                velocity=_format(ar, "velocity") if ar.has("velocity") else None,
                acc_bits=int(ar.number("acc_bits", integer=True, lo=2, hi=62)),
                rounding=ar.text("rounding", "half_even", choices=ROUNDING),
                overflow=ar.text("overflow", "saturate", choices=OVERFLOW),
                coef_rounding=ar.text("coef_rounding", "half_even", choices=ROUNDING),
                acc_overflow=ar.text("acc_overflow", "saturate", choices=OVERFLOW),
                tap_scaling=ar.text("tap_scaling", "none", choices=TAP_SCALINGS),
                noise_shaping=ar.text("noise_shaping", "none", choices=NOISE_SHAPINGS),
                dither_seed=int(ar.number("dither_seed", 0, integer=True, lo=0, hi=2 ** 31 - 1)))
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith(doc.where) else f"{doc.where}: arithmetic: {msg}") from None
        for key, fmt, what in (("state", formats.state, "the cell output range [-1, 1]"),
                               ("coef", formats.coef, "the self coefficient 1 - h gamma / m, about 1")):
            if fmt.max_value < 1.0:
                raise ValueError(f"{doc.where}: arithmetic.{key}: {fmt} cannot hold 1.0 (its largest value is "
                                 f"{fmt.max_value:g}), which {what} needs; give it at least 2 integer bits "
                                 f"(e.g. s{fmt.word_bits}.{fmt.word_bits - 2})")
    extra = {k: doc.data[k] for k in ("analog", "integrator") if k in doc.data}
    ma = MicroArch.from_doc(doc.sub("microarch")) if doc.has("microarch") else None
    mem = None
    if doc.has("memory"):
        if ma is None:
            raise ValueError(f"{doc.where}: memory: the memories belong to the PEs of a microarch section, and this "
                             "chip has none; add a microarch section or remove memory")
        mem = ChipMemory.from_doc(doc.sub("memory"))
    energy = ChipEnergy.from_doc(doc.sub("energy"), kind) if doc.has("energy") else None
    return Chip(name=doc.text("name"), kind=kind, description=doc.text("description", ""),
                formats=formats, source=str(p), extra=extra, microarch=ma, memory=mem, energy=energy)
