"""Resource model against synthesis: ``cnn_array.resources`` beside Yosys ``synth_ecp5`` on the
calibration grid (``cnn_array.synth_grid``), side by side, with the error per resource.

Keys: ``synth.model_error_max.<resource>`` (largest relative error over the grid, for lut, ff,
carry, dsp, bram_blocks, bram_bits, lutram), ``synth.model_error_median.<resource>``,
``synth.model_error_loo_max.<lut|ff|carry>`` (leave-one-out: each point predicted by a fit without it),
``synth.points``, ``synth.seconds_median`` (one synthesis) and ``synth.model_seconds`` (one estimate).
Synthesized points are cached (``synth_grid.cache_dir``), so a rerun only synthesizes what changed;
``--quick`` takes the first four points. The fitted coefficients printed at the end are what
``cnn_array.resources.COEF`` holds when they were last refit.
"""
from __future__ import annotations

import statistics
import time

from .common import Results
from cnn_array import resources
from cnn_array.synth_grid import POINTS, point_inputs, synthesize_point

RESOURCES = ("lut", "ff", "carry", "dsp", "bram_blocks", "bram_bits", "lutram")


def _rel(model: float, real: float) -> float:
    return abs(model - real) / real if real else float(model != real)


def run(quick: bool = False) -> Results:
    res = Results("synth")
    names = list(POINTS)[:4] if quick else list(POINTS)
    points = [synthesize_point(n) for n in names]
    inputs = [point_inputs(n) for n in names]
    t0 = time.perf_counter()
    est = [resources.estimate(p, shape) for p, shape in inputs]
    t_model = (time.perf_counter() - t0) / len(points)
    res.say(f"{'point':<28}" + "".join(f"{r:>14}" for r in RESOURCES))
    errors = {r: [] for r in RESOURCES}
    for p, e in zip(points, est):
        res.say(f"{p['name']:<28}" + "".join(f"{e[r]:>6}/{p['total'][r]:<7}" for r in RESOURCES))
        for r in RESOURCES:
            errors[r].append(_rel(e[r], p["total"][r]))
    res.say("(model / synthesis)")
    for r in RESOURCES:
        res.add(f"model_error_max.{r}", max(errors[r]), "", f"largest relative error over {len(points)} points")
        res.add(f"model_error_median.{r}", statistics.median(errors[r]))
    res.add("points", len(points))
    res.add("seconds_median", statistics.median(p["seconds"] for p in points), "s", "one synth_ecp5 run")
    res.add("model_seconds", t_model, "s", "one estimate")
    res.add("speedup_model_vs_synthesis", statistics.median(p["seconds"] for p in points) / max(t_model, 1e-9))
    refit = resources.fit([(p, shape, d["total"]) for (p, shape), d in zip(inputs, points)])
    for r in ("lut", "ff", "carry"):               # leave-one-out: the model on points it was not fitted to
        loo = []
        for i, ((p, shape), d) in enumerate(zip(inputs, points)):
            rest = [(q, sh, e["total"]) for j, ((q, sh), e) in enumerate(zip(inputs, points)) if j != i]
            loo.append(_rel(resources.estimate(p, shape, resources.fit(rest))[r], d["total"][r]))
        res.add(f"model_error_loo_max.{r}", max(loo), "", "fitted without the point")
        res.add(f"model_error_loo_median.{r}", statistics.median(loo))
    res.say(f"refit coefficients (in-sample): {refit}")
    return res
