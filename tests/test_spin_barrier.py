"""The split kernel's spinning barrier (``cnn_array.models.spin_barrier``) and its fallback.

A ring update whose every step reads a neighbour's word from the step before is wrong at once if
one thread runs ahead of the barrier; a region with more iterations than threads must abandon its
rendezvous (not deadlock), and a stencil model whose split kernel is given fewer threads than it
was built for must still return the one-thread kernel's words, with a warning.
"""
from __future__ import annotations

import os
import sys
import threading
import time

import numba
import numpy as np
import pytest
from numba import njit, prange

from cnn_array.models.spin_barrier import (_JOB_SLEEPERS, _MASTER_CPU, CPU_SLOTS, SYNC_WORDS, TEAM_WORDS, barrier,
                                          job_done, post_job, reads_per_s, rendezvous, wait_done, wait_job)
from cnn_array.models.stencil import StencilModel
from tests.randprog import random_state
from tests.test_stencil import _large


@njit(parallel=True, cache=True)
def _ring(sync, a, steps, threads, lag=0):
    """a[next] = a + roll(a, -1), ``steps`` times, rows split over ``threads`` threads; thread 0
    first spends ``lag`` dependent multiply-adds each step (the others then wait past their spins
    and sleep on the futex)."""
    n = a.shape[1]
    junk = np.zeros(threads)
    entered = np.zeros(threads, np.int64)
    for tid in prange(threads):
        go = rendezvous(sync, threads)
        entered[tid] = go
        gen = 0
        for k in range(steps if go else 0):
            cur = k & 1
            if tid == 0:
                z = 1.0
                for _ in range(lag):
                    z = z * 0.999999 + 1e-9
                junk[tid] += z
            for i in range(tid * n // threads, (tid + 1) * n // threads):
                a[1 - cur, i] = a[cur, i] + a[cur, (i + 1) % n]
            gen = barrier(sync, threads, gen, tid)
    return entered.sum()


def _ring_numpy(a: np.ndarray, steps: int) -> np.ndarray:
    for k in range(steps):
        cur = k & 1
        a[1 - cur] = a[cur] + np.roll(a[cur], -1)
    return a[steps & 1]


@pytest.mark.parametrize("n", [2, 61, 1000])
def test_ring_steps_in_lockstep_equal_numpy(n):
    threads = numba.get_num_threads()
    a = np.zeros((2, n), np.int64)
    a[0] = np.random.default_rng(n).integers(-5, 5, n)
    want = _ring_numpy(a.copy(), 500)
    for _ in range(3):                                   # the counters are reused after zeroing
        b = a.copy()
        assert _ring(np.zeros(SYNC_WORDS, np.int64), b, 500, threads) == threads
        assert np.array_equal(b[500 & 1], want)


def test_waiters_that_sleep_on_the_futex_are_woken_every_step():
    # thread 0 lags ~0.3 ms a step: the other threads spin out and sleep each step
    threads = numba.get_num_threads()
    a = np.zeros((2, 64), np.int64)
    a[0] = np.arange(64) % 5
    want = _ring_numpy(a.copy(), 200)
    t0 = time.perf_counter()
    assert _ring(np.zeros(SYNC_WORDS, np.int64), a, 200, threads, 300_000) == threads
    assert np.array_equal(a[200 & 1], want) and time.perf_counter() - t0 < 60


@pytest.mark.skipif(not sys.platform.startswith("linux") or numba.get_num_threads() < 2 or len(os.sched_getaffinity(0)) < 2,
                    reason="needs Linux and two numba threads on two CPUs")
def test_threads_put_on_one_cpu_see_it_and_still_step_in_lockstep():
    """Every thread of the process pinned to one CPU (what the scheduler does to the region's
    threads when a neighbour holds the other CPU): the barrier records that CPU for each thread,
    so a waiter sleeps at once instead of spinning out its peer's time, and the words stay right."""
    threads = min(numba.get_num_threads(), CPU_SLOTS)
    a = np.zeros((2, 61), np.int64)
    a[0] = np.random.default_rng(5).integers(-5, 5, 61)
    want = _ring_numpy(a.copy(), 300)
    _ring(np.zeros(SYNC_WORDS, np.int64), a.copy(), 10, threads)          # (the region's threads exist)
    tasks = [int(t) for t in os.listdir("/proc/self/task")]
    old = {t: os.sched_getaffinity(t) for t in tasks}
    cpu = min(old[tasks[0]])
    try:
        for t in tasks:
            os.sched_setaffinity(t, {cpu})
        sync = np.zeros(SYNC_WORDS, np.int64)
        assert _ring(sync, a, 300, threads) == threads
    finally:
        for t, mask in old.items():
            try:
                os.sched_setaffinity(t, mask)
            except OSError:                      # (a thread that has exited)
                pass
    assert np.array_equal(a[300 & 1], want)
    assert (sync[SYNC_WORDS - CPU_SLOTS:SYNC_WORDS - CPU_SLOTS + threads] == cpu + 1).all()


def test_more_iterations_than_threads_abandon_instead_of_deadlocking():
    threads = numba.get_num_threads()
    sync = np.zeros(SYNC_WORDS, np.int64)
    a = np.ones((2, 8), np.int64)
    t0 = time.perf_counter()
    assert _ring(sync, a, 10, threads + 1) == 0          # no iteration ran a step
    assert time.perf_counter() - t0 < 30 and sync[0] == -1
    assert np.array_equal(a, np.ones((2, 8), np.int64))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one numba thread: no split kernel")
def test_split_kernel_with_fewer_threads_than_built_falls_back_with_the_same_words():
    prog = _large()
    split, one = StencilModel(prog, parallel=True), StencilModel(prog, parallel=False)
    x0, w0 = random_state(np.random.default_rng(7), prog)
    a, b = split.initial(x0, w0), one.initial(x0, w0)
    split.advance(a, 2)
    one.advance(b, 2)
    old = numba.get_num_threads()
    numba.set_num_threads(1)                             # the region now has one thread for two
    try:
        with pytest.warns(RuntimeWarning, match="did not all start.*same words"):
            split.advance(a, 5)
        split.advance(a, 5)                              # said once
    finally:
        numba.set_num_threads(old)
    one.advance(b, 10)
    split.advance(a, 3)                                  # and the split kernel runs again
    one.advance(b, 3)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)
    assert np.array_equal(a.events_per_cell, b.events_per_cell) and a.steps == b.steps


@njit(nogil=True, cache=True)
def _job_loop(team, idle_spins):
    """A team worker's loop: every job until one of -1 steps; returns the jobs it ran."""
    seen = 0
    while True:
        steps = wait_job(team, seen, idle_spins)[0]
        seen += 1
        if steps < 0:
            return seen - 1
        job_done(team)


def test_a_worker_on_its_master_s_cpu_sleeps_at_once():
    """Master and worker pinned to one CPU: after the job the worker would spin ``idle_spins``
    reads (here about ten seconds' worth) before it sleeps; it sees the master's CPU in the job
    words and sleeps at once instead, so the master gets the CPU back."""
    team = np.zeros(TEAM_WORDS, np.int64)
    me = threading.get_native_id()
    old = os.sched_getaffinity(me)
    cpu = min(old)
    spins = int(10 * reads_per_s())
    try:
        os.sched_setaffinity(me, {cpu})
        worker = threading.Thread(target=_job_loop, args=(team, spins), daemon=True)
        worker.start()                                   # (on the master's CPU: it inherits the mask)
        post_job(team, 0, 0, 0)
        wait_done(team, 1)
        deadline = time.monotonic() + 5.0
        while team[_JOB_SLEEPERS] == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        asleep = team[_JOB_SLEEPERS] == 1
        post_job(team, -1, 0, 0)
        worker.join(timeout=15.0)
    finally:
        os.sched_setaffinity(me, old)
    assert team[_MASTER_CPU] == cpu + 1
    assert asleep, "the worker on its master's CPU was still spinning after 5 s"
