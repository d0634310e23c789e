"""Shared timing helpers for the benchmarks: medians (and best times, for machine limits) over
repeats, workloads interleaved round by round for ratios, flat dotted result keys."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field


def _samples(fn: Callable[[], object], repeat: int, warmup: int, min_time: float) -> list[float]:
    """Wall times of ``fn()`` in seconds, ``repeat`` samples after ``warmup`` untimed runs; with
    ``min_time`` > 0 each sample loops ``fn`` until at least that many seconds passed and reports
    the per-call time, so very short calls are not dominated by timer resolution."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        n = 0
        t0 = time.perf_counter()
        while True:
            fn()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        samples.append(dt / n)
    return samples


def median_time(fn: Callable[[], object], repeat: int = 7, warmup: int = 1, min_time: float = 0.0) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` runs (``_samples``): what a timed
    workload takes."""
    return statistics.median(_samples(fn, repeat, warmup, min_time))


def best_time(fn: Callable[[], object], repeat: int = 15, warmup: int = 1, min_time: float = 0.0) -> float:
    """Shortest wall time of ``fn()`` in seconds over ``repeat`` runs (``_samples``): what a
    machine limit (a peak rate, a bandwidth) is measured with. On a shared host a median can land
    in a phase where a neighbour holds the cache or the core, and a ceiling measured there is too
    low, which would flatter every fraction of it."""
    return min(_samples(fn, repeat, warmup, min_time))


def interleaved(timers: dict[str, tuple[Callable[[], object], int, float, str]], rounds: int) -> dict[str, list[float]]:
    """Per-round times of several workloads run in turn, round after round: ``timers`` maps a name
    to (fn, samples per round, ``min_time``, "median" or "best"); returns each name's ``rounds``
    per-round values (the median or the best of its samples in that round, ``_samples``). A ratio
    of two names taken round by round compares them in the same phase of a shared host (one
    measured after the other can land in a phase twice as fast or slow); each fn runs once untimed
    first."""
    for fn, *_ in timers.values():
        fn()
    out: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(rounds):
        for name, (fn, repeat, min_time, stat) in timers.items():
            s = _samples(fn, repeat, 0, min_time)
            out[name].append(min(s) if stat == "best" else statistics.median(s))
    return out


@contextmanager
def cpu_hog() -> Iterator[None]:
    """A CPU-bound neighbour for the duration: a Python busy loop in its own process (one core's
    worth of load), started here, given 0.3 s to be scheduled, and killed after."""
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        yield
    finally:
        hog.kill()
        hog.wait()


@dataclass
class Results:
    """Figures of one benchmark: flat dotted keys to numbers, plus human-readable lines."""

    name: str
    figures: dict[str, float] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)

    def add(self, key: str, value: float, unit: str = "", note: str = "") -> None:
        """Record ``name.key = value`` and a printed line."""
        full = f"{self.name}.{key}"
        self.figures[full] = float(value)
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        self.lines.append(f"  {full:<48} {shown:>12} {unit:<6} {note}".rstrip())

    def say(self, text: str) -> None:
        """Add a free-text line to the printed report."""
        self.lines.append(f"  {text}")
