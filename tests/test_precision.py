"""The precision guard, steady-means-steady and the generated family (docs/precision.md).

Every error here is measured against the exact static solution of the same net (a sparse LU of
the float stiffness matrix, independent of the chip programs), on nets generated from seeds that
were not tuned: random Delaunay nets and jittered grids written to OBJ files.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from cnn_array import levels
from cnn_array.cli import main
from cnn_array.driver import Checks, Driver
from cnn_array.models.exact import Statics
from cnn_array.precision import DEFAULT_TOL, predict
from cnn_array.problem import scene_problem
from cnn_array.scene import load_scene
from cnn_array.studies import precision as study
from templates.meshfile import load_mesh

ROOT = Path(__file__).resolve().parents[1]
FAMILY = ROOT / "tests" / "data" / "precision_family.yaml"


def _case(tmp: Path, net: dict | None = None, **over) -> tuple[Path, np.ndarray, dict]:
    """One case of the test family (its first combination unless overridden), written to ``tmp``."""
    fam = study.load_family(FAMILY)
    c = {"net": net or fam["nets"][0], "nu": fam["nu"][0], "E": fam["E"][0], "dt_factor": fam["dt_factor"][0],
         "chip": fam["chips"][0], **{k: fam[k] for k in ("size", "material", "operator", "force", "tol",
                                                          "max_duration", "settle")}}
    c.update(over)
    return study.write_case(c, tmp)


NETS = [{"name": "delaunay-80-s11", "kind": "delaunay", "vertices": 80, "seed": 11},
        {"name": "delaunay-120-s12", "kind": "delaunay", "vertices": 120, "seed": 12},
        {"name": "jittered-9x9-s13", "kind": "jittered", "rows": 9, "cols": 9, "jitter": 0.2, "seed": 13}]


@pytest.mark.parametrize("net", NETS, ids=[n["name"] for n in NETS])
@pytest.mark.parametrize("chip,factor", [("falcon-fpga", 0.05), ("ideal-s28", 0.05),
                                         ({"chip": "falcon-fpga", "tap_scaling": "auto"}, 0.05)])
def test_the_bound_covers_the_error_of_a_frozen_chip_state(tmp_path, net, chip, factor):
    """Run the fixed level without steady detection until its words stop changing: the error
    against the exact static solution is at most the predicted bound (and the bound is not vacuous:
    within 100x of it). At these small steps the words freeze; nearer the stable step they can
    keep flickering by an LSB (a limit cycle), where the bound makes no claim."""
    scene, exact, facts = _case(tmp_path, net, chip=chip if isinstance(chip, dict) else {"chip": chip},
                                dt_factor=factor, nu=0.45)
    sc = load_scene(scene)
    p = scene_problem(sc)
    pr = predict(p.program, p.template, p.loads.peak(p.n_cells))
    drv = Driver(levels.get("fixed"), p, checks=Checks(storm_fraction=None))
    words = None
    for _ in range(400):                                   # at most 400 x 500 steps
        drv.run(500, p.loads)
        now = (np.array(drv.state.x), np.array(drv.state.w))
        if words is not None and all(np.array_equal(a, b) for a, b in zip(words, now)):
            break
        words = now
    else:
        raise AssertionError("the words never froze in 200 000 steps (the bound is for frozen states)")
    u = drv.level.to_si(drv.state)[0]
    err = float(np.abs(u - exact).max() / facts["u_ref_m"])
    assert err <= pr.bound * (1 + 1e-9), (err, pr.bound)
    assert pr.bound <= 100 * max(err, 1e-6), (err, pr.bound)


def test_residual_displacement_is_the_error_against_the_static_solution(tmp_path):
    """Statics.error's displacement is K^-1 (F - K u) = u* - u, checked against the exact level's
    closed-form equilibrium on a generated net."""
    scene, exact, facts = _case(tmp_path)
    sc = load_scene(scene)
    p = scene_problem(sc)
    F = p.loads.peak(p.n_cells)
    S = Statics(p.template)
    assert np.allclose(S.solve(F), exact, rtol=1e-10, atol=1e-14)
    rng = np.random.default_rng(4)
    u = exact + 1e-3 * facts["u_ref_m"] * rng.standard_normal(exact.shape) * ~p.template.fixed
    force, disp, rel = S.error(u, F)
    assert disp == pytest.approx(np.abs(u - exact).max(), rel=1e-8)
    assert rel == pytest.approx(disp / facts["u_ref_m"], rel=1e-12) and force > 0


def test_the_deadband_estimate_matches_the_exact_bound_on_a_net_below_the_dense_limit(tmp_path, monkeypatch):
    """Above DENSE_UNKNOWNS the deadband part is a Higham-Tisseur 1-norm estimate: on a net small
    enough for both it is a lower bound within 2x of the exact infinity norm (usually equal)."""
    from cnn_array import precision
    scene, _, _ = _case(tmp_path, NETS[1], dt_factor=0.05)
    p = scene_problem(load_scene(scene))
    F = p.loads.peak(p.n_cells)
    exact = predict(p.program, p.template, F)
    monkeypatch.setattr(precision, "DENSE_UNKNOWNS", 0)
    est = predict(p.program, p.template, F)
    assert exact.bound_exact and not est.bound_exact
    assert exact.deadband_error / 2 <= est.deadband_error <= exact.deadband_error * (1 + 1e-9)


def test_an_imprecise_program_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "fig3-ellipsoid", "--chip", "castle-asic", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fig3-ellipsoid.yaml" in err[0]
    assert "predicted static error" in err[0] and "exceeds tol 0.01" in err[0] and "--accept-imprecise" in err[0]
    assert "another chip" in err[0] and not out.exists()


def test_tol_tightens_the_guard(tmp_path, capsys):
    """fig3 on falcon-fpga is predicted at about 4e-3: accepted at the default 1e-2, refused at 1e-3."""
    assert main(["run", "fig3-ellipsoid", "--model", "fixed", "--tol", "1e-3", "--out", str(tmp_path / "a")]) == 2
    assert "exceeds tol 0.001" in capsys.readouterr().err
    sc = load_scene("fig3-ellipsoid")
    p = scene_problem(sc)
    pr = predict(p.program, p.template, p.loads.peak(p.n_cells))
    assert 1e-3 < pr.bound < DEFAULT_TOL and not pr.imprecise


@pytest.mark.parametrize("bad", ["0", "-1e-2", "nan", "1.5"])
def test_a_bad_tol_is_refused(bad, capsys):
    assert main(["run", "plane-patch", "--tol", bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--tol" in err[0] and "between 0 and 1" in err[0]


def test_accepted_imprecision_is_a_warning_at_the_top_of_the_report(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "fig3-ellipsoid", "--chip", "castle-asic", "--accept-imprecise", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["warnings"] and "predicted static error" in s["warnings"][0]
    assert s["report"]["precision"]["imprecise"] and s["report"]["precision"]["predicted_bound"] > 1e-2
    md = (out / "report.md").read_text().splitlines()
    assert md[0].startswith("# Run report") and md[2].startswith("> **warning**: predicted static error")


def test_a_frozen_state_is_reported_frozen_with_its_residual(tmp_path, capsys):
    """falcon-fpga at 1/20 of the stable step on a generated net: the words stop changing well away
    from the equilibrium. Reported as frozen (exit 3), with the residual, never as steady; the
    residual's displacement is the measured error."""
    scene, exact, facts = _case(tmp_path, dt_factor=0.05)
    out = tmp_path / "o"
    assert main(["run", str(scene), "--accept-imprecise", "--out", str(out)]) == 3
    assert "frozen, not steady" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["steady_state"] == "frozen" and s["report"]["steady_state"] == "frozen"
    r = s["report"]["residual"]
    assert r["force_n"] > 0 and r["relative"] > DEFAULT_TOL and r["tol"] == DEFAULT_TOL
    assert any(w.startswith("frozen, not steady") for w in s["warnings"])
    import h5py
    with h5py.File(out / "result.h5") as f:
        u = f["u"][()]
    assert r["relative"] == pytest.approx(np.abs(u - exact).max() / facts["u_ref_m"], rel=1e-6)


def test_steady_reached_is_within_tol_of_the_static_solution(tmp_path):
    """ideal-s28 reaches steady state: its error against the exact static solution is within tol."""
    scene, exact, facts = _case(tmp_path, chip={"chip": "ideal-s28"}, dt_factor=0.5)
    from cnn_array.runner import run_scene
    res = run_scene(load_scene(scene))
    assert res.steady == "reached" and not res.report["warnings"]
    err = np.abs(res.u - exact).max() / facts["u_ref_m"]
    assert err <= DEFAULT_TOL and res.report["residual"]["relative"] == pytest.approx(err, rel=1e-6)


def test_a_float_state_that_stops_early_is_not_steady(tmp_path):
    """With a loose velocity tolerance the float level would stop at once; the residual rule keeps
    it going until the state is at the equilibrium (within tol)."""
    scene, exact, facts = _case(tmp_path, dt_factor=0.05)
    sc = dataclasses.replace(load_scene(scene), steady_tol=1e3)         # 1 km/s: "stopped" at step 1
    from cnn_array.runner import run_scene
    res = run_scene(sc, "float")
    assert res.steady == "reached" and res.steps > 500
    assert np.abs(res.u - exact).max() / facts["u_ref_m"] <= DEFAULT_TOL


def test_the_family_has_no_silent_failures(tmp_path):
    """The test family through `cnnchip study precision`: every case within tol, refused or warned;
    the bound holds on every run that froze; the nets are in the study folder as mesh files."""
    out = tmp_path / "p"
    assert main(["study", "precision", "--family", str(FAMILY), "--out", str(out), "--workers", "2"]) == 0
    doc = json.loads((out / "results.json").read_text())
    pr = doc["precision"]
    assert doc["complete"] and pr["cases"] == 36 == len(doc["points"])
    assert pr["silent_failures"] == 0
    assert pr["within_tol"] + pr["refused_or_warned"] >= pr["cases"]
    assert pr["bound_checked"] >= 1 and pr["bound_holds"] == pr["bound_checked"]
    rows = doc["summary"]["rows"]
    for r in rows:                                          # the rule, case by case
        assert r["error"] <= r["tol"] or r["refused"] or r["warned"], r
    # falcon-fpga with block-scaled taps meets tol at half and 0.9 of the stable step, and with
    # error feedback too at 1/20 of it
    for r in rows:
        if (r["chip"] == "falcon-fpga+auto" and r["dt_factor"] >= 0.5) or r["chip"] in ("falcon-fpga+auto+ef",
                                                                                          "falcon-fpga+auto+dither"):
            assert r["within_tol"] and not r["refused"], r
    assert all(r["refused"] for r in rows if r["chip"] == "castle-asic")
    for net in study.load_family(FAMILY)["nets"]:
        assert load_mesh(out / "nets" / f"{net['name']}.obj").V.shape[0] > 20
    md = (out / "report.md").read_text()
    assert "**0 silent failures**" in md and md.count("\n| delaunay") == 36
    assert (out / "precision.png").stat().st_size > 10_000


def test_a_family_file_is_validated(tmp_path, capsys):
    bad = tmp_path / "f.yaml"
    bad.write_text(FAMILY.read_text().replace("dt_factor: [0.05, 0.5, 0.9]", "dt_factor: [0.05, 1.5]"))
    assert main(["study", "precision", "--family", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dt_factor" in err[0] and "f.yaml" in err[0]
