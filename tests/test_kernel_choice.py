"""The run-time kernel choice (``cnn_array.models.kernel_choice``), driven by synthetic timings.

A fake host gives each kernel a time per step that changes in phases, as the 2-vCPU host's split
kernel did (docs/performance.md); the choice must follow the faster kernel within a bounded number
of calls and spend no more than its stated share of calls on probes.
"""
from __future__ import annotations

import pytest

from cnn_array.models.kernel_choice import ONE, SPLIT, KernelChoice


def _drive(c: KernelChoice, times: list[tuple[float, float]], steps: int = 10) -> list[int]:
    """Run one call per entry of ``times`` ((one, split) s per step); returns the kernels run."""
    ran = []
    for t in times:
        k = c.pick()
        c.record(k, t[k] * steps, steps)
        ran.append(k)
    return ran


@pytest.mark.parametrize("one_faster", [False, True])
def test_starts_on_split_and_probes_one_thread_after_a_period(one_faster):
    c = KernelChoice(every=256, first=16)
    t = (0.5e-4, 1.0e-4) if one_faster else (1.0e-4, 0.6e-4)
    ran = _drive(c, [t] * 40)
    # a short run is all split; after a warm-up and 16 timed calls one thread is probed (a warm-up
    # and a timed call), and switched to on a confirming win
    assert ran[:17] == [SPLIT] * 17 and ran[17:19] == [ONE, ONE]
    assert c.current == (ONE if one_faster else SPLIT) and c.switches == int(one_faster)
    assert ran[19] == (ONE if one_faster else SPLIT)


def _book(c: KernelChoice, want: int, per_step: float) -> None:
    """One call of 10 steps: ``c`` must pick ``want``; it ran at ``per_step`` s per step."""
    k = c.pick()
    assert k == want, (k, want)
    c.record(k, per_step * 10, 10)


@pytest.mark.parametrize("confirm_wins", [False, True])
def test_one_probe_win_does_not_switch_two_do(confirm_wins):
    c = KernelChoice(every=2, first=2)
    for _ in range(3):                                   # a warm-up and two timed calls (every = 2)
        _book(c, SPLIT, 0.5e-4)
    _book(c, ONE, 9.9)                                   # the probe's warm-up: not timed
    _book(c, ONE, 0.1e-4)                                # wins: 1e-5 < 0.9 x 5e-5
    _book(c, ONE, 0.1e-4 if confirm_wins else 2.0e-4)    # the confirming probe
    assert c.switches == int(confirm_wins) and c.current == (ONE if confirm_wins else SPLIT)
    assert c.median_s(ONE) < 1.0                         # the warm-up was not booked


@pytest.mark.parametrize("every", [16, 256])
def test_follows_host_phases_within_two_probe_periods(every):
    # split 0.6 then 1.6 then 0.6 x the one-thread time, in phases of 20 probe periods
    one = 1.0e-4
    phases = [0.6, 1.6, 0.6, 1.6]
    n = 20 * every
    c = KernelChoice(every=every)
    ran = []
    for f in phases:
        ran.append(_drive(c, [(one, f * one)] * n))
    for f, r in zip(phases, ran):
        want = SPLIT if f < 1 else ONE
        # after at most two probe periods (and the confirming call) the faster kernel runs ...
        late = r[2 * every + 2:]
        wrong = sum(k != want for k in late)
        # ... except a probe (a warm-up and a timed call) per period: at most 2 / every of the calls
        assert wrong <= 2 * (len(late) // every + 1), (f, wrong)
    assert c.switches == 3


def test_probe_share_is_one_call_in_every_and_zero_step_calls_are_not_timed():
    c = KernelChoice(every=100)
    _drive(c, [(1.0e-4, 0.5e-4)] * 10_000)
    assert c.current == SPLIT and c.switches == 0
    # a period: a warm-up and 100 timed calls on the split kernel, a warm-up and a timed probe
    assert abs(c.probes - 10_000 / 103) <= 2
    before = (len(c._t[ONE]), len(c._t[SPLIT]), c.probes, c._last, c._since)
    for _ in range(5):
        c.record(c.pick(), 1.0, 0)
    assert (len(c._t[ONE]), len(c._t[SPLIT]), c.probes, c._last, c._since) == before
    s = c.summary()
    assert s["kernel"] == "split" and s["split_s_per_step"] == pytest.approx(0.5e-4)


def test_long_calls_are_probed_every_probe_s_seconds():
    # 60 ms calls on the running kernel: the 0.5 s probe period comes after 9 timed ones, long
    # before the 256 calls of ``every``; a phase change is then followed within a few seconds
    c = KernelChoice(every=256, probe_s=0.5)
    ran = _drive(c, [(1.2e-2, 0.6e-2)] * 1100)
    # a period: a warm-up and 9 timed calls on the split kernel, a warm-up and a timed probe
    assert c.current == SPLIT and abs(c.probes - 1092 / 12) <= 2, c.probes
    ran = _drive(c, [(0.6e-2, 1.2e-2)] * 30)
    assert c.current == ONE and ran[-10:].count(ONE) >= 8            # (a probe: two calls a period)


def test_a_collapse_of_the_running_kernel_switches_within_a_few_calls():
    # the split kernel at 0.6 x one thread, then 2 x (another process took a core)
    c = KernelChoice(every=256)
    _drive(c, [(1.0e-4, 0.6e-4)] * 300)
    assert c.current == SPLIT
    ran = _drive(c, [(1.0e-4, 2.0e-4)] * 12)
    # five slow calls move the median (of nine), then a warm-up, a win and a confirming win
    assert c.current == ONE and ran.count(SPLIT) <= 6 and ran[-4:] == [ONE] * 4, ran


def test_a_heavy_tail_does_not_make_it_flip():
    # the split kernel usually 0.6 x one thread, with one call in 30 at 3 x (its tail at 100 x 100
    # on the 2-vCPU host: p99 about 1.5 x p50, the worst ticks 3-7 x): split keeps running
    import random
    rnd = random.Random(3)
    c = KernelChoice(every=256)
    times = [(1.0e-4, (1.8e-4 if rnd.random() < 1 / 30 else 0.6e-4)) for _ in range(20_000)]
    ran = _drive(c, times)
    assert c.current == SPLIT and c.switches <= 4 and ran.count(ONE) < 0.03 * len(ran), (c.switches, ran.count(ONE))


@pytest.mark.parametrize("kw", [{"every": 0}, {"window": 0}, {"first": 0}, {"margin": 0.0}, {"margin": 1.5},
                                {"probe_s": 0.0}])
def test_rejects_a_policy_that_could_not_choose(kw):
    with pytest.raises(ValueError, match="KernelChoice: need"):
        KernelChoice(**kw)
