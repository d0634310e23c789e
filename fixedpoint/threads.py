"""The parallel kernels' threads spin briefly, then sleep, so a busy machine does not collapse them.

numba's OpenMP threading layer (libgomp) lets a thread that waits at the end of a parallel region
spin on its core (300 000 spins, a few milliseconds, by default). When another process holds one of
the cores, the spinning thread and the one doing the work share a time slice and a step can take
many times its quiet time. A thread that sleeps at once (``OMP_WAIT_POLICY=PASSIVE``) does not
collapse, but every parallel region then starts with a wake-up (about 12 us here), and a call of
many steps (a haptic tick of a large net: one region per step) pays it on every step.

The default is therefore a short spin, ``GOMP_SPINCOUNT=300`` (libgomp's own estimate is about
100 000 spins per millisecond, so a few microseconds): long enough to bridge the serial gap between
two steps of one call (halo fill, event sum), short enough that a thread left waiting between calls
sleeps almost at once. (Since the stencil's split kernel runs a whole call in one region, its
threads meeting between steps at ``cnn_array.models.spin_barrier``, this spin matters between
calls and for the other parallel kernels; a held haptic tick split over the cores does not use
libgomp at all: it runs on a team of threads that spins 1 ms between ticks,
``cnn_array.models.team``.) Measured on this project's 2-vCPU host, three interleaved runs each
(docs/performance.md, "Running on a busy machine"): the 80 x 80 haptic tick split over both
threads p50 1308 / 1330 / 845 -> 836 / 654 / 670 us; the 128 x 128 x 3 array step beside a
CPU-bound process 1.51-1.56x -> 1.56-2.07x its quiet time (target 2.5; 1000 spins gave 2.8-2.9x).

``install`` sets it only when the user set neither ``OMP_WAIT_POLICY`` nor ``GOMP_SPINCOUNT``
(``OMP_WAIT_POLICY=passive`` sleeps at once, ``active`` spins on a dedicated machine). libgomp
reads it when it loads, at the first parallel kernel, so it must run before that: ``fixedpoint``
calls it on import.
"""
from __future__ import annotations

import os

__all__ = ["SPINCOUNT", "install"]

SPINCOUNT = 300          # libgomp spins before a waiting thread sleeps (see the module doc)


def install() -> None:
    """Default ``GOMP_SPINCOUNT`` to ``SPINCOUNT`` unless the user chose a wait policy."""
    if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
        os.environ["GOMP_SPINCOUNT"] = str(SPINCOUNT)
