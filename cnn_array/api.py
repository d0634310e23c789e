"""The public Python API of cnnchip (re-exported by ``cnn_array``).

    import cnn_array
    sc = cnn_array.load_scene("plane-patch")                 # shipped name or a scene YAML path
    res = cnn_array.run(sc, model="fixed", out="out/plane")   # RunResult; files written to out/
    y = cnn_array.run_template("EDGE", image)                 # output image in [-1, 1]
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from cnn_array import budget
from cnn_array.precision import DEFAULT_TOL
from cnn_array.runner import RunResult, check_out, error, run_scene, write_results
from cnn_array.scene import Scene, image_scene, load_scene

__all__ = ["RunResult", "load_scene", "run", "run_template"]


def run(scene: Scene | str | None = None, model: str | None = None, chip: str | None = None,
        out: str | Path | None = None, *, compare: bool = False, force_unstable: bool = False,
        progress: bool = False, yes: bool = False, announce: Callable[[str], None] | None = None,
        tol: float = DEFAULT_TOL, accept_imprecise: bool = False, **options) -> RunResult:
    """Run a scene (a ``Scene``, a shipped name, a YAML path, or None for the default) on level
    ``model`` (default: the scene's) and chip ``chip`` (default: the scene's).

    ``out``: also write result.h5, summary.json, report.md and a PNG there (``RunResult.files``);
    ``compare``: also run the float and exact levels and report the error split (in
    ``RunResult.report["compare"]``); ``yes``: run even what ``cnn_array.budget`` calls absurd (more
    than an hour or 4 GiB); ``announce``: called with the cost estimate of a long run once the level
    has accepted it; ``tol``: the static error tolerance, relative to the largest static
    displacement, of the precision guard and of ``until: steady`` (``cnn_array.precision``);
    ``accept_imprecise``: run a program predicted to miss ``tol`` (with warnings) instead of
    refusing it; ``options``: the level's options (``cnn_array.levels.get``).
    """
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    if chip is not None:
        sc = dataclasses.replace(sc, chip=chip)
    if out is not None:
        vcd = options.get("vcd")
        inside = vcd is not None and Path(vcd).resolve().parent == Path(out).resolve()
        check_out(Path(out), (Path(vcd).name,) if inside else ())
    say = budget.check(sc, model or sc.model, yes)
    res = run_scene(sc, model, force_unstable, progress,
                    announce=(lambda: announce(say)) if say and announce is not None else None, tol=tol,
                    accept_imprecise=accept_imprecise, **options)
    cmp_ = None
    if compare:
        ref = run_scene(sc, "exact", force_unstable)
        fl = run_scene(sc, "float", force_unstable) if res.model != "float" else res
        cmp_ = {"discretisation": error(fl.u, ref.u), "total": error(res.u, ref.u)}
        if res.model in ("fixed", "cycle", "rtl"):
            cmp_["quantization"] = error(res.u, fl.u)
        res.report["compare"] = cmp_
    if out is not None:
        res.files = write_results(res, Path(out), cmp_)
    vcd = res.report.get("cycles", {}).get("vcd", {}).get("file")
    if vcd and Path(vcd).resolve() not in {Path(f).resolve() for f in res.files}:
        res.files.append(Path(vcd))
    return res


def run_template(name: str, image: np.ndarray | str | Path, *, model: str = "fixed", chip: str | None = None,
                 integrator: str = "chua_yang") -> np.ndarray:
    """Run standard template ``name`` (``cnnchip templates``: EDGE, HOLE, ...) on ``image`` (an (M, N)
    array in [-1, 1] with black = +1, or an image file) and return the output image in [-1, 1].

    ``model``: fixed (default, bit-exact on the chip), float, exact, cycle or analog; ``chip``:
    default falcon-fpga, or ace16k for the analog model. The output only: the level's figures
    (tile plan, cycles) are left out; ``run_scene`` or ``cnnchip run`` report them.
    """
    chip = chip or ("ace16k" if model == "analog" else "falcon-fpga")
    sc = image_scene(name, image, chip=chip, model=model, integrator=integrator)
    return run_scene(sc, figures=False).u
