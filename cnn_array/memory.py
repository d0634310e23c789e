"""On-chip memories of a digital chip (the ``memory:`` section of its YAML) and what a program needs of them.

Every PE of the reference micro-architecture (docs/microarch.md) owns three memories, sized in
words of the chip's word width:

- **state memory** (``state_words_per_pe``): the two banks (read, write) of the state words of
  its column stripe plus its two ghost columns, all layers; u and w for second-order cells, x for
  first-order ones; with ``noise_shaping: error_feedback`` also the two remainders of each cell it
  owns;
- **template memory** (``template_words_per_pe``): the coefficient streams of a space-variant
  program, T_p words per (live cell, layer) (self and input coefficients included); a
  space-invariant program's taps sit in registers and cost none. A first-order program's per-cell
  constant g (input and bias term, computed once per run) sits here too, one word per (cell, layer);
- **line buffer** (``line_buffer_words_per_pe``): rows r - 1, r, r + 1 of the stripe and its
  ghost columns, all layers: 3 L (stripe + 2) words.

With one PE there are no ghost columns (a wrapped grid's neighbours are the PE's own columns).
``footprint(prog, ma)`` is the largest need over the PEs; ``ChipMemory.overflow`` says which
memory a footprint exceeds. A program that does not fit runs in tiles (``cnn_array.tiling``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from cnn_array.microarch import MicroArch, active_taps, space_variant, stripes
from cnn_array.schema import Doc
from templates.program import Program

__all__ = ["cell_words", "ChipMemory", "Footprint", "footprint", "stripe_footprint"]

_MAX_WORDS = 2 ** 40


@dataclass(frozen=True)
class Footprint:
    """Words a program needs of each memory of the busiest PE (words of the chip's word width)."""

    state: int
    template: int
    line_buffer: int

    def as_dict(self) -> dict:
        """The footprint as a JSON-ready dict (words per PE)."""
        return {"state_words_per_pe": self.state, "template_words_per_pe": self.template,
                "line_buffer_words_per_pe": self.line_buffer}


@dataclass(frozen=True)
class ChipMemory:
    """Capacities of the memories of one PE (words; the ``memory:`` section of a chip YAML)."""

    state_words_per_pe: int
    template_words_per_pe: int
    line_buffer_words_per_pe: int

    @classmethod
    def from_doc(cls, doc: Doc) -> ChipMemory:
        """Parse and validate a ``memory`` mapping (one-line errors naming the file, the field and the fix)."""
        keys = ("state_words_per_pe", "template_words_per_pe", "line_buffer_words_per_pe")
        doc.check_keys(set(keys))
        vals = [int(doc.number(k, integer=True, lo=1, hi=_MAX_WORDS)) for k in keys]
        return cls(*vals)

    def overflow(self, need: Footprint) -> list[str]:
        """One clause per memory that ``need`` exceeds (empty when it fits)."""
        out = []
        for what, key, words, cap in (("state memory", "state_words_per_pe", need.state, self.state_words_per_pe),
                                      ("template memory", "template_words_per_pe", need.template,
                                       self.template_words_per_pe),
                                      ("line buffer", "line_buffer_words_per_pe", need.line_buffer,
                                       self.line_buffer_words_per_pe)):
            if words > cap:
                out.append(f"{what} {words} words per PE > {cap} (memory.{key})")
        return out

    def fits(self, need: Footprint) -> bool:
        """Whether ``need`` fits every memory."""
        return not self.overflow(need)

    def as_dict(self) -> dict:
        """The capacities as a JSON-ready dict (words per PE)."""
        return {"state_words_per_pe": self.state_words_per_pe, "template_words_per_pe": self.template_words_per_pe,
                "line_buffer_words_per_pe": self.line_buffer_words_per_pe}


def cell_words(prog: Program, streamed: bool | None = None) -> tuple[int, int, int]:
    """Words per cell of ``prog``: (banked state words in one bank, all layers; error-feedback
    remainder words of an owned cell; template words of a live cell, all layers). ``streamed``
    overrides whether the coefficients stream from template memory (default: the program is
    space-variant)."""
    L = prog.n_layers
    banked = 2 if prog.kind == "second_order" else 1
    remainders = 2 if prog.datapath.ef else 0
    sv = space_variant(prog) if streamed is None else streamed
    tmpl = int(active_taps(prog).sum()) if sv else 0
    bias = L if prog.kind == "first_order" and bool(prog.bias.any()) else 0
    return banked * L, remainders * L, tmpl + bias


def footprint(prog: Program, ma: MicroArch) -> Footprint:
    """What ``prog`` needs of the memories of the busiest PE of ``ma`` (see the module docstring).

    A general mesh (no grid) is split evenly over the PEs, without ghost columns or line buffer:
    a lower bound of what a neighbour-table design would need.
    """
    words = cell_words(prog)
    banked, remainders, tmpl = words
    live = ~prog.fixed
    if prog.grid is None:
        cells = math.ceil(prog.n_cells / ma.pes)
        owned_live = math.ceil(int(live.sum()) / ma.pes)
        return Footprint(2 * banked * cells + remainders * cells, owned_live * tmpl, 0)
    rows, cols = prog.grid
    live2 = live.reshape(rows, cols)
    state = template = line = 0
    for c0, c1 in stripes(cols, ma.pes):
        if c1 == c0:
            continue
        fp = stripe_footprint(prog.n_layers, ma.pes, rows, c1 - c0, words)
        state, line = max(state, fp.state), max(line, fp.line_buffer)
        template = max(template, int(live2[:, c0:c1].sum()) * tmpl)
    return Footprint(state, template, line)


def stripe_footprint(layers: int, pes: int, rows: int, width: int, words: tuple[int, int, int]) -> Footprint:
    """Footprint of one PE (of ``pes``) owning a stripe of ``rows`` x ``width`` cells, all live,
    given ``words`` = ``cell_words(...)``."""
    banked, remainders, tmpl = words
    ghosts = 2 if pes > 1 else 0
    return Footprint(2 * banked * rows * (width + ghosts) + remainders * rows * width, rows * width * tmpl,
                     3 * layers * (width + ghosts))
