"""The hostile-input findings re-run as they were reported (the corpus in tests/fuzz/ holds the
one-file cases; these need a sequence of runs, a pipe, a umask or the run loop itself)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from cnn_array import levels
from cnn_array.cli import main
from cnn_array.driver import Driver, chunk_length
from cnn_array.levels import Record
from cnn_array.problem import scene_problem
from cnn_array.scene import load_scene
from cnn_array.stability import stable_step

ROOT = Path(__file__).resolve().parents[1]
TINY = (ROOT / "tests" / "fuzz" / "base" / "tiny.yaml").read_text()
PNG = ROOT / "tests" / "fuzz" / "base" / "pattern.png"


def _scene(tmp: Path, name: str = "s.yaml", **swap: str) -> Path:
    """The fuzz corpus's tiny scene with the given text replacements, written to ``tmp/name``."""
    text = TINY
    for old, new in swap.items():
        assert old in text, old
        text = text.replace(old, new)
    p = tmp / name
    p.write_text(text)
    return p


def test_a_long_run_is_chunked_in_steps_of_its_trace_interval():
    """101,000 steps with a 200-row trace: chunks of 505 steps (was 1 step per call once the trace
    interval exceeded the chunk), so 200 calls, not 101,000."""
    assert chunk_length(500, 101_000 // 200) == 505 and chunk_length(500, 0) == 500 and chunk_length(500, 7) == 497
    calls = []

    class Counting(levels.level_class("fixed")):
        def advance(self, state, steps, loads=None, record=levels.NOTHING):
            calls.append(steps)
            return super().advance(state, steps, loads, record)

    p = scene_problem(load_scene(ROOT / "tests" / "fuzz" / "base" / "tiny.yaml"))
    drv = Driver(Counting(), p, record=Record(every=101_000 // 200, cells=p.loads.cells))
    drv.run(101_000, p.loads)
    assert len(calls) == 200 and set(calls) == {505}
    assert drv.outcome().u.shape[0] == 200


def test_an_absurd_duration_is_refused_before_it_starts(tmp_path, capsys):
    fig3 = (ROOT / "cnn_array" / "scenes" / "fig3-ellipsoid.yaml").read_text()
    s = tmp_path / "long.yaml"
    s.write_text("\n".join("duration: 1.0e+6" if ln.startswith("duration:") else ln for ln in fig3.splitlines()))
    assert main(["run", str(s), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--yes" in err[0] and " h " in err[0] and "long.yaml" in err[0], err
    assert not (tmp_path / "o").exists()


def test_a_stopped_run_never_replaces_a_complete_result(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(_scene(tmp_path)), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    unstable = _scene(tmp_path, "u.yaml", **{"dt: 2.0e-4": "dt: 2.0e-2", "duration: 0.002": "duration: 2.0",
                                             "model: fixed": "model: float"})
    assert main(["run", str(unstable), "--out", str(out), "--force-unstable"]) == 3
    assert "divergence" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    stopped = json.loads((out / "stopped" / "summary.json").read_text())
    assert stopped["status"] == "stopped" and "divergence" in stopped["report"]["stopped"]


def test_a_run_of_another_kind_leaves_no_stale_files(tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(_scene(tmp_path)), "--out", str(out)]) == 0
    assert (out / "deformed.png").is_file()
    assert main(["run", "--template", "EDGE", "--input", str(PNG), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["output.png", "report.md", "result.h5", "summary.json"]


def test_a_foreign_out_folder_is_refused_not_emptied(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work\n")
    assert main(["run", str(_scene(tmp_path)), "--out", str(out)]) == 2
    assert "thesis.tex" in capsys.readouterr().err
    assert (out / "thesis.tex").read_text() == "years of work\n" and len(list(out.iterdir())) == 1


def test_a_steady_state_not_reached_is_said_and_exits_3(capsys, tmp_path):
    """plane-patch on falcon-fpga with 0.1 s to settle: not at equilibrium by then (the shipped
    scene, with 5 s, now reaches it: its words flicker by a few LSBs within 1e-2 of it)."""
    scene = tmp_path / "short.yaml"
    text = (ROOT / "cnn_array" / "scenes" / "plane-patch.yaml").read_text()
    assert "max_duration: 5.0" in text
    scene.write_text(text.replace("max_duration: 5.0", "max_duration: 0.1"))
    assert main(["run", str(scene), "--out", str(tmp_path / "o")]) == 3
    err = capsys.readouterr().err
    assert "steady state not reached" in err and "tol" in err and "max_duration" in err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["steady_state"] == "not reached" and s["warnings"] and s["report"]["residual"]["relative"] > 0


@pytest.mark.parametrize("name", ["scan #1.png", "a}b{c.png", "quote'\"x.png", "line: 2.png"])
def test_image_paths_are_values_not_yaml_text(tmp_path, name):
    img = tmp_path / name
    shutil.copyfile(PNG, img)
    before = set(os.listdir(tempfile.gettempdir()))
    assert main(["run", "--template", "EDGE", "--input", str(img), "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "output.png").is_file()
    assert not {f for f in set(os.listdir(tempfile.gettempdir())) - before if f.endswith(".yaml")}


def test_huge_damping_gives_a_positive_step_bound():
    """2 (sqrt(1 + xi^2) - xi) / omega cancels to 0 in float64 for large xi; the bound stays > 0."""
    for alpha in (1e3, 1e6, 1e9, 1e12, 1e300):
        h = stable_step(100.0, alpha, "symplectic_euler")
        xi = alpha / 200.0
        assert h > 0 and h == pytest.approx(min(2 / (100.0 * (np.hypot(1, xi) + xi)), 2 / alpha), rel=1e-12)


def test_a_closed_pipe_ends_quietly(tmp_path):
    res = subprocess.run(f"{sys.executable} -m cnn_array run {_scene(tmp_path)} --out {tmp_path / 'o'} | head -1",
                         shell=True, capture_output=True, text=True, cwd=ROOT)
    assert "Broken pipe" not in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert res.stdout.count("\n") == 1 and (tmp_path / "o" / "summary.json").is_file()


def test_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["run", str(_scene(tmp_path)), "--out", str(tmp_path / "o")]) == 0
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in (tmp_path / "o").iterdir()}
    assert set(modes.values()) == {0o644}, modes
    assert (tmp_path / "o").stat().st_mode & 0o777 == 0o755


def test_a_waveform_into_a_missing_folder_is_listed(tmp_path, capsys):
    vcd = tmp_path / "new" / "folder" / "w.vcd"
    assert main(["run", str(_scene(tmp_path)), "--model", "cycle", "--vcd", str(vcd), "--out", str(tmp_path / "o")]) == 0
    assert vcd.is_file() and f"wrote {vcd}" in capsys.readouterr().out


def test_a_control_character_in_a_name_is_refused_in_one_line(tmp_path, capsys):
    """Names and descriptions reach reports, figure titles and file names: a control character
    (here U+0006, which the fuzz found in a figure title) is refused, naming the field and the
    character; tabs and newlines in a description are text."""
    bad = _scene(tmp_path, "bad.yaml", **{"name: fuzz-tiny": 'name: "fuzz\\x06tiny"'})
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml" in err[0] and "name" in err[0] and "U+0006" in err[0], err
    assert not (tmp_path / "o").exists()
    ok = _scene(tmp_path, "ok.yaml", **{"description: 4 x 4": 'description: "4\\tx\\n4'})
    ok.write_text(ok.read_text().replace("(the fuzz corpus base)", '(the fuzz corpus base)"'))
    assert load_scene(str(ok)).description.startswith("4\tx\n4")
