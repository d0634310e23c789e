"""Stability study: stiff and extreme cases, the predicted behaviour against the observed run.

Each case of the suite (``grids/stability.yaml``) is run in the float discrete and the fixed-point
model (``lockstep.run_pair``, every cell traced every step) and both runs are classified by the
rule below. The prediction comes from theory only, never from the run:

- second-order cells: h against the largest stable step of the true step
  (``cnn_array.stability.step_stability``: every eigenvalue of M^-1 K of the operator as it is,
  through the integrator's step map; for a symmetric operator symplectic h omega < 2 (sqrt(1 +
  xi^2) - xi), forward h omega <= 2 xi); an operator with growing modes (the paper's, a random
  non-symmetric or indefinite one) has no stable h;
  for the chip also the state range (static response under the applied load against the largest
  state word) and the deadband (``deadband_prediction``: with every u word at 0, a loaded cell's velocity word follows
  w' = cast(d w + b F), a monotone scalar map; if its fixed point casts to a zero displacement
  increment, no u word ever changes, by induction over the steps);
- first-order cells: h against the Gershgorin step limit (``templates.cards.gershgorin_step_limit``);
  above it the growth is bounded by the output clip (docs/fixed_point_model.md), so the prediction is
  ``oscillating`` (``unstable`` for Chua-Yang at h >= 2, where |1 - h| >= 1 lets x itself grow);
- a chip run above the bound cannot diverge: the growing mode drives the words into saturation,
  where the clamp holds them (saturation hides instability, docs/fixed_point_model.md), predicted ``saturated``.

Classification of a run, first rule that holds (window W = the last 10% of the steps, >= 20):

1. ``unstable``: a non-finite state, or max |u| over W above GROWTH x S;
2. ``oscillating``: the mean over W of the period-2 amplitude max |u[k+1] - 2u[k] + u[k-1]| / 4
   above ALT x S (a sign-alternating oscillation);
3. ``saturated`` (fixed model): saturation events per free cell update above SAT;
4. ``frozen`` (fixed model): no displacement word u (first order: state word x) of a free cell
   changed during the run: the chip's output never moved;
5. ``stable``: otherwise.

S is the scale of the case: the static response magnitude max |u| under the applied load (m) for
deformation cases, 1 state unit for first-order cases. The spectral radius rho(G) of the linear
step map G (float folded coefficients, and the chip's quantized ones) is reported beside each run
and plotted against h for a few cases.
"""
from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from cnn_array.schema import Doc
from cnn_array.studies.sweep import Task

__all__ = ["all_mode_bound", "ALT", "amplification", "CLASSES", "classify", "CURVE_FACTORS", "deadband_prediction",
           "DEFAULT_SUITE", "DENSE_DOFS", "explain", "first_order_spectral_limit", "GROWTH", "HERE", "load_suite",
           "omega_top", "plan", "run_case", "SAT", "spectral_radius", "STUDY", "tasks_of"]

HERE = Path(__file__).resolve().parent / "grids"
DEFAULT_SUITE = HERE / "stability.yaml"
STUDY = "stability"
CLASSES = ("stable", "unstable", "saturated", "frozen", "oscillating")
GROWTH, ALT, SAT = 10.0, 0.05, 1e-2
CURVE_FACTORS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.3, 1.4, 1.5)
_CASE_KEYS = {"name", "what", "net", "material", "load", "chip", "integrator", "steps", "h", "card", "image", "operator",
              "perturb"}
PERTURBATIONS = ("asymmetric", "indefinite")


# ---------------------------------------------------------------- suite and plan

def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _check_case(c: dict, where: str, path: str) -> None:
    d = Doc(c, where, path)
    d.check_keys(_CASE_KEYS)
    d.text("name")
    h = d.sub("h")
    h.check_keys({"factor", "seconds", "tau"})
    if len(h.data) != 1:
        d.fail("h", "exactly one of {factor: f}, {seconds: s} (deformation) or {tau: t} (first order)", c.get("h"))
    key = next(iter(h.data))
    h.number(key, positive=True)
    d.number("steps", integer=True, lo=50, hi=200000)
    if c.get("card") is not None:
        d.text("card")
        d.text("integrator", choices=("chua_yang", "fsr"))
        if key == "seconds":
            d.fail("h", "{factor: f} or {tau: t} for a first-order case", c["h"])
        im = d.sub("image")
        im.check_keys({"size", "seed"})
        size = im.raw("size")
        if not (isinstance(size, list) and len(size) == 2 and all(isinstance(s, int) and s >= 3 for s in size)):
            im.fail("size", "[rows, cols] with each >= 3", size)
        im.number("seed", integer=True)
    else:
        d.text("integrator", choices=("symplectic_euler", "forward_euler"))
        if key == "tau":
            d.fail("h", "{factor: f} or {seconds: s} for a deformation case", c["h"])
        net = d.sub("net")
        net.check_keys({"rows", "cols", "size", "jitter", "seed"})
        from templates.template import VARIANTS
        d.text("operator", "navier", choices=VARIANTS)
        if d.has("perturb"):
            pt = d.sub("perturb")
            pt.check_keys({"kind", "amount", "seed"})
            pt.text("kind", choices=PERTURBATIONS)
            pt.number("amount", positive=True)
            pt.number("seed", 0, integer=True)
        ld = d.sub("load")
        ld.check_keys({"force", "scale"})
        f = ld.raw("force")
        if not (isinstance(f, list) and len(f) == 3):
            ld.fail("force", "a list of 3 numbers (N)", f)
        ld.number("scale", positive=True)
        from templates.material import Material
        Material.from_dict({k: d.sub("material").number(k) for k in c["material"]}, where=f"{where}: {path}.material")


def load_suite(path: str | Path | None = None) -> dict:
    """Read and validate the stability suite YAML (default: the shipped ``grids/stability.yaml``)."""
    doc = Doc.load(Path(path) if path else DEFAULT_SUITE)
    doc.check_keys({"defaults", "cases", "curves"})
    defaults = doc.sub("defaults").data
    raw = doc.raw("cases")
    if not (isinstance(raw, list) and raw and all(isinstance(c, dict) for c in raw)):
        doc.fail("cases", "a non-empty list of case mappings", raw)
    cases = []
    for i, c in enumerate(raw):
        merged = _merge(defaults, c) if isinstance(defaults, dict) else dict(c)
        for k in (("net", "material", "load") if merged.get("card") else ("image",)):
            merged.pop(k, None)
        _check_case(merged, doc.where, f"cases[{i}]")
        cases.append(merged)
    names = [c["name"] for c in cases]
    if len(set(names)) != len(names):
        doc.fail("cases", "distinct case names", sorted(n for n in names if names.count(n) > 1)[0])
    curves = doc.raw("curves", [])
    if not (isinstance(curves, list) and all(c in names for c in curves)):
        doc.fail("curves", f"a list of case names ({', '.join(names)})", curves)
    return {"source": doc.where, "cases": cases, "curves": curves}


def plan(suite: dict) -> tuple[dict, list[Task]]:
    """The plan and tasks of a suite: one point per case."""
    tasks = [Task({"study": STUDY, "case": c, "curve": c["name"] in suite["curves"]}) for c in suite["cases"]]
    pl = {"study": STUDY, "suite": suite, "points": [{"id": t.id, "params": t.params, "context": t.context}
                                                       for t in tasks]}
    return pl, tasks


def tasks_of(pl: dict) -> list[Task]:
    """The tasks of a stored plan."""
    return [Task(p["params"], p["context"]) for p in pl["points"]]


# ---------------------------------------------------------------- step maps

def amplification(prog, quantized: bool = False) -> np.ndarray:
    """Dense matrix G of the linear step map of ``prog`` on its free cells (meant for small nets).

    Second order, state (u, w): symplectic u' = (I + C) u + D w, w' = C u + D w; forward
    u' = u + w, w' = C u + D w; C the folded taps h^2 W / m, D = 1 - h gamma / m. First order, in
    the linear region (y = x): x' = (c_self I + C) x. ``quantized`` uses the chip's coefficient
    words (dequantized) instead of the exact folded values.
    """
    from fixedpoint import to_float
    L = prog.n_layers
    self_c = to_float(prog.self_coef, prog.formats.coef) if quantized else prog.self_float
    free = np.flatnonzero(np.tile(~prog.fixed, L))
    C = prog.tap_matrix(quantized).toarray()[np.ix_(free, free)]
    D = np.diag(np.asarray(self_c, np.float64).ravel()[free])
    if prog.kind == "first_order":
        return C + D
    eye = np.eye(free.size)
    if prog.integrator == "symplectic_euler":
        return np.block([[eye + C, D], [C, D]])
    return np.block([[eye, eye], [C, D]])


def spectral_radius(prog, quantized: bool = False) -> float:
    """Largest |eigenvalue| of ``amplification(prog, quantized)``."""
    return float(np.abs(np.linalg.eigvals(amplification(prog, quantized))).max())


def first_order_spectral_limit(prog) -> float:
    """Exact forward-Euler step limit (tau) of a first-order program's linear region.

    With J = (G - I) / h the Jacobian, a mode lambda is damped iff |1 + h lambda| <= 1, i.e.
    h <= -2 Re(lambda) / |lambda|^2; neutral modes (|lambda| ~ 0) are ignored.
    """
    lam = (np.linalg.eigvals(amplification(prog)) - 1.0) / prog.h
    ok = np.abs(lam) > 1e-9
    if np.any(lam[ok].real >= 0):
        return 0.0
    return float(np.min(-2 * lam[ok].real / np.abs(lam[ok]) ** 2))


def deadband_prediction(prog, cell: int, force_words: np.ndarray) -> tuple[bool, float]:
    """Whether a constant load ``force_words`` (L,) on ``cell`` leaves every displacement word at 0.

    While all u words are 0 the only non-zero accumulator is the loaded cell's,
    acc = (b F << sh_u) + (d w << sh_w), so its velocity word follows the scalar map
    w' = cast(acc -> velocity), exactly as the chip rounds it. The map is monotone, so from w = 0 it
    climbs to its fixed point w*; u moves iff cast(w -> state) is non-zero somewhere on the way,
    i.e. at w*. Returns (frozen, max |w| in state LSB).
    """
    from fixedpoint import cast
    f, dp, acc = prog.formats, prog.datapath, prog.acc_format
    sh_u, sh_w = dp.sh_u, dp.sh_w
    base = (int(prog.input_coef[cell]) * np.asarray(force_words, np.int64)) << sh_u
    d = prog.self_coef[:, cell].astype(np.int64)
    w = np.zeros_like(base)
    while True:
        du = cast(w, f.vel, f.state, f.rounding, f.overflow)
        nxt = cast(base + ((d * w) << sh_w), acc, f.vel, f.rounding, f.overflow)
        if np.any(du != 0) or np.array_equal(nxt, w):
            return bool(np.all(du == 0)), float(np.abs(w).max() * f.vel.lsb / f.state.lsb)
        w = nxt


DENSE_DOFS = 6000


def _mode_w2(t) -> np.ndarray:
    """Eigenvalues omega^2 (rad^2/s^2) of M^-1/2 K M^-1/2 on the free cells (dense)."""
    free = np.tile(~t.fixed, t.n_layers)
    K = t.stiffness_matrix().toarray()[np.ix_(free, free)]
    s = 1 / np.sqrt(t.mass_vector()[free])
    return np.clip(np.linalg.eigvalsh((K + K.T) / 2 * np.outer(s, s)), 0, None)


def omega_top(t) -> float:
    """Largest angular frequency (rad/s) of a template's free cells, deterministic.

    The same quantity as ``cnn_array.stability.omega_max``, from dense eigenvalues up to
    DENSE_DOFS unknowns: omega_max's Lanczos (eigsh) starts from a random vector, so its last
    digits differ between processes, and study results must not depend on the executor.
    Larger nets fall back to omega_max.
    """
    if int((~t.fixed).sum()) * t.n_layers > DENSE_DOFS:
        from cnn_array.stability import omega_max
        return float(omega_max(t))
    return float(np.sqrt(_mode_w2(t).max()))


def all_mode_bound(t, alpha: float, integrator: str) -> float:
    """Stable h (s) over every mode of a small net (dense eigenvalues of M^-1 K), not just the top one.

    Symplectic Euler: the top-mode formula holds for any damping ratio. Forward Euler with
    mass-proportional damping: a mode needs h <= alpha / omega^2 and, when overdamped (xi >= 1),
    h <= 4 / (alpha + sqrt(alpha^2 - 4 omega^2)) (its faster real root), which tends to 2 / alpha.
    """
    from cnn_array.stability import stable_step
    w2 = _mode_w2(t)
    if integrator == "symplectic_euler":
        return float(stable_step(float(np.sqrt(w2.max())), alpha, integrator))
    if alpha <= 0:
        return 0.0
    lim = alpha / np.maximum(w2, 1e-300)
    over = alpha * alpha >= 4 * w2
    fast_root = 4 / (alpha + np.sqrt(np.clip(alpha * alpha - 4 * w2, 0, None)))
    return float(np.where(over, np.minimum(lim, fast_root), lim).min())


# ---------------------------------------------------------------- classification

def classify(amp: np.ndarray, alt: np.ndarray, scale: float, finite: bool = True,
             saturation_fraction: float | None = None, changed: bool | None = None) -> str:
    """Class of one run from its per-step series (the rule in the module docstring)."""
    w = max(20, amp.size // 10)
    if not finite or not (np.all(np.isfinite(amp)) and np.all(np.isfinite(alt))) or amp[-w:].max() > GROWTH * scale:
        return "unstable"
    if alt[-w:].mean() > ALT * scale:
        return "oscillating"
    if saturation_fraction is not None and saturation_fraction > SAT:
        return "saturated"
    if changed is False:
        return "frozen"
    return "stable"


# ---------------------------------------------------------------- one case

def _deformation_case(c: dict, curve: bool) -> dict:
    from cnn_array.chips import load_chip
    from cnn_array.loads import Loads
    from cnn_array.models.exact import equilibrium
    from cnn_array.stability import step_stability
    from cnn_array.studies.lockstep import run_pair
    from fixedpoint import quantize
    from templates.material import Material
    from templates.nets import plane
    from templates.program import program
    from templates.template import assemble
    nt = c["net"]
    net = plane(int(nt["rows"]), int(nt["cols"]), tuple(nt["size"]), float(nt["jitter"]), int(nt["seed"]))
    mat = Material(**{k: float(v) for k, v in c["material"].items()})
    integ = c["integrator"]
    t = assemble(net, mat, c.get("operator", "navier"), fixed=range(int(nt["cols"])))
    if c.get("perturb"):
        t = perturbed(t, **c["perturb"])
    L, n = t.n_layers, t.n_cells
    om = omega_top(t)
    st = step_stability(t, mat.damping, integ)       # the true step: every mode, as it is
    bound = st.h_max
    if "factor" in c["h"]:
        if bound <= 0:
            why = f"{st.growing} growing modes" if st.growing else f"the bound is 0 for {integ}"
            raise ValueError(f"case {c['name']}: h: {why} here; give h as {{seconds: s}}")
        h = float(c["h"]["factor"]) * bound
    else:
        h = float(c["h"]["seconds"])
    vertex = n - 1
    f_design = np.asarray(c["load"]["force"], np.float64)
    F = np.zeros((L, n))
    F[:, vertex] = f_design
    u_design = equilibrium(t, F)
    u_max, f_max = float(np.abs(u_design).max()), float(np.abs(f_design).max())
    fmt = load_chip(c["chip"]).formats
    prog = program(t, fmt, h, integ, u_max=u_max, f_max=f_max)
    scale = float(c["load"]["scale"])
    applied = scale * f_design
    steps = int(c["steps"])
    res = run_pair(prog, steps, Loads.held([vertex], applied))
    S = scale * u_max
    sat_frac = res.saturation_events / res.updates
    obs_float = classify(res.amp_float, res.alt_float, S, res.float_finite)
    obs_chip = classify(res.amp_fixed, res.alt_fixed, S, True, sat_frac, res.disp_changed)
    # predictions (theory only)
    above = h >= bound
    peak_units = scale * u_max / prog.u_scale
    force_units = float(np.abs(applied).max()) / prog.f_scale
    sat_pred = max(peak_units, force_units) >= fmt.state.max_value
    fw = quantize(applied / prog.f_scale, fmt.state, rounding=fmt.rounding, overflow="saturate")
    frozen_pred, w_star = deadband_prediction(prog, vertex, fw)
    if st.growing:
        ratio = f"{st.growing} growing modes (no stable h)"
    else:
        ratio = f"h/h_max = {h / bound:.3g}" if bound > 0 else "h_max = 0 (no damping)"
    if above:
        chip_pred, chip_basis = "saturated", f"{ratio} >= 1: the growing mode drives the words to the rails"
    elif sat_pred:
        chip_pred, chip_basis = "saturated", f"static response {peak_units / fmt.state.max_value:.3g} x the state range"
    elif frozen_pred:
        chip_pred = "frozen"
        chip_basis = f"loaded cell's velocity word settles at {w_star:.3g} state LSB: u rounds to 0"
    else:
        chip_pred = "stable"
        chip_basis = f"{ratio} < 1; static response {peak_units / fmt.state.max_value:.2g} x the range; u moves"
    float_basis = ratio + (" >= 1" if above else " < 1")
    rho_f, rho_q = spectral_radius(prog), spectral_radius(prog, quantized=True)
    m = {"kind": "deformation", "integrator": integ, "operator": c.get("operator", "navier"),
         "perturb": _perturb_label(c.get("perturb")), "growing_modes": st.growing, "h": h, "h_bound": bound, "omega_max_rad_s": om,
         "h_bound_all_modes": all_mode_bound(t, mat.damping, integ), "damping_per_s": mat.damping,
         "h_over_bound": h / bound if bound > 0 else None, "rho_float": rho_f, "rho_chip": rho_q,
         "steps": res.steps, "scale_m": S, "saturation_fraction": sat_frac, "deadband": res.deadband,
         "fixed_changed": res.fixed_changed, "disp_changed": res.disp_changed,
         "final_amp_float": float(res.amp_float[-1]), "final_amp_fixed": float(res.amp_fixed[-1]),
         "alt_float": float(res.alt_float[-max(20, steps // 10):].mean()),
         "alt_fixed": float(res.alt_fixed[-max(20, steps // 10):].mean()),
         "rows": [{"model": "float", "predicted": "unstable" if above else "stable", "basis": float_basis,
                   "observed": obs_float},
                  {"model": "fixed", "predicted": chip_pred, "basis": chip_basis, "observed": obs_chip}]}
    if scale == 1.0 and not c.get("perturb"):          # the product runner rebuilds the template from the net
        m["runner"] = _runner_check(c, net, mat, t, vertex, applied, h, steps, above, res)
    if curve and bound > 0:
        rho = [spectral_radius(program(t, fmt, f * bound, integ, u_max=u_max, f_max=f_max)) for f in CURVE_FACTORS]
        m["curve"] = {"h_over_bound": list(CURVE_FACTORS), "rho": rho, "bound_kind": "eigenvalue"}
    return m


def _perturb_label(p: dict | None) -> str:
    """One-word-ish label of a case's ``perturb`` block ("" when the template is unperturbed)."""
    return "" if not p else f"{p['kind']} {p['amount']:g} (seed {p.get('seed', 0)})"


def perturbed(t, kind: str, amount: float, seed: int = 0):
    """``t`` with its off-centre taps perturbed, each row rebalanced to sum to zero (a rigid motion
    still has no force): ``asymmetric`` scales every tap by (1 + amount N(0, 1)) independently (a
    non-symmetric operator); ``indefinite`` flips the sign of each tap with probability ``amount``
    (negative springs: an indefinite operator)."""
    import dataclasses
    rng = np.random.default_rng(seed)
    W = t.weights.copy()
    centre = 4 if W.shape[-1] == 9 else 0
    off = np.ones(W.shape[-1], bool)
    off[centre] = False
    present = (W != 0) & off[None, None, None, :]
    if kind == "asymmetric":
        W = np.where(present, W * (1.0 + amount * rng.standard_normal(W.shape)), W)
    else:
        W = np.where(present & (rng.random(W.shape) < amount), -W, W)
    W[..., centre] = 0.0
    W[..., centre] = -W.sum(axis=-1)
    return dataclasses.replace(t, weights=W)


def _runner_check(c, net, mat, t, vertex, force, h, steps, above, res) -> dict:
    """The product runner (run_scene, force_unstable above the bound, accept_imprecise: the precision
    guard's verdict is recorded, not obeyed) on the same case."""
    from cnn_array.runner import run_scene
    from cnn_array.scene import Load, Scene
    sc = Scene(name=c["name"], description=c.get("what", ""), kind="deformation", source=f"stability case {c['name']}",
               text=repr(c), chip=c["chip"], integrator=c["integrator"], model="fixed", outputs=["u"], net=net,
               material=mat, operator=c.get("operator", "navier"), fixed=np.flatnonzero(t.fixed),
               loads=[Load(vertex, force, {"kind": "step"})], dt=h, duration=steps * h)
    out = {}
    for model, mine in (("float", res.x_float), ("fixed", res.x_fixed)):
        with np.errstate(all="ignore"):
            r = run_scene(sc, model, force_unstable=above, accept_imprecise=True)
        same = bool(not r.stopped and r.steps == res.steps and np.array_equal(r.u, mine))
        out[model] = {"stopped": r.stopped, "steps": r.steps, "same_final_state": same,
                      "imprecise": bool(r.report.get("precision", {}).get("imprecise", False))}
    return out


def _first_order_case(c: dict, curve: bool) -> dict:
    from cnn_array import library
    from cnn_array.chips import load_chip
    from cnn_array.models.firstorder_float import initial_state
    from cnn_array.studies.lockstep import run_pair
    from templates.cards import gershgorin_step_limit
    from templates.program import program_card
    card = library.load(c["card"])
    integ = c["integrator"]
    rng = np.random.default_rng(int(c["image"]["seed"]))
    u = rng.uniform(-1.0, 1.0, tuple(c["image"]["size"]))
    x0 = initial_state(card, u, u)
    g = float(gershgorin_step_limit(card, integ))
    h = float(c["h"]["factor"]) * g if "factor" in c["h"] else float(c["h"]["tau"])
    fmt = load_chip(c["chip"]).formats
    prog = program_card(card, u, fmt, h, integ)
    steps = int(c["steps"])
    res = run_pair(prog, steps, x0=x0)
    sat_frac = res.saturation_events / res.updates
    obs_float = classify(res.amp_float, res.alt_float, 1.0, res.float_finite)
    obs_chip = classify(res.amp_fixed, res.alt_fixed, 1.0, True, sat_frac, res.disp_changed)
    if h < g:
        pred, basis = "stable", f"h/h_gersh = {h / g:.3g} < 1"
    elif integ == "fsr" or h < 2:
        pred, basis = "oscillating", f"h/h_gersh = {h / g:.3g} >= 1; the clip bounds the growth"
    else:
        pred, basis = "unstable", f"h/h_gersh = {h / g:.3g} >= 1 and |1 - h| >= 1"
    m = {"kind": "first_order", "card": card.name, "integrator": integ, "h": h, "h_bound": g,
         "h_over_bound": h / g, "h_spectral": first_order_spectral_limit(prog),
         "rho_float": spectral_radius(prog), "rho_chip": spectral_radius(prog, quantized=True),
         "steps": res.steps, "scale_m": 1.0, "saturation_fraction": sat_frac, "deadband": res.deadband,
         "fixed_changed": res.fixed_changed, "disp_changed": res.disp_changed,
         "final_amp_float": float(res.amp_float[-1]), "final_amp_fixed": float(res.amp_fixed[-1]),
         "alt_float": float(res.alt_float[-max(20, steps // 10):].mean()),
         "alt_fixed": float(res.alt_fixed[-max(20, steps // 10):].mean()),
         "rows": [{"model": "float", "predicted": pred, "basis": basis, "observed": obs_float},
                  {"model": "fixed", "predicted": pred, "basis": basis, "observed": obs_chip}]}
    if curve:
        rho = [spectral_radius(program_card(card, u, fmt, f * g, integ)) for f in CURVE_FACTORS]
        m["curve"] = {"h_over_bound": list(CURVE_FACTORS), "rho": rho, "bound_kind": "gershgorin"}
    return m


def run_case(params: dict, context: dict) -> dict:
    """Run one stability case (the sweep's worker function)."""
    t0 = time.perf_counter()
    c = params["case"]
    try:
        m = (_first_order_case if c.get("card") else _deformation_case)(c, bool(params.get("curve")))
        m["status"] = "ok"
    except ValueError as exc:
        m = {"status": "error", "note": str(exc).splitlines()[0]}
    for row in m.get("rows", []):
        row["agree"] = row["predicted"] == row["observed"]
        row["explanation"] = "" if row["agree"] else explain(m, row)
    return {"metrics": m, "host": {"point_wall_s": time.perf_counter() - t0}}


# ---------------------------------------------------------------- explanations

def explain(m: dict, row: dict) -> str:
    """Why a run's observed class differs from its prediction, from the measured mechanisms.

    Returns a sentence naming the mechanism and the numbers that show it, or one starting with
    UNEXPLAINED when no known mechanism fits (the test suite refuses those).
    """
    rho = m["rho_chip"] if row["model"] == "fixed" else m["rho_float"]
    pred, obs = row["predicted"], row["observed"]
    if m["kind"] == "first_order" and pred != "stable" and obs == "stable" and rho <= 1 + 1e-9:
        return (f"Gershgorin is sufficient, not necessary: the exact spectral radius of the step at h = "
                f"{m['h']:.4g} tau is {rho:.4f} <= 1 (exact limit {m['h_spectral']:.4g} tau vs the disc bound "
                f"{m['h_bound']:.4g} tau)")
    if pred in ("stable", "saturated", "frozen") and obs in ("unstable", "oscillating") and \
            (m["rho_chip"] > 1 + 1e-9) != (m["rho_float"] > 1 + 1e-9) and row["model"] == "fixed":
        return (f"coefficient quantization moves the spectral radius across 1: float {m['rho_float']:.5f}, "
                f"chip {m['rho_chip']:.5f}")
    if obs == "stable" and pred in ("unstable", "oscillating") and 1 < rho < 1 + 30 / m["steps"]:
        return (f"growth too slow to show: rho = {rho:.6f} grows by e only every {1 / np.log(rho):.0f} steps, "
                f"the run has {m['steps']}")
    if m["kind"] == "deformation" and pred in ("stable", "frozen") and obs in ("unstable", "saturated") and \
            m["h_bound_all_modes"] <= m["h"] < m["h_bound"]:
        return (f"the cnn_array.stability bound ({m['h_bound']:.4g} s) covers the top mode only; with "
                f"mass-proportional damping alpha = {m['damping_per_s']:g} 1/s the overdamped low modes of "
                f"{m['integrator']} need h < {m['h_bound_all_modes']:.4g} s (about 2/alpha; here h alpha = "
                f"{m['h'] * m['damping_per_s']:.3g}); rho = {rho:.4f}")
    return f"UNEXPLAINED: predicted {pred}, observed {obs} (rho {rho:.5f}, h = {m['h']:.4g})"
