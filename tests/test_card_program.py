"""A card's program is one register set (templates.program.program_card), and the fixed level runs
a space-invariant program whole on the host while reporting the tile plan its chip would run.

Oracles: the per-cell construction written out here (each cell's neighbours found on an image padded
by the boundary rule with ``numpy.pad``, the taps zeroed where a fixed boundary leaves them absent,
the input term summed tap by tap in Python integers) and the generic per-cell quantization report
``templates.program._report`` for every word and figure of ``program_card``; the tiled run
(``cnn_array.tiling.TiledModel``, itself held to the untiled words in tests/test_tiling.py) and its
own round and transfer counts for the fixed level's words and tiling report; ``plan``'s own
refusal for ``refusal``.
"""
from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pytest

from cnn_array import levels, library
from cnn_array.api import run_template
from cnn_array.chips import Chip, load_chip
from cnn_array.memory import ChipMemory, footprint
from cnn_array.models.stencil import StencilModel
from cnn_array.patterns import make
from cnn_array.problem import run_steps, scene_problem
from cnn_array.scene import image_scene
from cnn_array.tiling import TiledModel, plan, refusal
from fixedpoint import quantize
from templates.program import _report, program_card, space_variant, taps_used

FALCON = load_chip("falcon-fpga")
PAD = {"fixed": "constant", "zeroflux": "edge", "periodic": "wrap"}


def _per_cell(card, u: np.ndarray, fm, h: float, integrator: str) -> dict:
    """Every cell's words built cell by cell from a padded image (independent of grid tables)."""
    R, C = u.shape
    A = card.A.ravel() * h
    self_f = 1.0 - h
    if integrator == "fsr":
        self_f += A[4]
        A = A.copy()
        A[4] = 0.0
    Aq = quantize(A, fm.coef)
    Bq = quantize(card.B.ravel() * h, fm.coef)
    zq = int(quantize(np.array([card.z * h]), fm.coef)[0])
    one = 1 << fm.state.frac_bits
    uq = quantize(u.ravel(), fm.state).reshape(R, C)
    bnd = int(quantize(np.array([card.boundary_value]), fm.state)[0])
    kw = {"constant_values": bnd} if card.boundary_kind == "fixed" else {}
    pq = np.pad(uq, 1, mode=PAD[card.boundary_kind], **kw)
    pf = np.pad(u, 1, mode=PAD[card.boundary_kind],
                **({"constant_values": card.boundary_value} if card.boundary_kind == "fixed" else {}))
    idx = np.pad(np.arange(R * C).reshape(R, C), 1, mode=PAD[card.boundary_kind],
                 **({"constant_values": -1} if card.boundary_kind == "fixed" else {}))
    nbr = np.zeros((R * C, 9), np.int64)
    g = np.zeros(R * C, object)
    gf = np.zeros(R * C)
    yb = min(max(bnd, -one), one)
    for r in range(R):
        for c in range(C):
            i = r * C + c
            acc, accf = zq * one, card.z * h
            for s in range(9):
                rr, cc = r + s // 3, c + s % 3
                nbr[i, s] = idx[rr, cc]
                acc += int(Bq[s]) * int(pq[rr, cc])
                accf += card.B.ravel()[s] * h * pf[rr, cc]
                if idx[rr, cc] < 0:
                    acc += int(Aq[s]) * yb
                    accf += A[s] * float(np.clip(card.boundary_value, -1, 1))
            g[i], gf[i] = acc, accf
    coef = np.where(nbr >= 0, Aq[None, :], 0)[None, None]
    coef_f = np.where(nbr >= 0, A[None, :], 0.0)[None, None]
    sq = quantize(np.array([self_f]), fm.coef)
    rep = _report(coef_f, coef, fm.coef, nbr >= 0, 0, [card.B.ravel() * h, np.array([card.z * h, self_f])],
                  [(Bq, fm.coef), (np.concatenate([[zq], sq]), fm.coef)])
    return {"nbr": nbr, "coef": coef, "coef_float": coef_f, "bias": g.astype(np.int64)[None], "gf": gf,
            "self_coef": np.full((1, R * C), int(sq[0])), "report": rep}


@pytest.mark.parametrize("boundary", ["fixed", "zeroflux", "periodic"])
@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (2, 3), (7, 9), (12, 5)])
@pytest.mark.parametrize("integrator", ["chua_yang", "fsr"])
def test_card_program_words_are_the_per_cell_construction(boundary, shape, integrator) -> None:
    rng = np.random.default_rng(zlib.crc32(repr((boundary, shape, integrator)).encode()))   # str hashes are salted
    fm = FALCON.formats
    for name in library.names():
        card = dataclasses.replace(library.load(name), boundary_kind=boundary,
                                   boundary_value=0.375 if boundary == "fixed" else 0.0)
        u = rng.uniform(-1.2, 1.2, shape)
        pr = program_card(card, u, fm, integrator=integrator)
        ref = _per_cell(card, u, fm, card.h, integrator)
        for key in ("nbr", "coef", "coef_float", "bias", "self_coef"):
            np.testing.assert_array_equal(getattr(pr, key), ref[key], err_msg=f"{name} {key}")
        np.testing.assert_allclose(pr.bias_float[0], ref["gf"], rtol=0, atol=1e-12, err_msg=name)
        for key, val in ref["report"].__dict__.items():
            assert getattr(pr.report, key) == val, (name, key)
        # known space-invariant when every tap is present; otherwise the scan decides, as for a copy
        assert space_variant(pr) == space_variant(dataclasses.replace(pr, coef=np.array(pr.coef)))
        assert boundary == "fixed" or not space_variant(pr)
        np.testing.assert_array_equal(taps_used(pr), (pr.coef != 0).any(axis=2))


def test_a_card_program_holds_one_register_set_not_per_cell_words() -> None:
    card = library.load("EDGE")                          # zero-flux: every tap present in every cell
    pr = program_card(card, make("shapes", 1024, 1024), FALCON.formats)
    assert pr.coef.strides[2] == 0 and pr.coef_float.strides[2] == 0          # a view of 9 words
    assert not pr.coef.flags.writeable and not pr.nbr.flags.writeable
    diffus = library.load("DIFFUS")                     # every tap non-zero
    fixed = program_card(dataclasses.replace(diffus, boundary_kind="fixed"), make("shapes", 64, 64), FALCON.formats)
    assert not fixed.coef.flags.writeable and fixed.coef.strides[2] != 0
    taps = quantize(diffus.A.ravel() * diffus.h, FALCON.formats.coef)
    np.testing.assert_array_equal(fixed.coef[0, 0, 65], taps)                                # interior: all nine
    np.testing.assert_array_equal(fixed.coef[0, 0, 0], np.where(np.isin(np.arange(9), [0, 1, 2, 3, 6]), 0, taps))
    # a copy with a planted space-variant tap is scanned, not taken for the card's register set
    small = program_card(card, make("shapes", 16, 16), FALCON.formats)
    c = np.array(small.coef)
    assert not space_variant(small) and not space_variant(dataclasses.replace(small, coef=c))
    c[0, 0, 70, 4] += 1
    assert space_variant(dataclasses.replace(small, coef=c))


def _small_chip(prob) -> Chip:
    """falcon-fpga with memories a third of what the program needs untiled: it must run in tiles."""
    need = footprint(prob.program, FALCON.microarch)
    mem = ChipMemory(need.state // 3, need.template, need.line_buffer)
    return dataclasses.replace(FALCON, name="small", memory=mem)


@pytest.mark.parametrize("name, boundary", [("EDGE", None), ("LAPLACE", None), ("DIFFUS", "periodic"),
                                            ("HOLE", "zeroflux")])
def test_the_fixed_level_runs_a_card_whole_and_reports_the_plan_its_chip_would_run(name, boundary) -> None:
    img = make("shapes", 48, 40)
    prob = scene_problem(image_scene(name, img, chip="falcon-fpga", model="fixed"))
    if boundary is not None:
        card = dataclasses.replace(library.load(name), boundary_kind=boundary)
        prob = dataclasses.replace(prob, program=program_card(card, img, FALCON.formats))
    prob = dataclasses.replace(prob, chip=_small_chip(prob))
    p = plan(prob.program, FALCON.microarch, prob.chip.memory)
    assert p is not None and len(p.tiles) >= 2 and not space_variant(prob.program)
    lv = levels.get("fixed")
    st = lv.initial(prob)
    assert isinstance(st.engine, StencilModel)
    til = TiledModel(p, StencilModel)
    tst = til.initial(prob.initial_words())
    for n in (5, 13, 2):                                  # uneven calls: a call boundary cuts a round short
        lv.advance(st, n)
        til.advance(tst, n)
    np.testing.assert_array_equal(st.x, tst.x)
    np.testing.assert_array_equal(st.events_per_cell, tst.events_per_cell)
    rep, ref = lv.report(st)["tiling"], til.report()
    assert rep["run"].startswith("whole on the host")
    for key in ("tiles", "split", "halo", "cycles_per_step", "rounds", "transfer_words_total"):
        assert rep[key] == ref[key], key
    cyc = levels.get("cycle")
    sc = cyc.initial(prob)
    for n in (5, 13, 2):
        cyc.advance(sc, n)
    np.testing.assert_array_equal(sc.x, st.x)
    assert cyc.report(sc)["tiling"]["rounds"] == rep["rounds"]


def test_a_card_whose_edge_taps_are_absent_runs_in_tiles() -> None:
    """A fixed boundary leaves edge taps absent; ``space_variant``'s scan then counts the program
    space-variant (cell 0 lacks taps), so the fixed level runs its tiles, as the chip would."""
    prob = scene_problem(image_scene("HOLE", make("shapes", 48, 40), chip="falcon-fpga", model="fixed"))
    prob = dataclasses.replace(prob, chip=_small_chip(prob))
    assert library.load("HOLE").boundary_kind == "fixed" and space_variant(prob.program)
    st = levels.get("fixed").initial(prob)
    assert isinstance(st.engine, TiledModel) and "run" not in levels.get("fixed").report(st)["tiling"]


def test_refusal_says_what_plan_raises_without_searching() -> None:
    img = make("shapes", 40, 40)
    prob = scene_problem(image_scene("EDGE", img, chip="falcon-fpga", model="fixed"))
    need = footprint(prob.program, FALCON.microarch)
    for mem in (ChipMemory(8, need.template, need.line_buffer), ChipMemory(need.state // 3, 1, need.line_buffer),
                ChipMemory(need.state // 3, need.template, need.line_buffer)):
        why = refusal(prob.program, FALCON.microarch, mem, None, "small")
        try:
            plan(prob.program, FALCON.microarch, mem, None, "small")
            raised = None
        except ValueError as exc:
            raised = str(exc)
        assert why == raised
        chip = dataclasses.replace(FALCON, name="small", memory=mem)
        got = levels.get("fixed").supports(dataclasses.replace(prob, chip=chip))
        assert (got is None) == (raised is None) and (got is None or raised in got)


def test_run_template_gives_the_words_of_a_tiled_run_on_the_shipped_chip() -> None:
    img = make("shapes", 256, 256)
    sc = image_scene("EDGE", img, chip="falcon-fpga", model="fixed")
    prob = scene_problem(sc)
    p = plan(prob.program, FALCON.microarch, FALCON.memory)
    assert p is not None and len(p.tiles) >= 2          # falcon-fpga runs 256 x 256 in tiles
    til = TiledModel(p, StencilModel)
    st = til.initial(prob.initial_words())
    til.advance(st, run_steps(sc))
    y = np.clip(st.x[0] / (1 << FALCON.formats.state.frac_bits), -1, 1).reshape(img.shape)
    np.testing.assert_array_equal(run_template("EDGE", img), y)


def test_a_level_checks_a_problem_once_and_every_other_problem_afresh(monkeypatch) -> None:
    """``Level.require`` remembers the problem it accepted last (a run checks it, then the level's
    ``initial`` does): that one is not checked again, a different one is, and a refusal stays one."""
    from cnn_array.levels.base import Unsupported
    lv = levels.get("fixed")
    prob = scene_problem(image_scene("EDGE", make("shapes", 40, 40), chip="falcon-fpga", model="fixed"))
    calls = []
    real = type(lv).supports
    monkeypatch.setattr(type(lv), "supports", lambda self, p: calls.append(p) or real(self, p))
    lv.require(prob)
    lv.initial(prob)
    assert calls == [prob]
    small = dataclasses.replace(prob, chip=dataclasses.replace(FALCON, name="small", memory=ChipMemory(8, 1, 1)))
    for _ in range(2):
        with pytest.raises(Unsupported):
            lv.require(small)
    assert calls == [prob, small, small]
    lv.require(prob)                                    # a refusal does not replace the accepted problem
    assert len(calls) == 3


def test_an_image_scenes_hash_covers_its_pixels() -> None:
    img = make("shapes", 40, 40)
    other = img.copy()
    other[17, 3] = -other[17, 3]
    a, b = image_scene("EDGE", img), image_scene("EDGE", img.copy())
    assert a.hash == b.hash != image_scene("EDGE", other).hash != image_scene("HOLE", img).hash
