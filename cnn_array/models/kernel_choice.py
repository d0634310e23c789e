"""Run-time choice between a model's one-thread and split kernels: measure both, run the faster.

Both kernels compute the same words; which one is faster depends on the host at the moment, not on
the program. On a virtual 2-vCPU host the split kernel, while it opened a parallel region per step,
ran the 100 x 100 haptic tick (18 steps) in 0.6 ms in some phases and 1.3-3.9 ms in others, against
1.0-1.7 ms on one thread (docs/performance.md, "Choosing the kernel at run time"): an idle vCPU
that must be woken can cost more than the step. With one region per call it still runs at about
half speed when another process shares a core with it. A model whose threads are ``auto`` therefore
times its calls (seconds per step) and keeps running whichever kernel is faster now.

The policy (``KernelChoice``):

- **warm-up**: a call whose kernel differs from the previous call's is not timed. The first call
  of a kernel may load or compile it, and the split kernel's first call after a stretch on one
  thread wakes a worker whose vCPU has gone idle: measured on that host, such calls ran 1.2-1.5x
  the split kernel's running time, and timing them made the choice keep one thread in phases
  where the split kernel was faster.
- **start**: the split kernel runs first (the faster on a quiet machine, and the only one before
  this choice existed), so a short run (an image template of a few calls) never pays for the
  choice; there is no exploring phase.
- **probe**: after ``every`` calls (``first`` = 16 before the first probe, so that the other
  kernel's time is known early) or ``probe_s`` seconds on the running kernel, whichever comes
  first, the other kernel runs: a warm-up call and a timed one. If the timed call took less than
  ``margin`` x the running kernel's median (of its last ``window`` = 9 calls), the next call probes
  again, and a second win switches (the new kernel's median then restarts from those two calls: its
  older times are from another phase). A probe costs two calls on the slower kernel in ``every``
  (0.2 % of the calls at the default 1024: well below a p99, which at 256 it was not: the 100 x 100
  tick's p99 then landed on the probes' one-thread ticks), and a phase change in which the other
  kernel becomes faster is followed within about ``every`` calls; calls of many steps (a 100-step
  array run: about 10 ms) are probed every ``probe_s`` (2 s) instead.
- **collapse**: when the running kernel's median grows past ``1 / margin`` x the other's, the
  next call probes at once. A collapse (another process taking a core from the split kernel,
  which then runs about half as fast) then costs about eight calls (five move the median), not a
  probe period. The test is on the median of nine, not on one call: the split kernel's tail is
  heavy, and a rule that probed after any slow call fired every few ticks at 100 x 100 and ran
  10-25 % behind the faster kernel. A probe that loses books its time into the other kernel's
  median, so a stale median stops triggering.

Calls of zero steps are not timed. The choice changes timing only, never a word.
"""
from __future__ import annotations

import statistics
from collections import deque

__all__ = ["KernelChoice", "ONE", "SPLIT"]

ONE, SPLIT = 0, 1                    # kernel indices: the one-thread and the split kernel
NAMES = ("one", "split")


class KernelChoice:
    """Which of two kernels giving the same results runs the next call, from their measured times.

    ``pick()`` names the kernel for the next call (``ONE`` or ``SPLIT``); ``record(k, seconds,
    steps)`` books that call's wall time. ``every``: calls between two probes of the other kernel;
    ``probe_s``: seconds (wall, booked calls) on the running kernel after which the next call probes
    even if ``every`` calls have not run; ``window``: calls per kernel in its running median;
    ``margin``: a probe must take less than this fraction of the running kernel's median to count
    as a win; ``first``: calls before the first probe.
    """

    def __init__(self, every: int = 1024, window: int = 9, margin: float = 0.9, probe_s: float = 2.0,
                 first: int = 16) -> None:
        if every < 1 or window < 1 or first < 1 or not 0.0 < margin <= 1.0 or not probe_s > 0.0:
            raise ValueError(f"KernelChoice: need every, window, first >= 1, 0 < margin <= 1 and probe_s > 0, got "
                             f"every={every}, window={window}, first={first}, margin={margin}, probe_s={probe_s}")
        self.every, self.margin, self.probe_s, self.first = int(every), float(margin), float(probe_s), int(first)
        self._t: tuple[deque, deque] = (deque(maxlen=window), deque(maxlen=window))
        self._last = -1                  # the kernel of the last booked call
        self._cur = SPLIT
        self._since = 0                  # calls on the running kernel since the last probe
        self._since_s = 0.0              # their seconds
        self._confirm = False            # the last probe won: probe again
        self.switches = 0                # changes of the running kernel
        self.probes = 0                  # timed probe calls

    @property
    def current(self) -> int:
        """The kernel that runs between probes (``SPLIT`` at first)."""
        return self._cur

    def pick(self) -> int:
        """The kernel for the next call."""
        if self._confirm or self._since >= (self.every if self.probes else self.first) or \
                self._since_s >= self.probe_s:
            return 1 - self._cur
        return self._cur

    def record(self, k: int, seconds: float, steps: int) -> None:
        """Book a call of ``steps`` steps that ran kernel ``k`` in ``seconds`` s (wall)."""
        if steps <= 0:
            return
        if k != self._last:              # warm-up: a change of kernel is not timed
            self._last = k
            return
        per = seconds / steps
        self._t[k].append(per)
        if k == self._cur:
            self._since += 1
            self._since_s += seconds
            if self.median_s(k) * self.margin > self.median_s(1 - k):
                self._since = self.every                 # collapse: probe the other kernel now
            return
        self.probes += 1
        self._since, self._since_s = 0, 0.0
        won = per < self.margin * self.median_s(self._cur)
        if won and self._confirm:
            self._cur, self._confirm = k, False
            self.switches += 1
            fresh = list(self._t[k])[-2:]                # its times from before the phase change go
            self._t[k].clear()
            self._t[k].extend(fresh)
        else:
            self._confirm = won

    def median_s(self, k: int) -> float:
        """Median seconds per step of kernel ``k`` over its last ``window`` timed calls (inf: none)."""
        return statistics.median(self._t[k]) if self._t[k] else float("inf")

    def summary(self) -> dict[str, float | int | str]:
        """The running kernel, each kernel's median s per step, and how often it probed and switched."""
        return {"kernel": NAMES[self._cur], "one_s_per_step": self.median_s(ONE),
                "split_s_per_step": self.median_s(SPLIT), "probes": self.probes, "switches": self.switches}
