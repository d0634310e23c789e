"""A spinning barrier for the threads of one parallel region: many chip steps in one region;
and the job words of a persistent team of threads that outlives the call.

numba's ``prange`` makes each loop a parallel region of its own; a kernel that opens one region
per chip step pays the region's start and end on every step, and on a virtual host the start can
wake a thread whose vCPU has gone idle (docs/performance.md, "One parallel region per call").
The persistent split kernel instead opens one region per call, ``for tid in prange(threads)``,
and its threads meet between steps here: they spin on a shared counter (``pause`` between reads)
and, after ``BARRIER_SPINS`` reads (about 1 ms), sleep on it (a Linux futex, as libgomp's own
barrier does), so a thread waiting on a descheduled peer does not hold a core another process
needs for long. A waiter whose peer last ran on the waiter's own CPU sleeps at once instead: with
a neighbour on the other CPU the scheduler can put two of the region's threads on one CPU, and a
waiter that spun 2000 reads (66 us) at each of the 80 barriers of a 40-step call made the 256 x
256 EDGE call 7.5-9 ms instead of 1.5 ms (docs/performance.md, "Two threads on one CPU"). Sleeping rather than
yielding matters there: the scheduler lets a woken thread preempt a CPU-bound neighbour at once,
while a thread that yields waits out the neighbour's time slice (measured: the 128 x 128 x 3 step
beside a CPU-bound process 2.7x its quiet time with yields, docs/performance.md).

A barrier among ``threads`` threads deadlocks if they do not all run at once (the scheduler
could give two iterations of the region to one thread). ``rendezvous`` therefore lets them in
only when all have arrived, and gives up after ``PATIENCE`` yields (about 0.1-1 s): the call then
runs no step and reports it, and the model reruns it on one thread.

``sync`` is an int64 array of ``SYNC_WORDS`` words, zeroed before the region: word 0 counts the
arrivals at the rendezvous (-1: abandoned), word 8 the arrivals at the current barrier, word 16
the barriers completed (its low 32 bits are the futex word), word 20 the threads asleep on it,
words 24-31 the CPU (plus 1) each of threads 0-7 last arrived at a barrier on (each group on a
cache line of its own).
"""
from __future__ import annotations

import functools
import platform
import time

import numpy as np

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["BARRIER_SPINS", "IDLE_S", "PATIENCE", "SPINS", "SYNC_WORDS", "TEAM_WORDS", "barrier", "job_done", "post_job", "reads_per_s",
           "rendezvous", "wait_done", "wait_job"]

SYNC_WORDS = 32
SPINS = 2000             # reads with ``pause`` before a rendezvous waiter yields (~10-70 us)
BARRIER_SPINS = 30_000   # ... before a barrier waiter whose peers run on other CPUs sleeps (~0.3-1 ms)
PATIENCE = 200_000       # yields before the rendezvous is abandoned
_ARRIVED, _COUNT, _GEN, _SLEEPERS, _CPUS = 0, 8, 16, 20, 24
CPU_SLOTS = SYNC_WORDS - _CPUS     # threads 0 .. 7 of a region record the CPU they last arrived on
# a persistent team's job words (``post_job``): the job counter (its low 32 bits are the futex
# word), the workers asleep on it, the job's three arguments and the CPU (plus 1) the master
# posted it from, the jobs the workers have finished
TEAM_WORDS = 24
IDLE_S = 1e-3            # a team worker waits this long for the next job, spinning, before it sleeps
_JOB, _JOB_SLEEPERS, _ARGS, _MASTER_CPU, _DONE = 0, 4, 8, 11, 16
# Linux x86-64: the futex system call, private wait and wake (the futex word: 32 bits, little endian)
_SYS_FUTEX, _FUTEX_WAIT, _FUTEX_WAKE = 202, 128, 129
_LINUX = platform.system() == "Linux"
_FUTEX = _LINUX and platform.machine().lower() in ("x86_64", "amd64")
# LLVM's spin-wait hint for this machine (none elsewhere: the loop then just re-reads)
_HINT = {"x86_64": "llvm.x86.sse2.pause", "amd64": "llvm.x86.sse2.pause"}.get(platform.machine().lower(), "")


def _element(context, builder, arrty, arr, idx):
    """LLVM pointer to ``arr[idx]`` (1-D int64 array)."""
    ary = context.make_array(arrty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, arrty, ary, [idx], wraparound=False)


@intrinsic
def _atomic_add(typingctx, arr, idx, val):
    """Atomically add ``val`` to ``arr[idx]``; the old value (sequentially consistent)."""
    def codegen(context, builder, sig, args):
        ptr = _element(context, builder, sig.args[0], args[0], args[1])
        return builder.atomic_rmw("add", ptr, args[2], "seq_cst")
    return types.int64(arr, idx, types.int64), codegen


@intrinsic
def _atomic_load(typingctx, arr, idx):
    """``arr[idx]`` read atomically (acquire): never hoisted out of a spin loop."""
    def codegen(context, builder, sig, args):
        ptr = _element(context, builder, sig.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "acquire", 8)
    return types.int64(arr, idx), codegen


@intrinsic
def _atomic_cas(typingctx, arr, idx, expected, new):
    """If ``arr[idx] == expected`` set it to ``new``; the old value either way (seq_cst)."""
    def codegen(context, builder, sig, args):
        ptr = _element(context, builder, sig.args[0], args[0], args[1])
        pair = builder.cmpxchg(ptr, args[2], args[3], "seq_cst", "seq_cst")
        return builder.extract_value(pair, 0)
    return types.int64(arr, idx, types.int64, types.int64), codegen


@intrinsic
def _relax(typingctx):
    """One ``pause`` (x86): a polite spin."""
    def codegen(context, builder, sig, args):
        if _HINT:
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), []), _HINT)
            builder.call(fn, [])
        return context.get_dummy_value()
    return types.none(), codegen


@intrinsic
def _yield(typingctx):
    """``sched_yield()``: give the core to another runnable thread."""
    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32), []), "sched_yield")
        builder.call(fn, [])
        return context.get_dummy_value()
    return types.none(), codegen


@intrinsic
def _getcpu(typingctx):
    """``sched_getcpu()``: the CPU the calling thread runs on now (glibc reads it from rseq); -1
    where it is unknown (an error, or a system without the call)."""
    def codegen(context, builder, sig, args):
        if not _LINUX:
            return ir.Constant(ir.IntType(64), -1)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32), []), "sched_getcpu")
        return builder.sext(builder.call(fn, []), ir.IntType(64))
    return types.int64(), codegen


@intrinsic
def _futex(typingctx, arr, idx, op, val):
    """``syscall(SYS_futex, &arr[idx], op, val, NULL)`` on the low 32 bits of ``arr[idx]``."""
    def codegen(context, builder, sig, args):
        ptr = _element(context, builder, sig.args[0], args[0], args[1])
        i64 = ir.IntType(64)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i64, [i64], var_arg=True), "syscall")
        return builder.call(fn, [ir.Constant(i64, _SYS_FUTEX), builder.ptrtoint(ptr, i64), args[2], args[3],
                                 ir.Constant(i64, 0)])
    return types.int64(arr, idx, types.int64, types.int64), codegen


@njit(cache=True)
def _wait(spins: int) -> None:
    """One read's pause: ``pause`` for the first ``SPINS`` reads, then a yield each."""
    if spins < SPINS:
        _relax()
    else:
        _yield()


@njit(cache=True)
def _sleep_while(words, idx, sleepers, value, spin_reads):
    """Wait while ``words[idx] == value``: ``spin_reads`` reads with ``pause``, then asleep on the
    futex of ``words[idx]`` (counted in ``words[sleepers]``, so that the writer knows to wake it;
    the kernel re-checks the word itself), or where there is no futex a yield per read."""
    spins = 0
    while _atomic_load(words, idx) == value:
        if spins < spin_reads:
            _relax()
        elif not _FUTEX:
            _yield()
        else:
            _atomic_add(words, sleepers, 1)
            if _atomic_load(words, idx) == value:
                _futex(words, idx, _FUTEX_WAIT, value & 0xFFFFFFFF)
            _atomic_add(words, sleepers, -1)
        spins += 1


@njit(cache=True)
def rendezvous(sync, threads):
    """True once all ``threads`` threads of the region have arrived; False (for every thread) if
    the rendezvous was abandoned because they did not all arrive within ``PATIENCE`` yields."""
    while True:                                          # arrive, unless abandoned
        c = _atomic_load(sync, _ARRIVED)
        if c < 0:
            return False
        if _atomic_cas(sync, _ARRIVED, c, c + 1) == c:
            break
    spins = 0
    while True:
        c = _atomic_load(sync, _ARRIVED)
        if c == threads:
            return True
        if c < 0:
            return False
        _wait(spins)
        spins += 1
        if spins > SPINS + PATIENCE and _atomic_cas(sync, _ARRIVED, c, -1) == c:
            return False                                 # abandoned: later arrivals see -1


@njit(cache=True)
def barrier(sync, threads, gen, me):
    """Wait until all ``threads`` threads have called this for barrier number ``gen`` (0, 1, ...);
    returns ``gen + 1``; ``me`` is the calling thread's index (0 .. threads - 1). Writes before the
    barrier are seen by every thread after it.

    A waiter spins ``BARRIER_SPINS`` reads before it sleeps, unless a peer last arrived on the
    waiter's own CPU (``sched_getcpu``, recorded per thread in ``sync``): the scheduler has put two
    of the region's threads on one CPU (it does so when a neighbour runs on the other), and a
    spin there only keeps the peer from running, so the waiter sleeps at once. Spinning on its
    own CPU, a waiter keeps it against a low-priority neighbour that a sleep would let in."""
    if threads == 1:
        return gen + 1
    cpu = _getcpu() + 1                                  # (0: not recorded yet, or unknown)
    me = np.int64(me)                                    # (a slot index whatever type the caller's index has)
    if me < CPU_SLOTS:
        sync[_CPUS + me] = cpu
    if _atomic_add(sync, _COUNT, 1) == threads - 1:      # the last to arrive opens it
        _atomic_add(sync, _COUNT, -threads)
        _atomic_add(sync, _GEN, 1)
        if _FUTEX and _atomic_load(sync, _SLEEPERS) > 0:
            _futex(sync, _GEN, _FUTEX_WAKE, threads)
        return gen + 1
    spin = BARRIER_SPINS
    for j in range(min(threads, CPU_SLOTS) if cpu > 0 else 0):
        if j != me and sync[_CPUS + j] == cpu:
            spin = 0
    _sleep_while(sync, _GEN, _SLEEPERS, gen, spin)            # until the last to arrive wakes us
    return gen + 1


@njit(cache=True)
def post_job(team, a0, a1, a2):
    """Give a persistent team's workers their next job, arguments (a0, a1, a2) (a0 < 0: stop),
    waking the workers that sleep on it. Call only once the last job is done (``wait_done``).
    Records the CPU the master runs on (``wait_job``)."""
    team[_ARGS] = a0
    team[_ARGS + 1] = a1
    team[_ARGS + 2] = a2
    team[_MASTER_CPU] = _getcpu() + 1
    _atomic_add(team, _JOB, 1)                           # (seq_cst: the arguments are seen first)
    if _FUTEX and _atomic_load(team, _JOB_SLEEPERS) > 0:
        _futex(team, _JOB, _FUTEX_WAKE, 1 << 30)


@njit(cache=True)
def wait_job(team, seen, idle_spins):
    """A team worker's wait for the job after job number ``seen``: ``idle_spins`` reads with
    ``pause``, then asleep on the futex until ``post_job``; returns the job's arguments.

    A worker on the CPU its master posted the last job from sleeps at once, as ``barrier``'s
    waiters do: its spin would only keep the master (the haptic loop's thread) from running."""
    cpu = _getcpu() + 1
    spins = 0 if cpu > 0 and _atomic_load(team, _MASTER_CPU) == cpu else idle_spins
    _sleep_while(team, _JOB, _JOB_SLEEPERS, seen, spins)
    return _atomic_load(team, _ARGS), _atomic_load(team, _ARGS + 1), _atomic_load(team, _ARGS + 2)


@njit(cache=True)
def job_done(team):
    """A team worker has finished its part of the current job."""
    _atomic_add(team, _DONE, 1)


@njit(cache=True, nogil=True)
def wait_done(team, workers):
    """Wait until each of ``workers`` workers has finished every job posted so far. Called from
    Python (stopping a team) it releases the GIL: a worker that has not yet entered the kernel
    needs it to get there."""
    spins = 0
    while _atomic_load(team, _DONE) != workers * _atomic_load(team, _JOB):
        _wait(spins)
        spins += 1


@njit(cache=True)
def _spin_reads(words, n):
    """``n`` spin reads of ``words[0]`` (an acquire load and a ``pause`` each), as ``wait_job``."""
    s = 0
    for _ in range(n):
        s += _atomic_load(words, 0)
        _relax()
    return s


@functools.cache
def reads_per_s() -> float:
    """Spin reads per second on this machine (``pause`` takes 3-40 ns by CPU): the fastest of five
    timings of 20 000 reads, so that a spin of ``IDLE_S`` seconds can be counted in reads."""
    words = np.zeros(1, np.int64)
    _spin_reads(words, 10)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        _spin_reads(words, 20_000)
        best = min(best, time.perf_counter() - t0)
    return 20_000 / max(best, 1e-9)
