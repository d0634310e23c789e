"""The held split tick's persistent team of threads (``cnn_array.models.team``).

A team's worker stays in the kernel between ticks, waiting on the team's job words; every tick
must still give the one-thread kernel's words, events, clipped inputs and SI state, with the
force changing tick to tick and the steps per tick too (0 included), on a dithered program (its
offsets depend on the step number the master passes), after a refused tick, and across a fork.
An idle worker must stop using the CPU, and a collected model's workers must end.
"""
from __future__ import annotations

import dataclasses
import gc
import multiprocessing
import os
import sys
import threading
import time

import numba
import numpy as np
import pytest

from cnn_array.models.stencil import StencilModel
from tests.randprog import random_deformation, random_state
from tests.test_stencil import _large

pytestmark = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one numba thread: no split kernel")


def _ticks(prog, seed: int, n: int):
    """``n`` ticks: (steps, force (cells, 3) N) with a few loaded rows that move and change."""
    rng = np.random.default_rng(seed)
    lim = 1.5 * prog.f_scale
    out = []
    for _ in range(n):
        f = np.zeros((prog.n_cells, 3))
        rows = rng.choice(np.flatnonzero(~prog.fixed), size=int(rng.integers(1, 4)), replace=False)
        f[rows] = rng.uniform(-lim, lim, (rows.size, 3))          # some beyond the input range: clipped
        out.append((int(rng.choice([0, 1, 3, 7])), f))
    return out


def _run(m: StencilModel, state, ticks, limit: float) -> list:
    """The outputs of every tick (events, rows, clipped, total, u, v) and the final words."""
    n = m.prog.n_cells
    got = []
    for steps, f in ticks:
        u, v = np.zeros((n, 3)), np.zeros((n, 3))
        ev, rows, clipped, total = m.advance_held(state, steps, f, limit, u, v)
        got.append((ev.copy(), rows, clipped, total, u, v))
    return got + [(state.x.copy(), state.w.copy(), state.events_per_cell.copy(), state.steps)]


def _same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for k, (p, q) in enumerate(zip(a, b)):
        for x, y in zip(p, q):
            assert np.array_equal(x, y), f"tick {k} differs"


def _pair(prog, seed: int = 3):
    one, team = StencilModel(prog, parallel=False), StencilModel(prog, parallel=True)
    x0, w0 = random_state(np.random.default_rng(seed), prog)
    return one, one.initial(x0, w0), team, team.initial(x0, w0)


def test_held_ticks_on_the_team_give_the_one_thread_words():
    prog = _large()
    one, a, team, b = _pair(prog)
    ticks = _ticks(prog, 5, 40)
    limit = float(prog.f_scale)
    want, got = _run(one, a, ticks, limit), _run(team, b, ticks, limit)
    assert team._team is not None and team._team.alive and team._team.size >= 2
    _same(want, got)
    assert sum(t[2] for t in got[:-1]) > 0 and not np.array_equal(a.x, random_state(np.random.default_rng(3), prog)[0])


def test_held_ticks_with_pair_dots_on_the_team_give_the_float_bundles_words():
    """A 64 x 64 ellipsoid net (its bundles couple all three layers) whose split ticks run the
    bundles as int16 pair dot products on the team: the one-thread float64 bundles' words."""
    prog = random_deformation(np.random.default_rng(5201), 64, 64, ellipsoid_net=True)
    one, team = StencilModel(prog, parallel=False, pair_dots=False), StencilModel(prog, parallel=True)
    if not team.pair_dots:
        pytest.skip("no pair dot products here (the CPU lacks AVX512-VNNI, or the program's bound)")
    x0, w0 = random_state(np.random.default_rng(6), prog)
    ticks = _ticks(prog, 7, 30)
    limit = float(prog.f_scale)
    b = team.initial(x0, w0)
    _same(_run(one, one.initial(x0, w0), ticks, limit), _run(team, b, ticks, limit))
    assert team._team is not None and team._team.alive and not np.array_equal(b.x, x0)


def test_a_dithered_program_on_the_team_gives_the_one_thread_words():
    # the dither offsets are a function of the step number: the master passes its first step
    prog = _large()
    prog = dataclasses.replace(prog, formats=dataclasses.replace(prog.formats, noise_shaping="dither"))
    one, a, team, b = _pair(prog, 8)
    ticks = _ticks(prog, 9, 12)
    _same(_run(one, a, ticks, float(prog.f_scale)), _run(team, b, ticks, float(prog.f_scale)))


def test_a_refused_tick_leaves_the_team_working():
    prog = _large()
    one, a, team, b = _pair(prog, 4)
    n = prog.n_cells
    ticks = _ticks(prog, 2, 6)
    _same(_run(one, a, ticks, 1.0), _run(team, b, ticks, 1.0))
    bad = np.zeros((n, 3))
    bad[17, 1] = np.nan
    for m, s in ((one, a), (team, b)):
        _, rows, _, _ = m.advance_held(s, 5, bad, 1.0, np.zeros((n, 3)), np.zeros((n, 3)))
        assert rows == -1 - 17
    _same(_run(one, a, ticks, 1.0), _run(team, b, ticks, 1.0))


def _cpu_s(native_id: int) -> float:
    """CPU seconds (user + system) of one thread of this process."""
    with open(f"/proc/self/task/{native_id}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _workers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("cnnchip-stencil-worker")]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_an_idle_worker_sleeps_and_a_collected_model_s_workers_end():
    prog = _large()
    before = len(_workers())
    _, _, team, b = _pair(prog)
    _run(team, b, _ticks(prog, 1, 3), 1.0)
    mine = [t for t in _workers() if t.native_id is not None][before:]
    assert len(mine) == team._team.size - 1
    time.sleep(0.5)                            # past the idle spin (a few ms): asleep on the futex
    t0 = [_cpu_s(t.native_id) for t in mine]
    time.sleep(1.0)
    used = [_cpu_s(t.native_id) - c for t, c in zip(mine, t0)]
    assert max(used) <= 0.05, f"idle workers used {used} s of CPU in 1 s"
    del team, b
    gc.collect()
    deadline = time.monotonic() + 10
    while any(t.is_alive() for t in mine) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(t.is_alive() for t in mine)


def _child(conn, team: StencilModel, one: StencilModel, b, a, ticks) -> None:
    try:
        dead = not team._team.alive                # the parent's workers are not in this process
        got, want = _run(team, b, ticks, 1.0), _run(one, a, ticks, 1.0)
        _same(want, got)
        conn.send(("ok", dead, team._team.alive))
    except Exception as exc:                       # reported to the parent
        conn.send(("error", repr(exc), False))


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork")
def test_a_forked_child_makes_its_own_team():
    prog = _large()
    one, a, team, b = _pair(prog, 6)
    ticks = _ticks(prog, 7, 4)
    _same(_run(one, a, ticks, 1.0), _run(team, b, ticks, 1.0))
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe()
    p = ctx.Process(target=_child, args=(child, team, one, b, a, ticks))
    p.start()
    assert parent.poll(120), "the forked child's ticks did not finish"
    status, dead, alive = parent.recv()
    p.join(30)
    assert status == "ok", dead
    assert dead and alive                      # the inherited team was dead; the child made its own
    _same(_run(one, a, ticks, 1.0), _run(team, b, ticks, 1.0))      # and the parent's still works


def test_threads_auto_alternating_the_team_and_one_thread_keeps_the_words():
    # forced to probe on every other call, a held run switches between the team and one thread;
    # the team's workers wait (awake or asleep) through the one-thread calls
    from cnn_array.models.kernel_choice import KernelChoice
    prog = _large()
    one, a, _, _ = _pair(prog, 12)
    auto = StencilModel(prog)
    auto.choice = KernelChoice(every=1, first=1, margin=1.0)
    ran, book = [], auto.choice.record
    auto.choice.record = lambda k, sec, n: (ran.append(k), book(k, sec, n))
    b = auto.initial(*random_state(np.random.default_rng(12), prog))
    ticks = [(max(s, 1), f) for s, f in _ticks(prog, 13, 16)]
    _same(_run(one, a, ticks, 1.0), _run(auto, b, ticks, 1.0))
    assert ran.count(0) >= 3 and ran.count(1) >= 3 and auto._team is not None, ran


def test_a_team_stopped_right_after_a_zero_step_first_tick_does_not_hang():
    # a zero-step tick meets no barrier, so the master returns before its worker may have entered
    # the kernel (which takes the GIL); stopping the team then waits for that worker
    prog = _large()
    for _ in range(5):
        _, _, team, b = _pair(prog)
        n = prog.n_cells
        team.advance_held(b, 0, np.zeros((n, 3)), 1.0, np.zeros((n, 3)), np.zeros((n, 3)))
        t0 = time.monotonic()
        team._team.stop()
        assert time.monotonic() - t0 < 10 and not team._team.alive
