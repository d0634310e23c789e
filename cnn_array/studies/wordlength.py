"""Automatic word-length search: the cheapest chip arithmetic whose run meets an error tolerance.

A candidate is a base chip (its micro-architecture, memories and energy table) with new words:
state, velocity and coefficient widths (``variants.derive``: integer bits kept, the binary point
moves), the accumulator's guard bits over one product, a rounding mode, a noise-shaping option and
a tap-scaling option of the compiler, and the step dt. A candidate **meets** the tolerance when

1. its run is what ``cnnchip run SCENE --chip C --compare`` does: the fixed-point level with the
   precision guard at its default tolerance (a refused run does not meet), dt within the stable
   bound, the run not stopped by the driver, no warning, at most ``SAT`` saturation events per free
   cell update (the stability study's *saturated* class); and its total error against the exact
   level (relative L2 of the displacement, or of the output image) is at most ``tol``;
2. for a deformation scene, the haptic coupling stays passive, checked as ``cnnchip haptics``
   would run it (omni device, pull trajectory, coupling damping 0, 1 kHz): the default coupling
   stiffness passes Colgate-Schenkel on the device side and the held-coupling growth on the model
   side (``haptic_bridge``), and the closed loop run on the candidate's fixed-point words injects
   no growing energy (``haptics.passivity.energy_growing``), is not stopped and does not saturate.

The search, for each configuration (rounding x noise shaping x tap scaling x dt):

- start from the base chip's widths; while that does not meet, widen the state, velocity and
  coefficient words by 2 bits each (until the 62-bit accumulator limit);
- coordinate passes: for each word in turn (state, velocity, coefficient, guard bits), bisection on
  [narrowest, current] for the narrowest width that meets with the other words held; passes repeat
  until none changes (at most ``MAX_PASSES``);

then a polish round the cheapest met point of all configurations: each word one bit narrower, and
one word one or two bits narrower with another one bit wider, run only when cheaper by their costs
(which need no run); a move that meets becomes the new best and the polish repeats.

The chosen point is the cheapest of **every** point tried that met (cost = the objective's key of
``cnn_array.costs``, ties broken by energy per tick, then total word bits), so no tried point that
is cheaper met the tolerance; a final ``cnn_array.api.run(compare=True)`` on the written chip YAML
verifies it. What it can miss: a width that meets below one that fails (bisection assumes the error
falls with width), a cheaper point more than the polish's moves away from the descent's path,
options and dts outside the lists, and the velocity's
fractional offset over the state, which stays the base chip's.

Every point is stored in ``DIR/points/<id>.json`` as it finishes, so an interrupted search resumes
where it stopped.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import yaml

from cnn_array.costs import OBJECTIVES, chip_costs
from cnn_array.provenance import versions
from cnn_array.studies.quantization import pareto
from cnn_array.studies.stability import SAT
from cnn_array.studies.sweep import PointStore, Task
from cnn_array.studies.variants import ACC_MAX, derive, describe, product_bits

__all__ = ["chip_yaml", "label", "MAX_PASSES", "MAX_POLISH", "Search", "STUDY", "WORDS"]

STUDY = "wordlength"
WORDS = ("state_bits", "vel_bits", "coef_bits", "guard_bits")
MAX_PASSES = 4
MAX_POLISH = 8
GROW_BITS = 2
MIN_FRAC = 2             # the narrowest word keeps this many fractional bits
# the fixed level's back end `cnnchip run` takes (the stencil one on a grid): its word formats are
# run-time values, so one compiled kernel serves every word length of the search
BACKEND = "auto"


def chip_yaml(base, fm, header: list[str]) -> str:
    """The YAML of ``base`` (a loaded Chip) with arithmetic ``fm`` (a ChipFormats), loadable by
    ``load_chip``; ``header``: comment lines on top."""
    doc = yaml.safe_load(Path(base.source).read_text())
    doc["arithmetic"] = describe(fm)              # the keys of a chip YAML's arithmetic section
    doc["name"] = fm.name
    doc["description"] = f"{base.name} with the words of a word-length search: {doc['arithmetic']['state']} state"
    return "".join(f"# {h}\n" for h in header) + yaml.safe_dump(doc, sort_keys=False)


class Search:
    """One word-length search of ``scene`` on the base chip ``chip`` (module docstring).

    ``options``: lists per discrete axis (``rounding``, ``noise_shaping``, ``tap_scaling``, ``dt``;
    None: the base chip's / the scene's); ``out``: the folder whose ``points/`` caches every
    evaluated point; ``device``: the haptic device of the coupling check.
    """

    def __init__(self, scene, chip: str | None, tol: float, objective: str, out: str | Path,
                 options: dict | None = None, device: str = "omni", log=None) -> None:
        from cnn_array.chips import load_chip
        from cnn_array.scene import load_scene
        from haptics.devices import load_device
        if objective not in OBJECTIVES:
            raise ValueError(f"--objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
        if not (math.isfinite(tol) and 0 < tol < 1):
            raise ValueError(f"--tol {tol!r}: expected a relative error in (0, 1), e.g. 1e-3")
        self.scene = load_scene(scene) if not hasattr(scene, "kind") else scene
        self.base = load_chip(chip or self.scene.chip)
        if self.base.formats is None or self.base.microarch is None:
            raise ValueError(f"chip {self.base.name}: the word-length search needs a digital chip with a microarch "
                             "section (its words, cycles and energy are what is searched)")
        self.tol, self.objective, self.key = float(tol), objective, OBJECTIVES[objective]
        fm = self.base.formats
        opts = dict(options or {})
        self.options = {"rounding": opts.get("rounding") or [fm.rounding],
                        "noise_shaping": opts.get("noise_shaping") or [fm.noise_shaping],
                        "tap_scaling": opts.get("tap_scaling") or [fm.tap_scaling],
                        "dt": opts.get("dt") or [self.scene.dt if self.scene.kind == "deformation" else None]}
        if self.scene.kind != "deformation" and self.options["dt"] != [None]:
            raise ValueError(f"{self.scene.source}: --dt applies to deformation scenes (an image template's step is its card's)")
        base_costs = chip_costs(self.scene, self.base)
        if self.key not in base_costs:
            why = "; ".join(base_costs["notes"]) or "not computed"
            raise ValueError(f"--objective {objective}: {self.scene.name} on {self.base.name} has no {self.key} ({why}); "
                             "choose another objective or chip")
        self.device = load_device(device)
        self.store = PointStore(out)
        self.log = log or (lambda s: None)
        self.points: dict[str, dict] = {}
        self._tmp = tempfile.TemporaryDirectory(prefix="cnnchip-wl-")
        self._refs: dict = {}
        self._haptic: dict = {}
        self._prices: dict = {}
        self.polish = {"priced": 0, "run": 0, "accepted": 0}
        self.base_hash = hashlib.sha256(Path(self.base.source).read_bytes()).hexdigest()[:16]

    # ------------------------------------------------------------------ candidates

    def start(self) -> dict:
        """The base chip's words as a candidate (without the discrete options)."""
        fm = self.base.formats
        return {"state_bits": fm.state.word_bits, "vel_bits": fm.vel.word_bits, "coef_bits": fm.coef.word_bits,
                "guard_bits": fm.acc_bits - product_bits(fm.coef.word_bits, fm.state.word_bits, fm.vel.word_bits)}

    def formats(self, c: dict):
        """ChipFormats of candidate ``c``; ValueError when the words cannot exist."""
        fm0 = self.base.formats
        acc = product_bits(c["coef_bits"], c["state_bits"], c["vel_bits"]) + c["guard_bits"]
        if acc > ACC_MAX:
            raise ValueError(f"a {acc}-bit accumulator exceeds the {ACC_MAX}-bit limit")
        for k, fmt in (("state_bits", fm0.state), ("coef_bits", fm0.coef)):
            if c[k] < fmt.int_bits + MIN_FRAC:
                raise ValueError(f"{k} {c[k]} leaves fewer than {MIN_FRAC} fractional bits")
        fm = derive(fm0, state_bits=c["state_bits"], coef_bits=c["coef_bits"], vel_bits=c["vel_bits"], acc_bits=acc,
                    rounding=c["rounding"])
        return dataclasses.replace(fm, noise_shaping=c["noise_shaping"], tap_scaling=c["tap_scaling"],
                                   name=f"{self.base.name}-wl")

    def cost(self, p: dict) -> tuple:
        """Sort key of a stored point: (objective, energy per tick, total word bits); inf where absent."""
        c = p["costs"]
        bits = sum(p["candidate"][k] for k in ("state_bits", "vel_bits", "coef_bits"))
        return (c.get(self.key, math.inf), c.get("energy.per_tick_j", math.inf), bits)

    # ------------------------------------------------------------------ evaluation

    def _scene(self, dt):
        return self.scene if dt is None or dt == self.scene.dt else dataclasses.replace(self.scene, dt=float(dt))

    def _reference(self, dt):
        from cnn_array.runner import run_scene
        if dt not in self._refs:
            sc = self._scene(dt)
            self._refs[dt] = (run_scene(sc, "exact"), run_scene(sc, "float"))
        return self._refs[dt]

    def _haptic_coupling(self, sc, chip_path: str) -> dict:
        """The coupling stiffness of ``cnnchip haptics`` and its device- and model-side checks
        (independent of the words: the model side runs the float level), once per dt."""
        from cnn_array.haptic_bridge import (ChipDeformationModel, contact_vertex, coupling_growth, default_stiffness,
                                             largest_stable_coupling)
        from haptics.passivity import check_passivity
        if sc.dt not in self._haptic:
            dev = self.device
            model = ChipDeformationModel.from_scene(sc, chip_path, "float", f_max_N=dev.max_force_N)
            v = contact_vertex(model)
            k_model = largest_stable_coupling(model, v, 1e-3, 0.0, k_max=dev.max_stiffness_N_per_m)
            k_c = default_stiffness(dev, 0.0, 1e-3, k_model, v)
            pas = check_passivity(dev, k_c, 0.0, 1e-3)
            self._haptic[sc.dt] = {"device": dev.name, "vertex": v, "stiffness_N_per_m": k_c,
                                   "largest_stable_N_per_m": k_model, "growth_per_tick": coupling_growth(
                                       model, v, k_c, 0.0, 1e-3), "colgate_ok": bool(pas.ok),
                                   "colgate": pas.message}
        return dict(self._haptic[sc.dt])

    def _haptic_loop(self, sc, chip_path: str) -> dict:
        """The pull trajectory's closed loop on the candidate's fixed-point words."""
        from cnn_array.haptic_bridge import ChipDeformationModel, scene_trajectory
        from haptics.coupling import VirtualCoupling
        from haptics.loop import ServoLoop
        out = self._haptic_coupling(sc, chip_path)
        dev = self.device
        model = ChipDeformationModel.from_scene(sc, chip_path, "fixed", f_max_N=dev.max_force_N, backend=BACKEND)
        traj = scene_trajectory(model, "pull", out["vertex"])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)      # the passivity verdict is recorded, not printed
            loop = ServoLoop(model, dev, traj, VirtualCoupling(out["stiffness_N_per_m"], 0.0), triangles=model.faces)
        res = loop.run_simulated(max(1, int(math.ceil(traj.end_time * 1e3))))
        out.update({"ticks": res.ticks, "energy_growing": bool(res.energy_growing), "stopped": model.stopped or "",
                    "saturation_events": int(model.saturation_events)})
        why = []
        if not out["colgate_ok"]:
            why.append("the default coupling is not passive on the device side (Colgate-Schenkel)")
        if out["growth_per_tick"] > 1.0:
            why.append(f"the held coupling grows x{out['growth_per_tick']:.4f} per tick on the model side")
        if out["energy_growing"]:
            why.append("the closed loop keeps injecting energy")
        if out["stopped"]:
            why.append(f"the loop's model stopped: {out['stopped']}")
        if out["saturation_events"]:
            why.append(f"{out['saturation_events']} saturation events in the loop")
        out["ok"], out["why"] = not why, "; ".join(why)
        return out

    def params(self, c: dict) -> dict:
        """What identifies a point (its stored id): scene, base chip file, tolerance and device (whether
        it meets depends on them), candidate."""
        return {"study": STUDY, "scene": self.scene.name, "scene_hash": self.scene.hash, "chip": self.base.name,
                "chip_hash": self.base_hash, "tol": self.tol, "device": self.device.name, "candidate": c}

    def evaluate(self, c: dict) -> dict:
        """Run candidate ``c`` (cached in the point store) and return its stored point."""
        from cnn_array.chips import load_chip
        from cnn_array.problem import scene_problem
        from cnn_array.runner import error, run_scene
        task = Task(self.params(c))
        if task.id in self.points:
            return self.points[task.id]
        if self.store.has(task.id):
            doc = self.store.read(task.id)
            p = {"id": task.id, "candidate": c, **doc["metrics"]}
            self.points[task.id] = p
            return p
        t0 = time.perf_counter()
        m: dict = {"costs": {}, "error": None, "status": "ok", "why": ""}
        try:
            fm = self.formats(c)
        except ValueError as exc:
            m.update(status="invalid", why=str(exc).splitlines()[0])
            fm = None
        if fm is not None:
            m["formats"] = describe(fm)
            path = Path(self._tmp.name) / f"{task.id}.yaml"
            path.write_text(chip_yaml(self.base, fm, []))
            sc = dataclasses.replace(self._scene(c["dt"]), chip=str(path))
            try:
                chip = load_chip(path)
                problem = scene_problem(sc, chip)
                m["costs"] = chip_costs(sc, chip, problem=problem)
                free = int(np.count_nonzero(~problem.program.fixed)) * problem.program.n_layers
                res = run_scene(sc, "fixed", problem=problem, backend=BACKEND)
                ref, fl = self._reference(c["dt"])
                m["error"] = {"total": error(res.u, ref.u), "quantization": error(res.u, fl.u),
                              "discretisation": error(fl.u, ref.u)}
                m["saturation_events"] = int(res.saturation_events)
                updates = res.steps * free
                m["saturation_per_update"] = res.saturation_events / max(updates, 1)
                why = []
                if m["saturation_per_update"] > SAT:
                    why.append(f"saturated: {m['saturation_per_update']:.3g} events per free cell update > {SAT:g} "
                               "(the stability study's saturated class)")
                if res.stopped:
                    why.append(f"stopped: {res.stopped}")
                why += [f"warning: {w}" for w in res.report.get("warnings", [])]
                if m["error"]["total"]["rel_l2"] > self.tol:
                    why.append(f"total error {m['error']['total']['rel_l2']:.3g} > tol {self.tol:g}")
                if sc.kind == "deformation" and not why:
                    m["haptic"] = self._haptic_loop(sc, str(path))
                    if not m["haptic"]["ok"]:
                        why.append(f"haptic coupling: {m['haptic']['why']}")
                m["why"] = "; ".join(why)
                m["status"] = "ok"
            except ValueError as exc:
                m.update(status="refused", why=str(exc).splitlines()[0])
        m["met"] = m["status"] == "ok" and not m["why"]
        m["wall_s"] = time.perf_counter() - t0
        self.store.write(task, {"metrics": m}, versions())
        p = {"id": task.id, "candidate": c, **m}
        self.points[task.id] = p
        e = m["error"]["total"]["rel_l2"] if m["error"] else float("nan")
        self.log(f"  {label(c)}: {'met' if m['met'] else 'no'} (error {e:.3g}{'; ' + m['why'] if m['why'] else ''})")
        return p

    # ------------------------------------------------------------------ search

    def meets(self, c: dict) -> bool:
        return self.evaluate(c)["met"]

    def _descend(self, config: dict) -> None:
        """Grow to a met start, then coordinate bisection passes (every point lands in ``points``)."""
        cur = {**self.start(), **config}
        while not self.meets(cur):
            nxt = {**cur, **{k: cur[k] + GROW_BITS for k in ("state_bits", "vel_bits", "coef_bits")}}
            try:
                self.formats(nxt)
            except ValueError:
                return                       # no wider start exists: this configuration cannot meet tol
            cur = nxt
        fm0 = self.base.formats
        lowest = {"state_bits": fm0.state.int_bits + MIN_FRAC, "coef_bits": fm0.coef.int_bits + MIN_FRAC,
                  "vel_bits": 4, "guard_bits": 0}
        for _ in range(MAX_PASSES):
            changed = False
            for w in WORDS:
                lo, hi = lowest[w], cur[w]
                while lo < hi:
                    mid = (lo + hi) // 2
                    if self.meets({**cur, w: mid}):
                        hi = mid
                    else:
                        lo = mid + 1
                if hi != cur[w]:
                    cur, changed = {**cur, w: hi}, True
            if not changed:
                break

    def price(self, c: dict) -> tuple | None:
        """Sort key (``cost``) of candidate ``c`` from its costs alone, without running it (None:
        words that cannot exist); a tried point's stored costs when there is one."""
        task = Task(self.params(c))
        if task.id in self.points:
            return self.cost(self.points[task.id])
        key = json.dumps(c, sort_keys=True)
        if key not in self._prices:
            try:
                fm = self.formats(c)
            except ValueError:
                self._prices[key] = None
                return None
            costs = chip_costs(self._scene(c["dt"]), dataclasses.replace(self.base, formats=fm))
            self._prices[key] = self.cost({"costs": costs, "candidate": c})
        return self._prices[key]

    def _polish(self) -> None:
        """Moves round the cheapest met point: each word one bit narrower, and each pair of words one
        (or two) bits narrower in one and one bit wider in the other. A move is run only when its
        costs (computed without a run) are lower; the first that meets becomes the new best, until
        no move does (at most ``MAX_POLISH`` rounds). Catches what one descent path misses."""
        for _ in range(MAX_POLISH):
            met = [p for p in self.points.values() if p["met"]]
            if not met:
                return
            best = min(met, key=self.cost)
            b = best["candidate"]
            moves = [{**b, w: b[w] - 1} for w in WORDS]
            moves += [{**b, a: b[a] - d, w: b[w] + 1} for d in (1, 2) for a in WORDS for w in WORDS if a != w]
            for c in moves:
                pr = self.price(c)
                self.polish["priced"] += 1
                if pr is None or pr >= self.cost(best):
                    continue
                self.polish["run"] += 1
                if self.evaluate(c)["met"]:
                    self.polish["accepted"] += 1
                    break
            else:
                return

    def run(self) -> dict:
        """Search every configuration, then polish; returns the summary (chosen point, all points, the front)."""
        configs = [dict(zip(("rounding", "noise_shaping", "tap_scaling", "dt"), v)) for v in itertools.product(
            self.options["rounding"], self.options["noise_shaping"], self.options["tap_scaling"], self.options["dt"])]
        for cfg in configs:
            self.log(f"configuration {label(cfg)}:")
            self._descend(cfg)
        self.log("polish: moves round the cheapest met point")
        self._polish()
        return self.summary(configs)

    def summary(self, configs: list[dict]) -> dict:
        pts = sorted(self.points.values(), key=self.cost)
        met = [p for p in pts if p["met"]]
        chosen = met[0] if met else None
        front = pareto([p for p in pts if p["error"] and math.isfinite(self.cost(p)[0])], self.cost,
                       lambda p: p["error"]["total"]["rel_l2"])
        cheaper = [p for p in pts if chosen is not None and self.cost(p)[0] < self.cost(chosen)[0]]
        return {"configs": configs, "points": pts, "chosen": chosen, "front": front, "polish": dict(self.polish),
                "cheaper_tried": len(cheaper), "cheaper_met": sum(p["met"] for p in cheaper)}

    def close(self) -> None:
        self._tmp.cleanup()


def label(c: dict) -> str:
    parts = [f"{k.split('_')[0]} {c[k]}" for k in WORDS if k in c]
    parts += [f"{k} {c[k]}" for k in ("rounding", "noise_shaping", "tap_scaling") if k in c]
    if c.get("dt") is not None:
        parts.append(f"dt {c['dt']:g}")
    return ", ".join(parts)

