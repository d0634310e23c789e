"""A persistent team of threads for the split haptic tick: workers that wait between calls.

A split kernel that opens a parallel region per call pays the region's start on every call, and
on a virtual host that start usually wakes a thread whose vCPU went idle after the last call
(docs/performance.md, "A team that stays between ticks"): at 100 x 100 a zero-step call cost
86 us split against 33 us on one thread. A haptic loop calls the model once per millisecond, so
its workers should still be waiting, awake, when the next tick comes.

``Team`` starts ``size - 1`` Python threads, each of which calls the compiled kernel once, as a
worker (role 1 .. size - 1; the kernel is compiled with ``nogil``). A worker's call does not
return between jobs: it waits for the next one on the team's job words (``spin_barrier.wait_job``:
spinning for ``IDLE_S`` = 1 ms, counted in reads with ``pause`` at the rate measured once per
process, then asleep on a futex), runs its share of the blocks beside the master, and waits
again. The master is the thread that calls the model: it passes ``master`` as the kernel's team
argument, and the kernel posts the steps to the workers (``post_job``) once the last job is done
(``wait_done``). A worker that spun a whole tick's gap competes with a CPU-bound neighbour for its
core; on a busy machine the model's kernel choice moves the tick to one thread and the worker
sleeps. A worker the scheduler put on its master's CPU sleeps at once (``wait_job``): its spin
would only keep the master from running.

The workers stop when the team is collected (its model gone) or at exit: a job of -1 steps. A
forked child has none of its parent's threads, so a team belongs to the process that made it
(``alive``).
"""
from __future__ import annotations

import os
import threading
import weakref
from collections.abc import Callable

import numpy as np

from cnn_array.models.spin_barrier import IDLE_S, TEAM_WORDS, post_job, reads_per_s, wait_done

__all__ = ["Team"]


class Team:
    """Workers 1 .. size - 1 of ``kernel``, started now; ``args`` are the kernel's arguments after
    ``steps`` and before the team tuple (the buffers the workers share with the master). A worker
    spins ``idle_s`` seconds for the next job before it sleeps."""

    def __init__(self, kernel: Callable, args: tuple, size: int, idle_s: float = IDLE_S) -> None:
        if size < 2:
            raise ValueError(f"Team: needs at least 2 threads (a master and a worker), got size={size}")
        idle_spins = int(idle_s * reads_per_s())
        self.size = int(size)
        self.words = np.zeros(TEAM_WORDS, np.int64)
        self.pid = os.getpid()
        self.master = (0, self.size, self.words, idle_spins)
        threads = [threading.Thread(target=kernel, args=(0, *args, (r, self.size, self.words, idle_spins)),
                                    daemon=True, name=f"cnnchip-stencil-worker-{r}") for r in range(1, self.size)]
        for t in threads:
            t.start()
        self._stop = weakref.finalize(self, _stop, self.words, threads, self.size - 1, self.pid)

    @property
    def alive(self) -> bool:
        """Whether the workers run (not stopped, and this is the process that started them)."""
        return self._stop.alive and os.getpid() == self.pid

    def stop(self) -> None:
        """Stop the workers (they finish the job in hand) and join them."""
        self._stop()


def _stop(words: np.ndarray, threads: list[threading.Thread], workers: int, pid: int) -> None:
    if os.getpid() != pid:          # a forked child: the threads are its parent's
        return
    wait_done(words, workers)
    post_job(words, -1, 0, 0)
    for t in threads:
        t.join(timeout=5.0)
