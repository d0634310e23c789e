"""Precision study: a generated family of nets, materials, steps and chips, run as a user would.

Every case is a net nobody tuned (a random Delaunay net or a jittered grid, ``generated_net``),
written to an OBJ mesh file, with a scene YAML around it (left edge clamped, a static in-plane
pull at the far corner, ``until: steady``), loaded with ``cnn_array.scene.load_scene`` and run by
``cnn_array.runner.run_scene`` on the fixed-point level of the case's chip:

1. as the CLI runs it (``cnnchip run``): the precision guard may refuse it (``refused``);
2. accepted (``--accept-imprecise``), to measure what the chip gives: the static error
   max |u - u*| / max |u*| against the exact static solution u* (``cnn_array.models.exact.Statics``),
   the steady-state verdict (reached, frozen, not reached) and every warning.

A case is a **silent failure** when it was neither refused nor warned about and its error exceeds
the tolerance. The study's results.json carries ``precision.cases``, ``precision.silent_failures``,
``precision.within_tol`` and ``precision.refused_or_warned``, and ``bound_holds`` checks the
predicted bound against the measured error of every run that froze (its words stopped changing
away from the equilibrium: the state the deadband bound is about; a run that reached steady
state is within ``tol`` by the steady rule itself).
"""
from __future__ import annotations

import itertools
import tempfile
import time
from pathlib import Path

import numpy as np

from cnn_array.schema import Doc
from cnn_array.studies.sweep import Task

__all__ = ["chip_label", "DEFAULT_FAMILY", "generated_net", "HERE", "load_family", "plan", "run_case", "STUDY",
           "summarise", "tasks_of", "write_case", "write_mesh"]

HERE = Path(__file__).resolve().parent / "grids"
DEFAULT_FAMILY = HERE / "precision.yaml"
STUDY = "precision"
NET_KINDS = ("delaunay", "jittered")
_FAMILY_KEYS = {"nets", "size", "material", "operator", "nu", "E", "dt_factor", "chips", "force", "tol",
                "max_duration", "settle"}


# ---------------------------------------------------------------- nets

def generated_net(spec: dict, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(V (n, 3) m, F (m, 3)) of a generated planar net on [0, size]^2, counter-clockwise triangles.

    ``delaunay``: ``vertices`` points, seeded: evenly spaced on the square's edges and the rest
    uniform inside, kept at least half the mean spacing apart (dart throwing), Delaunay-triangulated.
    ``jittered``: a ``rows`` x ``cols`` grid whose interior vertices move by up to ``jitter`` x the
    spacing (``templates.nets.plane``).
    """
    rng = np.random.default_rng(spec["seed"])
    if spec["kind"] == "jittered":
        from templates.nets import plane
        net = plane(spec["rows"], spec["cols"], (size, size), spec["jitter"], spec["seed"])
        return np.asarray(net.V, np.float64), np.asarray(net.F, np.int64)
    from scipy.spatial import Delaunay
    n = spec["vertices"]
    spacing = size / np.sqrt(n)
    k = max(2, int(round(size / spacing)))
    s = np.linspace(0.0, size, k + 1)[:-1]
    edge = np.concatenate([np.column_stack([s, np.zeros(k)]), np.column_stack([np.full(k, size), s]),
                           np.column_stack([size - s, np.full(k, size)]), np.column_stack([np.zeros(k), size - s])])
    pts = list(edge)
    tries = 0
    while len(pts) < n and tries < 200 * n:
        p = rng.uniform(0.0, size, 2)
        tries += 1
        if np.min(np.hypot(*(np.asarray(pts) - p).T)) >= 0.5 * spacing:
            pts.append(p)
    V = np.asarray(pts)
    F = Delaunay(V).simplices.astype(np.int64)
    a, b = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    F = np.where((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0)[:, None], F, F[:, [0, 2, 1]])
    return np.column_stack([V, np.zeros(len(V))]), F


def write_mesh(spec: dict, size: float, folder: Path) -> Path:
    """Write the generated net ``spec`` to ``folder/<name>.obj`` (meshio) and return the path."""
    import meshio
    from templates.atomic import atomic_path
    V, F = generated_net(spec, size)
    path = Path(folder) / f"{spec['name']}.obj"
    with atomic_path(path) as tmp:
        meshio.write_points_cells(str(tmp), V, [("triangle", F)], file_format="obj")
    return path


# ---------------------------------------------------------------- family and plan

def _numbers(d: Doc, key: str, **kw) -> list[float]:
    v = d.raw(key)
    if not (isinstance(v, list) and v):
        d.fail(key, "a non-empty list of numbers", v)
    e = Doc({str(i): x for i, x in enumerate(v)}, d.where, key)
    return [e.number(str(i), **kw) for i in range(len(v))]


def _net_spec(d: Doc) -> dict:
    kind = d.text("kind", choices=NET_KINDS)
    if kind == "delaunay":
        d.check_keys({"name", "kind", "vertices", "seed"})
        spec = {"vertices": int(d.number("vertices", integer=True, lo=20, hi=5000))}
    else:
        d.check_keys({"name", "kind", "rows", "cols", "jitter", "seed"})
        spec = {"rows": int(d.number("rows", integer=True, lo=3, hi=100)),
                "cols": int(d.number("cols", integer=True, lo=3, hi=100)),
                "jitter": d.number("jitter", lo=0.0, hi=0.24)}
    return {"name": d.text("name"), "kind": kind, "seed": int(d.number("seed", 0, integer=True)), **spec}


_CHIP_OVERRIDES = ("tap_scaling", "noise_shaping", "velocity", "acc_bits")   # arithmetic keys a family may change


def _chip_spec(x, d: Doc, i: int) -> dict:
    """A shipped chip by name, or {chip: NAME, tap_scaling / velocity / acc_bits: ...}: a variant."""
    if isinstance(x, str):
        return {"chip": x}
    e = Doc(x, d.where, f"chips[{i}]") if isinstance(x, dict) else d.fail(
        f"chips[{i}]", "a chip name or {chip: NAME, tap_scaling: auto, noise_shaping: error_feedback, velocity: s22.26, acc_bits: 52}", x)
    e.check_keys({"chip", *_CHIP_OVERRIDES})
    from cnn_array.chips import load_chip
    from templates.program import NOISE_SHAPINGS, TAP_SCALINGS
    spec = {"chip": e.text("chip")}
    if e.has("tap_scaling"):
        spec["tap_scaling"] = e.text("tap_scaling", choices=TAP_SCALINGS)
    if e.has("noise_shaping"):
        spec["noise_shaping"] = e.text("noise_shaping", choices=NOISE_SHAPINGS)
    if e.has("velocity"):
        spec["velocity"] = e.text("velocity")
    if e.has("acc_bits"):
        spec["acc_bits"] = int(e.number("acc_bits", integer=True, lo=8, hi=64))
    with tempfile.TemporaryDirectory() as tmp:       # the variant must be a valid chip
        try:
            load_chip(_chip_file(spec, Path(tmp)))
        except ValueError as exc:
            e.fail("chip", f"a valid chip variant ({str(exc).splitlines()[0]})", x)
    return spec


def load_family(path: str | Path | None = None) -> dict:
    """Read and validate a family YAML (default: the shipped ``grids/precision.yaml``)."""
    doc = Doc.load(Path(path) if path else DEFAULT_FAMILY)
    doc.check_keys(_FAMILY_KEYS)
    raw = doc.raw("nets")
    if not (isinstance(raw, list) and raw and all(isinstance(n, dict) for n in raw)):
        doc.fail("nets", "a non-empty list of {name, kind: delaunay|jittered, ...}", raw)
    nets = [_net_spec(Doc(n, doc.where, f"nets[{i}]")) for i, n in enumerate(raw)]
    if len({n["name"] for n in nets}) != len(nets):
        doc.fail("nets", "distinct net names", [n["name"] for n in nets])
    chips = doc.raw("chips")
    if not (isinstance(chips, list) and chips):
        doc.fail("chips", "a non-empty list of chip names or {chip, tap_scaling}", chips)
    from templates.material import Material
    m = doc.sub("material")
    m.check_keys({"thickness", "areal_density", "damping"})
    material = {k: m.number(k, positive=k != "damping", lo=0.0) for k in ("thickness", "areal_density", "damping")}
    fam = {"source": doc.where, "nets": nets, "size": doc.number("size", positive=True), "material": material,
           "operator": doc.text("operator", "elastic", choices=("navier", "elastic")),
           "nu": _numbers(doc, "nu", lo=0.0, hi=0.4999), "E": _numbers(doc, "E", positive=True),
           "dt_factor": _numbers(doc, "dt_factor", positive=True, hi=0.999),
           "chips": [_chip_spec(x, doc, i) for i, x in enumerate(chips)],
           "force": doc.number("force", positive=True), "tol": doc.number("tol", positive=True, hi=0.5),
           "max_duration": doc.number("max_duration", positive=True),
           "settle": doc.number("settle", positive=True)}
    for nu, E in itertools.product(fam["nu"], fam["E"]):
        Material.from_dict({"E": E, "nu": nu, **material}, where=f"{doc.where}: material")
    return fam


def plan(fam: dict) -> tuple[dict, list[Task]]:
    """The plan and tasks of a family: the cartesian product net x nu x E x dt x chip."""
    common = {k: fam[k] for k in ("size", "material", "operator", "force", "tol", "max_duration", "settle")}
    tasks = [Task({"study": STUDY, "case": {"net": net, "nu": nu, "E": E, "dt_factor": f, "chip": chip, **common}})
             for net, nu, E, f, chip in itertools.product(fam["nets"], fam["nu"], fam["E"], fam["dt_factor"],
                                                          fam["chips"])]
    pl = {"study": STUDY, "family": fam, "points": [{"id": t.id, "params": t.params, "context": t.context}
                                                    for t in tasks]}
    return pl, tasks


def tasks_of(pl: dict) -> list[Task]:
    """The tasks of a stored plan."""
    return [Task(p["params"], p["context"]) for p in pl["points"]]


def chip_label(chip: dict) -> str:
    """The name a case's chip goes by in the tables (``falcon-fpga+auto`` for a tap-scaling variant,
    ``+vel-s22.26``, ``+acc52`` for the other overrides)."""
    short = {"error_feedback": "ef", "none": "none", "auto": "auto"}
    return chip["chip"] + "".join(f"+{p}{short.get(chip[k], chip[k])}" for k, p in (
        ("tap_scaling", ""), ("noise_shaping", ""), ("velocity", "vel-"), ("acc_bits", "acc")) if chip.get(k))


# ---------------------------------------------------------------- one case

def _chip_file(chip: dict, folder: Path) -> str:
    """A chip name, or the path of a chip YAML variant written into ``folder``."""
    over = {k: chip[k] for k in _CHIP_OVERRIDES if chip.get(k)}
    if not over:
        return chip["chip"]
    import yaml
    from cnn_array.chips import HERE as CHIPS
    data = Doc.load(CHIPS / f"{chip['chip']}.yaml").data
    data = {**data, "name": chip_label(chip), "arithmetic": {**data["arithmetic"], **over}}
    path = folder / f"{chip_label(chip)}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _scene_text(c: dict, mesh: Path, chip: str, corner: int, dt: float, steady_tol: float) -> str:
    import yaml
    mat = {"E": c["E"], "nu": c["nu"], **c["material"]}
    doc = {"name": f"{c['net']['name']}", "description": "generated precision-family case",
           "mesh": {"file": str(mesh)}, "material": mat, "operator": c["operator"],
           "fixed": {"region": {"axis": "x", "below": 1e-9 * c["size"]}},
           "loads": [{"vertex": corner, "force": [c["force"], 0.0, 0.0], "profile": "step"}],
           "chip": chip, "integrator": "symplectic_euler", "dt": dt, "until": "steady", "tol": steady_tol,
           "max_duration": c["max_duration"], "model": "fixed", "outputs": ["u"]}
    return yaml.safe_dump(doc, sort_keys=False)


def write_case(c: dict, folder: Path) -> tuple[Path, np.ndarray, dict]:
    """Write case ``c``'s mesh, chip variant and scene YAML into ``folder``; return the scene's path,
    the exact static solution u* (L, n) m and the case facts (cells, stable step, dt, max |u*|)."""
    from cnn_array.models.exact import Statics
    from cnn_array.stability import step_stability
    from templates.material import Material
    from templates.meshfile import load_mesh
    from templates.template import assemble
    folder = Path(folder)
    mesh = write_mesh(c["net"], c["size"], folder)
    net = load_mesh(mesh)
    mat = Material.from_dict({"E": c["E"], "nu": c["nu"], **c["material"]})
    t = assemble(net, mat, c["operator"], fixed=np.flatnonzero(net.V[:, 0] <= 1e-9 * c["size"]))
    h_max = step_stability(t, mat.damping, "symplectic_euler").h_max
    corner = int(np.argmax(net.V[:, 0] + net.V[:, 1]))
    F = np.zeros((t.n_layers, t.n_cells))
    F[0, corner] = c["force"]
    exact = Statics(t).solve(F)
    u_ref = float(np.abs(exact).max())
    dt = c["dt_factor"] * h_max
    scene = folder / f"{c['net']['name']}.yaml"
    # steady: moving by less than `settle` of the static displacement per second
    scene.write_text(_scene_text(c, mesh, _chip_file(c["chip"], folder), corner, dt, c["settle"] * u_ref))
    return scene, exact, {"cells": int(t.n_cells), "h_bound_s": h_max, "dt_s": dt, "u_ref_m": u_ref,
                          "chip": chip_label(c["chip"])}


def run_case(params: dict, context: dict) -> dict:
    """Run one family case (the sweep's worker function); see the module docstring."""
    from cnn_array.runner import run_scene
    from cnn_array.scene import load_scene
    t0 = time.perf_counter()
    c = params["case"]
    with tempfile.TemporaryDirectory(prefix="cnnchip-precision-") as d:
        scene, exact, m = write_case(c, Path(d))
        res = run_scene(load_scene(scene), tol=c["tol"], accept_imprecise=True)
    u_ref = m["u_ref_m"]
    err = float(np.abs(res.u - exact).max() / u_ref)
    rep = res.report
    pr = rep.get("precision", {})
    refused = bool(pr.get("imprecise"))             # what `cnnchip run` without --accept-imprecise does
    warned = bool(rep.get("warnings") or res.stopped)
    frozen = res.steady == "frozen"       # at rest on the chip away from equilibrium: what the bound is for
    m.update({"steps": res.steps, "steady_state": res.steady, "stopped": res.stopped,
              "warnings": list(rep.get("warnings", [])), "residual": rep.get("residual"), "error": err,
              "predicted_bound": pr.get("predicted_bound"), "coefficient_error": pr.get("coefficient_error"),
              "deadband_error": pr.get("deadband_error"), "dead_taps": pr.get("dead_taps"), "taps": pr.get("taps"),
              "tap_shift": rep.get("program", {}).get("tap_shift"), "saturation_events": res.saturation_events,
              "refused": refused, "warned": warned, "within_tol": err <= c["tol"],
              "silent_failure": bool(err > c["tol"] and not refused and not warned),
              "bound_holds": (err <= pr["predicted_bound"] * (1 + 1e-9) + 1e-12) if frozen and pr else None})
    return {"metrics": m, "host": {"point_wall_s": time.perf_counter() - t0, "run_wall_s": res.wall_s}}


# ---------------------------------------------------------------- summary

def summarise(points: list[dict]) -> dict:
    """The study's counts (results.json ``precision``) and its table rows."""
    rows = []
    for p in points:
        c, m = p["params"]["case"], p["metrics"]
        rows.append({"net": c["net"]["name"], "nu": c["nu"], "E": c["E"], "dt_factor": c["dt_factor"], "tol": c["tol"],
                     "chip": m["chip"], **{k: m[k] for k in ("cells", "dt_s", "error", "predicted_bound",
                                                             "coefficient_error", "deadband_error", "steady_state",
                                                             "refused", "warned", "within_tol", "silent_failure",
                                                             "bound_holds", "steps", "dead_taps", "taps")}})
    rest = [r for r in rows if r["bound_holds"] is not None]
    by_chip: dict = {}
    for r in rows:
        b = by_chip.setdefault(r["chip"], {"cases": 0, "within_tol": 0, "refused_or_warned": 0, "silent_failures": 0})
        b["cases"] += 1
        b["within_tol"] += r["within_tol"]
        b["refused_or_warned"] += r["refused"] or r["warned"]
        b["silent_failures"] += r["silent_failure"]
    ratios = [r["predicted_bound"] / r["error"] for r in rest if r["error"] > 0 and r["predicted_bound"] is not None]
    return {"cases": len(rows), "silent_failures": sum(r["silent_failure"] for r in rows),
            "within_tol": sum(r["within_tol"] for r in rows),
            "refused_or_warned": sum(r["refused"] or r["warned"] for r in rows),
            "refused": sum(r["refused"] for r in rows),
            "bound_checked": len(rest), "bound_holds": sum(bool(r["bound_holds"]) for r in rest),
            "bound_over_measured_median": float(np.median(ratios)) if ratios else None,
            "by_chip": by_chip, "rows": rows}
