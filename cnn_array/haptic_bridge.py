"""Bridge from the chip models to the haptic loop (``haptics``): a ``DeformationModel`` around the
fixed-point (or float discrete) chip model, the chip stages of the latency model from the cycle
model's closed form, and the scaling of the tick with the net size.

``ChipDeformationModel.step(force, dt)`` runs ``dt / h`` chip steps as one checked chunk of the run
driver (``cnn_array.driver``) on the fixed-point or float level, with the (n, 3) force (N) held
over the tick on the cells whose rows are non-zero (the contact cell: it may move between ticks).
In fixed point the force is quantized into input words as ``Program.force_words`` does, so a run
through the bridge is bit-identical to the fixed level fed the same forces. Grid programs (every
shipped scene) run on the stencil back end, where the whole tick is one compiled call
(``Driver.advance_held``: gather, force words, steps, clipped words, SI state; 53 us per tick on
fig3-ellipsoid, docs/performance.md); general meshes on the CSR back end and the float level
gather a held ``Loads`` schedule and run ``Driver.advance``.

``chip_timing`` fills ``haptics.latency.ChipTiming`` from ``cnn_array.microarch``:

- host-to-chip: one bus write of the force words per tick (n_loads x L words; the chip holds them
  over the tick's steps): ``bus.latency_cycles + ceil(words / bus.words_per_cycle)`` cycles;
- chip compute: ``steps_per_tick x step_cycles(prog, ma).total`` cycles (without host I/O);
- read-back: ``readback="state"`` reads u and w of every live cell (2 L n_live words: the whole
  ``ModelState`` the bridge returns, which the loop's contact query on the deformed surface uses);
  ``readback="contact"`` reads u and w of the contact cell's 3 x 3 neighbourhood only (18 L words).

Each stage is cycles / ``clock_hz``; host_to_chip + compute equals the sum of the closed-form step
cycles of the tick's steps (the first step carries HOST_IN).

A program larger than the chip's memories (``memory``, the chip YAML's section) runs in tiles
(``cnn_array.tiling``): the tick's steps are rounds of k (the last one shorter; a round never
crosses a tick, whose end needs the whole state), and every round loads and writes back every tile
over the host bus. Then chip compute = the rounds' closed-form cycles (loads, steps, write-backs),
host-to-chip = one force write per round, and read-back = 0: after the last write-back the
whole state is on the host (docs/tiling.md).

Also here: ``coupling_growth`` / ``largest_stable_coupling`` (the model side of the coupling: the
held coupling force on a light cell can drive the chip model unstable far below Colgate's device
bound), ``EllipsoidFamily`` (ellipsoid nets of growing size for ``haptics.latency.largest_net``), and
``scene_trajectory`` (push / pull / drag scripts at a scene's contact cell, its largest load cell). Units are SI throughout;
docs/haptics.md, section "The chip model in the loop".
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cache

import numpy as np

from cnn_array import levels
from cnn_array.chips import Chip, load_chip
from cnn_array.driver import Checks, Driver, growth_limit
from cnn_array.loads import Loads
from cnn_array.models.fixed import gather_rows, si_rows
from cnn_array.microarch import MicroArch, bus_cycles, readback_cycles, step_cycles
from cnn_array.problem import build_template, deformation_problem, program_problem
from cnn_array.scene import Scene, load_scene
from cnn_array.memory import ChipMemory
from cnn_array.stability import check_stability, omega_max, stable_step
from cnn_array.tiling import plan as tile_plan
from haptics.devices import Device
from haptics.interface import ModelState
from haptics.latency import ChipTiming, NetSizeResult, largest_net
from haptics.passivity import check_passivity
from haptics.trajectories import ProfileTrajectory, Segment
from templates.nets import ellipsoid, ring_angles
from templates.program import Program, program
from templates.template import Template, assemble

__all__ = ["ARITHMETICS", "chip_timing", "ChipDeformationModel", "contact_vertex", "coupling_growth", "default_stiffness",
           "digital_microarch", "EllipsoidFamily", "H_POLICIES", "largest_stable_coupling", "model_timing",
           "NetPoint", "readback_words", "READBACKS", "scene_trajectory", "STABLE_MARGIN", "vertex_normals"]

ARITHMETICS = ("fixed", "float")
READBACKS = ("state", "contact")
H_POLICIES = ("stable", "scene")
STABLE_MARGIN = 0.9          # scaling curve: h <= 0.9 x the stable bound of the net's top mode
_NEIGHBOURHOOD = 9           # cells of a 3 x 3 contact neighbourhood


# ------------------------------------------------------------------------------------------- model

class ChipDeformationModel:
    """``haptics.interface.DeformationModel`` running a chip program on the fixed or float level.

    Args:
        prog: a second-order chip program (``cnn_array.problem.make_program``).
        rest: (n, 3) rest positions, m (``Template.rest``).
        arithmetic: ``"fixed"`` (the fixed-point level: bit-exact words) or ``"float"`` (the float
            level: the same folded coefficients and integrator in float64, the comparison baseline).
        faces: optional (m, 3) triangles (CCW from outside) for the loop's contact query.
        backend: the fixed level's back end (``cnn_array.levels.fixed``: auto, csr, stencil); the
            results are the same words, csr compiles once for every word length.
        threads: the fixed level's ``threads``: ``"auto"`` times the one-thread and the split
            kernel on nets of 4096 cells or more and runs the faster, ``"one"`` runs every tick on
            the calling thread (same words; a tighter tail on a shared host: docs/haptics.md).

    ``step(force, dt)`` advances exactly ``dt / h`` chip steps (dt must be a whole multiple of the
    program's h) with ``force`` ((n, 3) N) held on its non-zero rows, through the run driver (one
    checked chunk per tick: a saturation storm or a divergence sets ``stopped``), and returns the
    state in SI: u (m), v = w / h (m/s), t = chip steps done x h (s). The returned arrays are new
    each call. Forces beyond the input range (+-2 x the program's f_max) saturate, like every chip
    word.
    """

    def __init__(self, prog: Program, rest: np.ndarray, arithmetic: str = "fixed",
                 faces: np.ndarray | None = None, backend: str = "auto", threads: str = "auto") -> None:
        if prog.kind != "second_order":
            raise ValueError(f"ChipDeformationModel: needs a second-order (deformation) program, got {prog.kind!r}")
        if arithmetic not in ARITHMETICS:
            raise ValueError(f"ChipDeformationModel: arithmetic must be one of {', '.join(ARITHMETICS)}, got {arithmetic!r}")
        if arithmetic != "fixed" and threads != "auto":
            raise ValueError(f"ChipDeformationModel: threads={threads!r} chooses the fixed level's kernel; the "
                             f"{arithmetic} level has no such choice (leave threads at 'auto')")
        rest = np.ascontiguousarray(rest, dtype=np.float64)
        if rest.shape != (prog.n_cells, 3):
            raise ValueError(f"ChipDeformationModel: rest must be ({prog.n_cells}, 3) m, got shape {rest.shape}")
        self.prog = prog
        self.arithmetic = arithmetic
        self.faces = None if faces is None else np.ascontiguousarray(faces, dtype=np.intp)
        self.h = float(prog.h)
        self._rest = rest
        self._rest.setflags(write=False)
        L, n = prog.n_layers, prog.n_cells
        self._cells = np.zeros(n, np.int64)
        self._vals = np.zeros((n, L))
        self._steps_of: dict[float, int] = {}
        self._held_n = -1                    # loaded cells of the schedule ``_held`` (step)
        self._held: Loads | None = None
        self.level = levels.get(arithmetic, backend=backend, threads=threads) if arithmetic == "fixed" \
            else levels.get(arithmetic)
        self._problem = program_problem(prog, name="haptic model")
        if arithmetic == "fixed":
            f = prog.formats
            self._lsb = (math.ldexp(prog.u_scale, -f.state.frac_bits),      # m per state word
                         math.ldexp(prog.u_scale, -f.vel.frac_bits))        # m per velocity word
            self._narrow = prog.datapath.narrow
        else:
            self._lsb = (1.0, 1.0)
            self._narrow = False
        self._checks = Checks(growth_limit=growth_limit(self._problem))
        self.scene: Scene | None = None          # set by from_scene
        self.template: Template | None = None
        self.reset()

    @classmethod
    def from_scene(cls, scene: Scene | str | None = None, chip: str | None = None, arithmetic: str = "fixed",
                   f_max_N: float | None = None, force_unstable: bool = False,
                   backend: str = "auto", threads: str = "auto") -> ChipDeformationModel:
        """Model of a deformation scene (shipped name, path, ``Scene``, or None for fig3-ellipsoid) on
        ``chip`` (default: the scene's). ``f_max_N`` sets the force the program represents at half
        range (default: the scene's loads, as ``cnnchip run``); the displacement range is then f_max_N
        times the static compliance of the contact cell (a point force there). A scene whose dt is
        unstable is refused (``check_stability``) unless ``force_unstable``."""
        sc = scene if isinstance(scene, Scene) else load_scene(scene)
        if sc.kind != "deformation":
            raise ValueError(f"{sc.source}: the haptic loop needs a deformation scene, got an image scene")
        if chip is not None:
            sc = dataclasses.replace(sc, chip=chip)
        if arithmetic not in ARITHMETICS:
            raise ValueError(f"ChipDeformationModel: arithmetic must be one of {', '.join(ARITHMETICS)}, got {arithmetic!r}")
        tmpl = build_template(sc)
        problem = deformation_problem(sc, template=tmpl)
        levels.get(arithmetic).require(problem)          # one line if the chip cannot run it
        check_stability(tmpl, sc, force_unstable)
        prog = problem.program
        if f_max_N is not None:
            if not (math.isfinite(f_max_N) and f_max_N > 0):
                raise ValueError(f"ChipDeformationModel.from_scene: f_max_N must be a force > 0 N, got {f_max_N!r}")
            prog = program(tmpl, prog.formats, sc.dt, sc.integrator, u_max=_contact_compliance(sc, tmpl, prog) * f_max_N,
                           f_max=f_max_N)
        model = cls(prog, tmpl.rest, arithmetic, tmpl.faces, backend, threads)
        model.scene = sc
        model.template = tmpl
        return model

    # -- DeformationModel
    def rest_positions(self) -> np.ndarray:
        """(n, 3) rest positions, m (read-only)."""
        return self._rest

    def steps_for(self, dt: float) -> int:
        """Chip steps in ``dt`` s; ValueError unless dt is a whole multiple of h."""
        k = self._steps_of.get(dt)
        if k is not None:
            return k
        r = float(dt) / self.h
        k = int(round(r))
        if not (math.isfinite(r) and k >= 1 and abs(r - k) <= 1e-9 * k):
            near = max(k, 1)
            raise ValueError(f"ChipDeformationModel.step: dt = {dt!r} s is not a whole multiple of the chip step "
                             f"h = {self.h!r} s ({r:.6g} steps); use dt = k x h (e.g. {near} x h = {near * self.h:.6g} s) "
                             "or build the program with an h that divides the tick")
        self._steps_of[dt] = k
        return k

    def step(self, force: np.ndarray, dt: float) -> ModelState:
        """Advance ``dt`` s (``dt / h`` chip steps, one driver chunk) with ``force`` ((n, 3) N) held on
        its non-zero rows; return the new state (SI)."""
        steps = self.steps_for(dt)
        f = np.ascontiguousarray(force, dtype=np.float64)
        n = self.prog.n_cells
        if f.shape != (n, 3):
            raise ValueError(f"ChipDeformationModel.step: force must be ({n}, 3) N, got shape {f.shape}")
        # every path below writes all of u and v for three layers (si_rows) or raises: no zeroing
        # (two 3n-word memsets, or fresh pages, per tick); fewer layers leave columns at 0
        alloc = np.empty if self.prog.n_layers == 3 else np.zeros
        u = alloc((n, 3))
        v = alloc((n, 3))
        nl = self._driver.advance_held(steps, f, u, v)       # one compiled call where the level has it
        if nl is None:
            nl = self._step_loads(steps, f, u, v)
        if nl < 0:
            raise ValueError(f"ChipDeformationModel.step: force on vertex {-1 - nl} is NaN; "
                             "the coupling produced no finite force")
        return ModelState(self._driver.state.steps * self.h, u, v)

    def _step_loads(self, steps: int, f: np.ndarray, u: np.ndarray, v: np.ndarray) -> int:
        """``step`` on a level without a one-call tick: the loaded rows gathered into a held
        ``Loads`` schedule, one driver chunk, the state to SI; returns the loaded rows (or -1 - i
        when row i is NaN: no step ran)."""
        nl = gather_rows(f, self.prog.n_layers, self._cells, self._vals)
        if nl < 0:
            return nl
        if nl != self._held_n:
            # the loads are views of the gather buffers, which gather_rows refills in place: one
            # schedule serves every tick with the same number of loaded cells
            self._held = Loads.held(self._cells[:nl], self._vals[:nl])
            self._held_n = nl
        self._driver.advance(steps, self._held)
        st = self._driver.state
        si_rows(st.x, st.w, self._lsb[0], self._lsb[1], self.h, u, v, self._narrow)
        return nl

    # -- the rest
    def reset(self) -> None:
        """Back to rest (u = v = 0, t = 0); counters cleared."""
        self._driver = Driver(self.level, self._problem, checks=self._checks, keep=False)

    @property
    def steps_done(self) -> int:
        """Chip steps done since the last reset."""
        return self._driver.state.steps

    @property
    def t(self) -> float:
        """Simulated time, s: chip steps done x h."""
        return self.steps_done * self.h

    @property
    def stopped(self) -> str:
        """Why the driver's checks stopped trusting the model ("" while it is fine): a saturation
        storm of the fixed-point words, or a divergence of the float model."""
        return self._driver.stopped

    @property
    def saturation_events(self) -> int:
        """Saturation / wrap events counted by the fixed-point model since the last reset (0 for float)."""
        ev = self._driver.state.events_per_cell
        return int(ev.sum()) if ev is not None else 0

    @property
    def clipped_inputs(self) -> int:
        """Force words saturated at the input since the last reset (a force beyond the program's
        range, ``f_max_N`` x 2 for a model from a scene); also counted in ``saturation_events``."""
        return self._driver.clipped_inputs

    def raw_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the state: raw (L, n) int64 words x, w in fixed point; (L, n) m in float."""
        st = self._driver.state
        return st.x.copy(), st.w.copy()

    def input_words(self, force: np.ndarray) -> np.ndarray:
        """(n_loaded, L) input words this model would write for ``force`` ((n, 3) N) — fixed point."""
        if self.arithmetic != "fixed":
            raise ValueError("ChipDeformationModel.input_words: only the fixed-point model has input words")
        f = np.ascontiguousarray(force, dtype=np.float64)
        nl = gather_rows(f, self.prog.n_layers, self._cells, self._vals)
        if nl < 0:
            raise ValueError(f"ChipDeformationModel.input_words: force on vertex {-1 - nl} is NaN")
        return self.prog.force_words(self._vals[:nl])


# ------------------------------------------------------------------------------------------ timing

def digital_microarch(chip: Chip) -> MicroArch:
    """The chip's micro-architecture, or one ValueError line saying why there is no cycle timing."""
    if chip.kind != "digital":
        raise ValueError(f"chip {chip.name} is {chip.kind}: its model (cnn_array.analog) runs single-layer, first-order, "
                         "space-invariant templates, and a deformation tick is three coupled second-order layers with "
                         "space-variant taps, so it has no timing on it; use falcon-fpga or castle-asic")
    if chip.microarch is None:
        raise ValueError(f"chip {chip.name} ({chip.source}) has no microarch section, so no cycle timing; "
                         "use falcon-fpga or castle-asic, or add a microarch section")
    return chip.microarch


def readback_words(prog: Program, readback: str = "state") -> int:
    """State words read back per tick: ``state`` = u and w of every live cell (2 L n_live),
    ``contact`` = u and w of a 3 x 3 contact neighbourhood (18 L)."""
    if readback not in READBACKS:
        raise ValueError(f"readback must be one of {', '.join(READBACKS)}, got {readback!r}")
    live = int(np.count_nonzero(~prog.fixed)) if readback == "state" else _NEIGHBOURHOOD
    return 2 * prog.n_layers * live


def chip_timing(prog: Program, ma: MicroArch, steps_per_tick: int, loads: int = 1, readback: str = "state",
                name: str = "chip", memory: ChipMemory | None = None) -> ChipTiming:
    """Chip stages of one tick (s) from the closed-form cycle model: force words written once
    (``loads`` x L words), ``steps_per_tick`` steps, and the ``readback`` words; with the chip's
    ``memory``, tiled when the program does not fit it (see module doc)."""
    if steps_per_tick < 1 or loads < 0:
        raise ValueError(f"chip_timing: steps_per_tick must be >= 1 and loads >= 0, got {steps_per_tick}, {loads}")
    clk = ma.clock_hz
    readback_words(prog, readback)                       # validates readback
    plan = tile_plan(prog, ma, memory, chip=name)
    if plan is not None:
        rounds = plan.rounds(0, steps_per_tick)
        host = len(rounds) * bus_cycles(ma, loads * prog.n_layers)
        compute = sum(plan.round_cycles(b - a) for a, b in rounds)
        return ChipTiming(host / clk, compute / clk, 0.0, name)
    host = step_cycles(prog, ma, force_words=loads * prog.n_layers).host_io
    per_step = step_cycles(prog, ma).total
    back = readback_cycles(ma, readback_words(prog, readback))
    return ChipTiming(host / clk, steps_per_tick * per_step / clk, back / clk, name)


def model_timing(model: ChipDeformationModel, chip: Chip, dt: float, readback: str = "state") -> ChipTiming:
    """``chip_timing`` of a bridge model's program on ``chip`` (its memories too) for a tick of ``dt`` s,
    one contact cell."""
    return chip_timing(model.prog, digital_microarch(chip), model.steps_for(dt), 1, readback, chip.name, chip.memory)


# ---------------------------------------------------------------------------------- scaling curve

@dataclass(frozen=True)
class NetPoint:
    """One size of the scaling curve: ``side`` (rows = cols), chip step ``h_s`` and the net's stable
    bound (s), chip steps per tick, cycles per step (of full rounds when tiled), the chip timing
    of the tick and the tiles it runs in (1: it fits the chip's memories)."""

    side: int
    h_s: float
    h_stable_s: float
    steps_per_tick: int
    cycles_per_step: int
    timing: ChipTiming
    tiles: int = 1


class EllipsoidFamily:
    """The scene's ellipsoid refined: nets of growing size with its material, operator, integrator,
    pole holes and fixed cap.

    Side s has rows = cols = s, the scene's semi-axes and the polar radius of its pole holes (its
    ``pole_angle``, or pi / (2 rows) of its cell-centred rings; ``templates.nets.ellipsoid``), so
    every side is the same object; the scene's size is the scene's net itself. Fixed: each ring
    whose nearest scene ring holds a fixed cell (``fixed_cells``), the same region of the object.
    Refined so, the polar rings shrink as 1 / side like every other cell and the stable step falls
    as 1 / side; the cell-centred generator's holes would shrink too, its polar rings as 1 / side^2
    (docs/haptics.md). Templates and stable bounds are cached.
    """

    def __init__(self, scene: Scene | str | None = None, rate_hz: float = 1000.0) -> None:
        sc = scene if isinstance(scene, Scene) else load_scene(scene)
        net = sc.net
        if sc.kind != "deformation" or net is None or net.params.get("generator") != "ellipsoid":
            raise ValueError(f"{sc.source}: the scaling curve grows an ellipsoid net; give an ellipsoid scene "
                             "(e.g. fig3-ellipsoid)")
        self.scene = sc
        self.rate_hz = float(rate_hz)
        self.semi_axes = tuple(float(a) for a in net.params["semi_axes"])
        rows = net.grid[0]
        self.pole_angle = float(net.params.get("pole_angle", math.pi / (2 * rows)))
        # the scene's rings (polar angles) and which of them hold a fixed cell
        self._scene_rings = ring_angles(rows, net.params.get("pole_angle"))
        self._scene_fixed = np.zeros(rows, bool)
        self._scene_fixed[sc.fixed // net.grid[1]] = True
        self.scene_steps = int(round(1.0 / (self.rate_hz * sc.dt)))
        if abs(self.scene_steps * sc.dt * self.rate_hz - 1.0) > 1e-9:
            raise ValueError(f"{sc.source}: dt = {sc.dt} s does not divide the {1e3 / self.rate_hz:g} ms tick")

    @cache
    def template(self, side: int) -> Template:
        """Template of the side x side net."""
        net = self.scene.net
        if net.grid != (side, side):
            net = ellipsoid(side, side, self.semi_axes, pole_angle=self.pole_angle)
        return assemble(net, self.scene.material, self.scene.operator, fixed=self.fixed_cells(side))

    def fixed_cells(self, side: int) -> np.ndarray:
        """Fixed cells of the side x side net: the scene's own at its size, else every cell of each
        ring whose nearest scene ring (by polar angle) holds a fixed cell, so the clamped region
        keeps its place on the object."""
        if self.scene.net.grid == (side, side):
            return self.scene.fixed
        theta = ring_angles(side, self.pole_angle)
        nearest = np.abs(theta[:, None] - self._scene_rings[None, :]).argmin(axis=1)
        rings = np.flatnonzero(self._scene_fixed[nearest])
        return (rings[:, None] * side + np.arange(side)[None, :]).ravel()

    @cache
    def h_stable(self, side: int) -> float:
        """Stable-step bound of the net's top mode for the scene's integrator, s."""
        return float(stable_step(omega_max(self.template(side)), self.scene.material.damping, self.scene.integrator))

    def steps(self, side: int, h_policy: str) -> int:
        """Chip steps per tick: ``scene`` keeps the scene's h; ``stable`` also keeps h <= 0.9 x the
        net's stable bound (h = tick / steps, so it divides the tick)."""
        if h_policy not in H_POLICIES:
            raise ValueError(f"h_policy must be one of {', '.join(H_POLICIES)}, got {h_policy!r}")
        if h_policy == "scene":
            return self.scene_steps
        T = 1.0 / self.rate_hz
        return max(self.scene_steps, math.ceil(T / (STABLE_MARGIN * self.h_stable(side))))

    @cache
    def _program(self, side: int, chip_name: str, steps: int) -> Program:
        chip = load_chip(chip_name)
        return program(self.template(side), chip.formats, 1.0 / (self.rate_hz * steps), self.scene.integrator)

    def model(self, side: int, chip_name: str = "falcon-fpga", h_policy: str = "stable",
              threads: str = "auto") -> ChipDeformationModel:
        """The fixed-point model of the side x side net at ``h_policy``'s steps per tick: what the
        host emulator runs for one tick of that net (``threads`` as ``ChipDeformationModel``'s)."""
        t = self.template(side)
        return ChipDeformationModel(self._program(side, chip_name, self.steps(side, h_policy)), t.rest, "fixed", t.faces,
                                    threads=threads)

    def point(self, side: int, chip_name: str, h_policy: str = "stable", readback: str = "state") -> NetPoint:
        """Timing of one tick on the side x side net (one contact cell)."""
        chip = load_chip(chip_name)
        ma = digital_microarch(chip)
        k = self.steps(side, h_policy)
        prog = self._program(side, chip_name, k)
        name = f"{chip.name} {side}x{side}"
        timing = chip_timing(prog, ma, k, 1, readback, name, chip.memory)
        plan = tile_plan(prog, ma, chip.memory, chip=name)
        if plan is None:
            return NetPoint(side, prog.h, self.h_stable(side), k, step_cycles(prog, ma).total, timing)
        return NetPoint(side, prog.h, self.h_stable(side), k, round(plan.cycles_per_step), timing, len(plan.tiles))

    def largest(self, chip_name: str, device, host_times, sides, h_policy: str = "stable",
                readback: str = "state") -> NetSizeResult:
        """``haptics.latency.largest_net`` over ``sides`` (rows = cols) for one chip and policy."""
        return largest_net(device, host_times, lambda s: self.point(s, chip_name, h_policy, readback).timing,
                           sides, self.rate_hz)


# ----------------------------------------------------------------------------------- trajectories

def _contact_compliance(sc: Scene, tmpl: Template, prog: Program) -> float:
    """Static displacement per newton (m/N) of a point force on the scene's largest load cell along
    its force: the cell the stylus touches (``contact_vertex``), so the displacement range of a
    haptic program fits what a force on that one cell does, whether the scene's load was a point
    or spread by area. A scene without loads: its program's own ratio u_scale / f_scale."""
    from cnn_array.models.exact import equilibrium
    if not sc.loads:
        return prog.u_scale / prog.f_scale
    ld = _largest_load(sc)
    F = np.zeros((prog.n_layers, prog.n_cells))
    F[:, ld.vertex] = ld.force / np.linalg.norm(ld.force)
    return float(np.abs(equilibrium(tmpl, F)).max()) or prog.u_scale / prog.f_scale


def _largest_load(sc: Scene):
    """The scene's load with the largest force (a point load; for a load spread by area, its
    largest cell; the first on a tie). The scene must have loads."""
    return max(sc.loads, key=lambda ld: float(np.linalg.norm(ld.force)))


def vertex_normals(rest: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) unit outward vertex normals: area-weighted face normals (faces CCW from outside)."""
    P = np.asarray(rest, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    vn = np.zeros_like(P)
    for c in range(3):
        np.add.at(vn, F[:, c], fn)
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    return vn / np.where(norm > 0, norm, 1.0)


def contact_vertex(model: ChipDeformationModel) -> int:
    """Vertex a scripted trajectory touches: the scene's load cell with the largest force (a point
    load's vertex; for a load spread by area, its largest cell; the first on a tie), else the free
    vertex farthest from the fixed cells' centroid (or from the net's centroid when nothing is fixed)."""
    sc = getattr(model, "scene", None)
    if sc is not None and sc.loads:
        return int(_largest_load(sc).vertex)
    P = model.rest_positions()
    fixed = model.prog.fixed
    ref = P[fixed].mean(axis=0) if fixed.any() else P.mean(axis=0)
    d = np.where(fixed, -np.inf, np.linalg.norm(P - ref, axis=1))
    return int(np.argmax(d))


def scene_trajectory(model: ChipDeformationModel, kind: str, vertex: int | None = None) -> ProfileTrajectory:
    """A push / pull / drag script at ``vertex`` (default ``contact_vertex``) along its outward normal n:

    - push: start 2 mm outside along n, ramp 6 mm inward (4 mm deep) in 0.2 s, hold 0.3 s;
    - pull: start on the vertex, ramp 6 mm outward in 0.25 s, hold 0.25 s;
    - drag: start on the vertex, ramp 5 mm along a tangent in 0.25 s, hold 0.25 s.
    """
    if model.faces is None:
        raise ValueError("scene_trajectory: the model has no faces, so no surface normal; give a trajectory file")
    i = contact_vertex(model) if vertex is None else int(vertex)
    P = model.rest_positions()[i]
    n = vertex_normals(model.rest_positions(), model.faces)[i]
    if kind == "push":
        return ProfileTrajectory("push", P + 0.002 * n, -n, (Segment("ramp", 0.2, 0.006), Segment("hold", 0.3)))
    if kind == "pull":
        return ProfileTrajectory("pull", P, n, (Segment("ramp", 0.25, 0.006), Segment("hold", 0.25)))
    if kind == "drag":
        axis = np.eye(3)[int(np.argmin(np.abs(n)))]
        tangent = axis - (axis @ n) * n
        return ProfileTrajectory("drag", P, tangent, (Segment("ramp", 0.25, 0.005), Segment("hold", 0.25)))
    raise ValueError(f"scene_trajectory: kind must be push, pull or drag, got {kind!r}")


# ------------------------------------------------------------------------ model-side coupling check

def coupling_growth(model: ChipDeformationModel, vertex: int, k_c: float, b_c: float, dt: float,
                    ticks: int = 400, seed: int = 0) -> float:
    """Growth factor per tick of the held virtual coupling on ``vertex`` with the stylus held still.

    The loop computes ``F = k_c (x_s - x_cell) + b_c (v_s - v_cell)`` once per tick and holds it over
    the tick's chip steps; with a still stylus a perturbation z = (u, w) of the net obeys a linear
    tick map (the float discrete model, same folded coefficients and h, force -k_c u_c - b_c v_c).
    Power iteration on that map (``ticks`` ticks from a seeded random start, renormalised each
    tick) estimates its spectral radius: > 1 means the coupling drives the model unstable whatever
    the device does (Colgate's bound covers the device side only).
    """
    fl = levels.get("float")
    steps = model.steps_for(dt)
    rng = np.random.default_rng(seed)
    shape = (model.prog.n_layers, model.prog.n_cells)
    st = fl.initial(program_problem(model.prog), rng.standard_normal(shape), rng.standard_normal(shape))
    x, w = st.x, st.w
    x[:, model.prog.fixed] = 0.0
    w[:, model.prog.fixed] = 0.0
    logs = np.zeros(ticks)
    h = model.h
    for k in range(ticks):
        nrm = math.sqrt(float(np.vdot(x, x) + np.vdot(w, w)))
        x /= nrm
        w /= nrm
        fl.advance(st, steps, Loads.held([vertex], -k_c * x[:, vertex] - b_c * w[:, vertex] / h))
        logs[k] = math.log(math.sqrt(float(np.vdot(x, x) + np.vdot(w, w))))
    return float(math.exp(logs[ticks // 2:].mean()))


def largest_stable_coupling(model: ChipDeformationModel, vertex: int, dt: float, b_c: float = 0.0,
                            k_max: float = 1e4, rel_tol: float = 0.05) -> float:
    """Largest coupling stiffness (N/m) whose held coupling on ``vertex`` keeps the model stable
    (``coupling_growth`` <= 1), by bisection in log k on (0, k_max]; ``k_max`` if that is stable."""
    if coupling_growth(model, vertex, k_max, b_c, dt) <= 1.0:
        return float(k_max)
    lo, hi = 0.0, float(k_max)
    while lo == 0.0 or hi / lo > 1 + rel_tol:
        mid = hi / 8 if lo == 0.0 else math.sqrt(lo * hi)
        if coupling_growth(model, vertex, mid, b_c, dt) <= 1.0:
            lo = mid
        else:
            hi = mid
        if hi < 1e-9:
            return 0.0
    return lo


def default_stiffness(device: Device, damping: float, period_s: float, k_model: float, vertex: int) -> float:
    """The coupling stiffness ``cnnchip haptics`` uses when none is given (N/m): half the smallest of
    the device's renderable limit, the passive limit at ``period_s`` (Colgate-Schenkel) and the
    model-side stable limit ``k_model`` (``largest_stable_coupling``); refused when one is zero."""
    k_pass = check_passivity(device, 0.0, damping, period_s).max_passive_stiffness_N_per_m
    if not k_pass > 0:
        raise ValueError(f"no passive coupling stiffness exists for {device.name} with --damping {damping} "
                         f"N s/m at {1 / period_s:g} Hz; lower --damping")
    if not k_model > 0:
        raise ValueError(f"the held coupling on cell {vertex} is unstable at any stiffness with --damping "
                         f"{damping} N s/m; lower --damping or give --stiffness")
    return 0.5 * min(device.max_stiffness_N_per_m, k_pass, k_model)
