"""The cnnchip command line: help, version, a real run, one-line errors with exit code 2."""
from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import h5py
import numpy as np
import pytest

from cnn_array.cli import main


def test_help_and_version(capsys):
    for flag in ("--help", "--version"):
        try:
            main([flag])
        except SystemExit as e:
            assert e.code == 0
    out = capsys.readouterr().out
    assert "run" in out and "bench" in out and "cnnchip 0." in out


def test_run_default_scene_writes_results(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path)]) == 0
    with h5py.File(tmp_path / "result.h5") as f:
        assert f.attrs["format"] == "cnnchip-result" and f.attrs["model"] == "fixed"
        assert f["u"].shape == (3, 400) and np.all(np.isfinite(f["u"][...]))
        assert f["trace/u"].shape[0] > 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["scene"]["name"] == "fig3-ellipsoid" and "versions" in s
    assert (tmp_path / "deformed.png").stat().st_size > 1000
    assert (tmp_path / "trace.png").stat().st_size > 1000        # outputs include trace: its plot too
    md = (tmp_path / "report.md").read_text()
    assert "(deformed.png)" in md and "(trace.png)" in md
    assert not list(tmp_path.glob(".*tmp"))          # atomic writes leave no temporaries


def test_image_scene_runs(tmp_path):
    assert main(["run", "image-edge", "--out", str(tmp_path)]) == 0
    with h5py.File(tmp_path / "result.h5") as f:
        assert f["y"].shape == (64, 64)


def test_bad_scene_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nmesh: {generator: ellipsoid}\nmaterial: {E: -1, nu: 0.3, thickness: 0.001, "
                   "areal_density: 1}\ndt: 1e-4\nduration: 0.1\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml" in err[0] and "E" in err[0]


def test_scene_pole_angle_is_passed_to_the_generator_and_checked(tmp_path, capsys):
    from cnn_array.scene import load_scene
    body = ("name: x\nmesh: {{generator: ellipsoid, rows: 12, cols: 12, pole_angle: {}}}\nmaterial: {{E: 1.0e+4, "
            "nu: 0.3, thickness: 0.002, areal_density: 2}}\nfixed: {{rows: [0]}}\ndt: 1e-4\nduration: 0.01\n")
    good = tmp_path / "holes.yaml"
    good.write_text(body.format(0.3))
    net = load_scene(good).net
    assert net.params["pole_angle"] == 0.3 and np.arccos(net.V[0, 2] / 0.03) == pytest.approx(0.3, rel=1e-12)
    bad = tmp_path / "bad_holes.yaml"
    bad.write_text(body.format(2.0))
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad_holes.yaml" in err[0] and "pole_angle" in err[0] and "(0, pi/2)" in err[0]


def test_unknown_field_and_unstable_dt_refused(tmp_path, capsys):
    bad = tmp_path / "typo.yaml"
    bad.write_text("name: x\nmesh: {generator: plane, rows: 6, cols: 6}\nmaterial: {E: 1.0e+4, nu: 0.3, "
                   "thickness: 0.002, areal_density: 2}\nfixed: {rows: [0]}\ndt: 1e-4\nduraton: 0.1\n")
    assert main(["run", str(bad)]) == 2
    assert "duraton" in capsys.readouterr().err
    fast = tmp_path / "fast.yaml"
    fast.write_text("name: x\nmesh: {generator: plane, rows: 6, cols: 6}\nmaterial: {E: 1.0e+4, nu: 0.3, "
                    "thickness: 0.002, areal_density: 2}\nfixed: {rows: [0]}\ndt: 0.01\nduration: 0.1\n")
    assert main(["run", str(fast), "--out", str(tmp_path / "o")]) == 2
    msg = capsys.readouterr().err
    assert "unstable" in msg and "dt <" in msg


def test_bench_quick_json(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", "fixedpoint", "--quick", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["fixedpoint.speedup_vs_numpy"] > 0 and "versions" in d
    # the host the figures were measured on, as the OS reports it
    assert d["host"]["cpus"] == os.cpu_count() and d["host"]["machine"] == platform.machine()
    if Path("/proc/cpuinfo").is_file():
        first = Path("/proc/cpuinfo").read_text().split("\n\n")[0]
        assert f"cpu family\t: {d['host']['cpu_family']}" in first and d["host"]["model_name"] in first


def test_bench_array_quick_reports_its_keys(tmp_path):
    out = tmp_path / "a.json"
    assert main(["bench", "array", "--quick", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for case in ("400", "128x128x3", "512x512"):
        for key in ("speedup_vs_scipy_sparse", "fraction_of_limit", "bytes_per_step", "bandwidth_Bps"):
            v = d[f"array.{key}.{case}"]
            assert np.isfinite(v) and v > 0, (key, case, v)
    assert d["array.limit.mac_per_s"] > 1e8


def test_cycle_model_run_with_vcd(tmp_path):
    vcd = tmp_path / "w.vcd"
    assert main(["run", "fig3-ellipsoid", "--model", "cycle", "--vcd", str(vcd), "--out", str(tmp_path / "o")]) == 0
    text = vcd.read_text()
    assert "$enddefinitions" in text and "#" in text
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["model"] == "cycle"


def test_vcd_needs_cycle_model(tmp_path, capsys):
    assert main(["run", "--vcd", str(tmp_path / "w.vcd"), "--out", str(tmp_path)]) == 2
    assert "cycle" in capsys.readouterr().err


def test_templates_build_from_scene_and_export_round_trip(tmp_path):
    from templates.export import read_export
    from templates.files import load
    t5 = tmp_path / "T.h5"
    assert main(["templates", "build", "fig3-ellipsoid", "-o", str(t5)]) == 0
    t = load(t5)
    assert t.n_cells == 400 and t.fixed.sum() == 40 and t.provenance["variant"] == "navier"
    out = tmp_path / "ex"
    assert main(["export", str(t5), "--chip", "falcon-fpga", "--dt", "2e-4", "--format", "hex", "c", "json",
                 "-o", str(out)]) == 0
    p = read_export(out)
    assert p.n_cells == 400 and p.formats.state.word_bits == 18


def test_figure_panels_and_no_trace_plot_without_a_trace(tmp_path):
    from PIL import Image
    assert main(["run", "plane-patch", "--out", str(tmp_path)]) == 0     # outputs [u, v]: no trace recorded
    assert not (tmp_path / "trace.png").exists()
    assert "trace.png" not in (tmp_path / "report.md").read_text()
    with Image.open(tmp_path / "deformed.png") as im:                    # two rows of three views and a colour bar
        w, h = im.size
        assert w >= 1000 and h >= 600 and w > h


def test_figure_of_a_diverged_field_says_so(tmp_path):
    import warnings

    from cnn_array.figures import deformation_figure
    from templates.nets import plane
    net = plane(4, 4)
    u = np.zeros((16, 3))
    u[5] = [np.inf, 0.0, 0.0]
    u[6] = [1e-3, 0.0, 0.0]
    u[7] = [1e200, 1e200, 0.0]                        # finite, but its norm overflows
    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # no overflow or invalid-value warnings
        k = deformation_figure(tmp_path / "d.png", net.V, net.F, u, "diverged")
    assert np.isfinite(k) and (tmp_path / "d.png").stat().st_size > 1000


_FAULTS = """
import resource, sys, numpy as np
if sys.argv[1] == "tuned":
    from cnn_array.cli import _keep_freed_memory
    _keep_freed_memory()
def loop():
    for mb in (1, 3, 6, 12, 24, 2, 5, 9, 18, 30):
        a = np.ones((mb << 20) // 8)
        del a
loop()
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    loop()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / 5)
"""


@pytest.mark.skipif(platform.system() != "Linux", reason="glibc mallopt")
def test_cnnchip_keeps_freed_memory_so_buffers_do_not_fault_in_again():
    # buffers of 1-30 MB allocated, touched and freed in turn: with glibc's defaults each big one
    # comes back from the kernel as fresh pages; after the CLI's mallopt they are reused
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    faults = {how: float(subprocess.run([sys.executable, "-c", _FAULTS, how], capture_output=True, text=True,
                                        env=env, check=True).stdout) for how in ("default", "tuned")}
    assert faults["default"] > 50 and faults["tuned"] < 5, faults
