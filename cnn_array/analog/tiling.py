"""Images larger than the analog array, run window by window on one die (docs/tiling.md).

An M x N image on an R x C array is cut into windows of at most R x C pixels that overlap: along
an axis of n pixels on an array of a cells with halo h, one window if n <= a, else
t = ceil((n - 2 h) / (a - 2 h)) windows of a pixels whose starts are spread evenly over
[0, n - a]. Window i owns the pixels from the middle of its overlap with window i - 1 to the
middle of its overlap with window i + 1 (the owned blocks partition the image), so every seam
has at least h pixels of context on either side (often more: the windows are spread evenly).

Each window runs the whole operation on the physical array (``AnalogArray.prepare`` / ``settle``
/ ``read``): the same die, so every window sees the same mismatch pattern (a pixel at window
position (i, j) is computed by array cell (i, j)), and the die's noise stream continues from
window to window, as on a chip. The card's boundary condition holds at the array edges, which are
the image edges for edge windows and halo edges otherwise. The output keeps each window's owned
block.

**Halo rule** (``influence_halo``): a template without off-centre A taps reads its neighbours only
through B u, so the output of a pixel depends on pixels one cell away: a halo of 1 is exact.
A coupled template (off-centre A) propagates information across the array while it settles, as
far as the transient carries it (without bound for propagating templates such as HOLE or CCD);
its default halo is ``COUPLED_HALO`` cells, and the caller sets another (``halo=``).

**Border effect** (``TiledArray.border_effect``): what tiling alone changes. Two noise-free runs
(noise_rms = 0; the die's mismatch kept): the tiled run on this die, and one run on a
hypothetical array as large as the image whose every cell carries the mismatch of the die cell
that computed that pixel in the tiled run. Their outputs differ only through the tiling (cut
couplings, the boundary condition at halo edges, the halo pixels' own mismatch): the count of
pixels whose output ADC code differs, the largest difference and how far from a seam the
differences reach.

**Cost**: the template is loaded once; every window loads its input (and image initial state)
and reads its output over the bus, and settles for the whole t_end: the stages of
``cnn_array.analog.timing`` summed over the windows.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cnn_array.analog.array import AnalogArray
from cnn_array.analog.timing import AnalogTiming
from cnn_array.models.firstorder_float import template_arrays

__all__ = ["axis_windows", "COUPLED_HALO", "influence_halo", "TiledArray", "TiledOperation"]

COUPLED_HALO = 8     # default halo of a coupled template, pixels (docs/tiling.md: measured border effect)


def influence_halo(card: Any) -> int:
    """The default halo of ``card`` (pixels): 1 when A has no off-centre tap (exact), else ``COUPLED_HALO``."""
    a = np.array(template_arrays(card)[0], dtype=float)
    off = a.copy()
    off[1, 1] = 0.0
    return 1 if not off.any() else COUPLED_HALO


def axis_windows(n: int, a: int, halo: int) -> list[tuple[int, int, int, int]]:
    """(start, stop, own_start, own_stop) of the windows along an axis of ``n`` pixels on an array
    of ``a`` cells with halo ``halo`` (module docstring); ValueError when the halo leaves no room."""
    if n <= a:
        return [(0, n, 0, n)]
    if 2 * halo >= a:
        raise ValueError(f"halo {halo}: two halos of {halo} leave no pixel of the {a}-cell array to keep; "
                         f"use a halo below {a // 2}")
    t = math.ceil((n - 2 * halo) / (a - 2 * halo))
    starts = [round(i * (n - a) / (t - 1)) for i in range(t)]
    cuts = [0] + [(s + e) // 2 for s, e in zip(starts[1:], [s + a for s in starts[:-1]])] + [n]
    return [(s, s + a, cuts[i], cuts[i + 1]) for i, s in enumerate(starts)]


@dataclass
class TiledOperation:
    """An operation in progress on an image larger than the array: one ``AnalogOperation`` per
    window, the stitched state ``x`` (M, N), and what the border measurement reruns."""

    windows: list                # ((r0, r1, own r0, own r1), (c0, c1, own c0, own c1)) per window
    ops: list                    # AnalogOperation per window
    x: np.ndarray                # (M, N) stitched state: each window's owned block
    halo: int                    # requested halo, pixels
    inputs: tuple                # (card, u, x0, image) as given to ``prepare``
    steps: int = 0
    t_tau: float = 0.0
    dt_tau: float = 0.0

    @property
    def program(self) -> dict:
        """The template on the DAC grids (the same for every window)."""
        return self.ops[0].program

    @property
    def overlap_min(self) -> int | None:
        """The smallest context a seam has on either side, pixels (>= the halo; None: no seam)."""
        M, N = self.x.shape
        ctx = []
        for axis, n in ((0, M), (1, N)):
            for s, e, o0, o1 in {w[axis] for w in self.windows}:
                ctx += ([o0 - s] if o0 > 0 else []) + ([e - o1] if o1 < n else [])
        return min(ctx) if ctx else None

    def stitch(self, parts: list[np.ndarray], out: np.ndarray) -> np.ndarray:
        """Write each window's owned block of ``parts`` (one (..., m, n) array per window) into ``out``."""
        for ((r0, _, a0, a1), (c0, _, b0, b1)), p in zip(self.windows, parts):
            out[..., a0:a1, b0:b1] = p[..., a0 - r0:a1 - r0, b0 - c0:b1 - c0]
        return out

    def seam_distance(self) -> np.ndarray:
        """(M, N) Chebyshev distance of each pixel from the nearest seam between owned blocks
        (pixels; M + N where there is none)."""
        M, N = self.x.shape
        out = []
        for axis, n in ((0, M), (1, N)):
            cuts = sorted({w[axis][2] for w in self.windows} - {0})
            p = np.arange(n)[:, None]
            d = np.where(p >= np.array(cuts)[None, :], p - np.array(cuts)[None, :],
                         np.array(cuts)[None, :] - 1 - p).min(axis=1) if cuts else np.full(n, M + N)
            out.append(d)
        return np.minimum(out[0][:, None], out[1][None, :])


class TiledArray:
    """An analog die that runs images larger than its array window by window (module docstring):
    the interface of ``AnalogArray`` (``prepare``, ``settle``, ``read``, ``timing``, ``params``,
    ``seed``) on ``TiledOperation``s. ``halo``: pixels of overlap (default ``influence_halo``)."""

    def __init__(self, die: AnalogArray, halo: int | None = None) -> None:
        if halo is not None and (isinstance(halo, bool) or not isinstance(halo, int) or halo < 0):
            raise ValueError(f"halo: expected a whole number of pixels >= 0, got {halo!r}")
        self.die = die
        self.halo = halo

    @property
    def params(self):
        """The die's figures (``AnalogParams``)."""
        return self.die.params

    @property
    def seed(self) -> int:
        """The die's seed."""
        return self.die.seed

    def prepare(self, card: Any, u: np.ndarray | None = None, x0: np.ndarray | None = None,
                image: np.ndarray | None = None) -> TiledOperation:
        """Cut the image into windows and prepare each on the die (``AnalogArray.prepare``)."""
        shape = np.shape(u if u is not None else x0 if x0 is not None else image)
        if len(shape) != 2:
            raise ValueError(f"u: expected an (M, N) image, got shape {shape}")
        p = self.params
        halo = influence_halo(card) if self.halo is None else self.halo
        rows = axis_windows(shape[0], p.rows, halo)
        cols = axis_windows(shape[1], p.cols, halo)
        wins, ops = [], []
        for rw in rows:
            for cw in cols:
                cut = (slice(rw[0], rw[1]), slice(cw[0], cw[1]))
                ops.append(self.die.prepare(card, None if u is None else np.asarray(u)[cut],
                                            None if x0 is None else np.asarray(x0)[cut],
                                            None if image is None else np.asarray(image)[cut]))
                wins.append((rw, cw))
        op = TiledOperation(wins, ops, np.zeros(shape), halo, (card, u, x0, image))
        op.stitch([o.x for o in ops], op.x)
        return op

    def settle(self, op: TiledOperation, t_tau: float, dt_tau: float | None = None) -> None:
        """Let every window's transient run for ``t_tau`` tau (``AnalogArray.settle``), then stitch."""
        for o in op.ops:
            self.die.settle(o, t_tau, dt_tau)
        op.stitch([o.x for o in op.ops], op.x)
        op.steps = op.ops[0].steps
        op.t_tau = op.ops[0].t_tau
        op.dt_tau = op.ops[0].dt_tau

    def read(self, op: TiledOperation) -> np.ndarray:
        """The stitched output image through the output ADC, (M, N) in [-1, 1]."""
        return op.stitch([self.die.read(o) for o in op.ops], np.zeros(op.x.shape))

    def timing(self, op: TiledOperation) -> AnalogTiming:
        """Seconds per stage, summed over the windows; the template is loaded once."""
        ts = [self.die.timing(o) for o in op.ops]
        return AnalogTiming(ts[0].template_load, *(sum(getattr(t, f) for t in ts)
                                                    for f in ("input_load", "state_init", "settle", "readout")))

    def transfers(self, op: TiledOperation) -> dict:
        """Pixels and bytes over the host bus, in (input image, image initial states) and out."""
        p = self.params
        pix = [o.x.size for o in op.ops]
        per_in = (1 if op.ops[0].uses_u or op.ops[0].init == "input" else 0) + (1 if op.ops[0].init == "image" else 0)
        nb_in = 8 if p.input_bits is None else math.ceil(p.input_bits / 8)
        nb_out = 8 if p.output_bits is None else math.ceil(p.output_bits / 8)
        return {"pixels_in": per_in * sum(pix), "pixels_out": sum(pix), "bytes_in": per_in * sum(pix) * nb_in,
                "bytes_out": sum(pix) * nb_out, "image_pixels": int(op.x.size)}

    def border_effect(self, op: TiledOperation) -> dict:
        """What tiling alone changes in ``op``'s output, measured (module docstring): noise-free
        tiled run against a noise-free run on an image-sized array with the same per-pixel
        mismatch, over ``op``'s settling time."""
        card, u, x0, image = op.inputs
        quiet = dataclasses.replace(self.params, noise_rms=0.0)
        tiled = TiledArray(AnalogArray(quiet, self.seed, (self.die.gain, self.die.offset)), op.halo)
        t_op = tiled.prepare(card, u, x0, image)
        tiled.settle(t_op, op.t_tau)
        y_t = tiled.read(t_op)
        M, N = op.x.shape
        gain = op.stitch([self.die.gain[:, :, :o.x.shape[0], :o.x.shape[1]] for o in op.ops], np.zeros((2, 9, M, N)))
        offset = op.stitch([self.die.offset[:o.x.shape[0], :o.x.shape[1]] for o in op.ops], np.zeros((M, N)))
        big = AnalogArray(dataclasses.replace(quiet, rows=M, cols=N), self.seed, (gain, offset))
        y_b = big.run(card, u, x0, op.t_tau, image).y
        diff = np.abs(y_t - y_b)
        bad = diff > 0
        dist = op.seam_distance()
        return {"border_diff_pixels": int(bad.sum()), "border_diff_max_abs": float(diff.max()),
                "border_diff_max_seam_distance": int(dist[bad].max()) if bad.any() else None,
                "border_reference": "noise-free tiled run vs noise-free image-sized array with the same "
                                    "per-pixel mismatch"}

    def report(self, op: TiledOperation) -> dict:
        """Windows, halo, transfers, time and the measured border effect, JSON-ready."""
        tm = self.timing(op)
        rows = sorted({w[0] for w in op.windows})
        cols = sorted({w[1] for w in op.windows})
        out = {"tiles": len(op.ops), "split": [len(rows), len(cols)], "halo": op.halo,
               "halo_min_achieved": op.overlap_min, "array": [self.params.rows, self.params.cols],
               "image": list(op.x.shape), "windows_rows": [list(r) for r in rows],
               "windows_cols": [list(c) for c in cols], **self.transfers(op),
               "latency_s": tm.latency_s, "timing_s": tm.stages}
        out.update(self.border_effect(op))
        return out

