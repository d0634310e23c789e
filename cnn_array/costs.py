"""What a chip costs on a scene, as flat keys: energy, latency and FPGA resources.

- ``energy.*``: per step, per haptic tick, power at 1 kHz and by action (``cnn_array.energy``,
  the cycle model's counts priced by the chip's technology table); absent for a chip without an
  energy section;
- ``latency.step_s`` (one chip step, closed-form cycles / clock) and ``latency.tick_s`` (a 1 ms
  haptic tick: force words in, the tick's steps, read-back of every live cell), s;
- ``resources.*``: lut, ff, carry, dsp, bram_blocks, bram_bits, lutram of the RTL for this program
  on an ECP5 (``cnn_array.resources``, the fitted model of the synthesis results); absent (with a
  note) where the RTL does not support the program.

The word-length search and the quantization study rank chips by these keys (``OBJECTIVES``).
"""
from __future__ import annotations

from cnn_array.chips import Chip
from cnn_array.scene import Scene

__all__ = ["chip_costs", "OBJECTIVES"]

#: objective name -> the cost key it minimises
OBJECTIVES = {"energy": "energy.per_tick_j", "luts": "resources.lut", "dsp": "resources.dsp",
              "bram": "resources.bram_blocks", "latency": "latency.tick_s"}


def chip_costs(sc: Scene, chip: Chip, energy_steps: int = 50, problem=None, counts: str = "closed_form",
               image_steps: int | None = None) -> dict:
    """Cost keys of ``sc`` on the digital ``chip`` (module docstring); ``notes`` lists what is
    absent and why. ``energy_steps``: cycle-model steps whose mean counts are priced;
    ``problem``: the scene's problem on ``chip`` if already built; ``counts``: where the energy's
    action counts come from (``energy.problem_energy``): the closed form by default, so a sweep
    over arithmetics compiles nothing per point; ``image_steps``: the steps of one image-template run
    (default: the scene's)."""
    from cnn_array.energy import problem_energy, tick_latency
    from cnn_array.microarch import bus_cycles, step_cycles
    from cnn_array.problem import run_steps, scene_problem
    from cnn_array.resources import estimate, program_shape
    from cnn_array.rtl_verify import case_from_problem, case_params
    if chip.kind != "digital" or chip.microarch is None:
        return {"notes": [f"chip {chip.name} is not a digital chip with a microarch section: no costs"]}
    problem = problem or scene_problem(sc, chip)
    prog, ma = problem.program, chip.microarch
    out: dict = {"notes": []}
    step_s = step_cycles(prog, ma).total / ma.clock_hz
    out["latency.step_s"] = step_s
    if prog.kind == "second_order":
        out["latency.tick_s"] = tick_latency(problem, chip)
    else:                                   # an image template: a tick is one whole run
        n = run_steps(sc) if image_steps is None else int(image_steps)
        out["latency.tick_s"] = step_s * n + 2 * bus_cycles(ma, prog.n_cells) / ma.clock_hz
    if chip.energy is not None:
        rep = problem_energy(problem, chip, energy_steps, counts)
        out.update({k: v for k, v in rep.as_dict().items() if not k.startswith("energy.per_tick.")})
    else:
        out["notes"].append(f"chip {chip.name} has no energy section: no energy keys")
    try:
        case = case_from_problem(problem, ma, 1, f"{sc.name} on {chip.name}")
        params = case_params(case)
        out.update({f"resources.{k}": v for k, v in estimate(params, program_shape(case, params)).items()})
    except ValueError as exc:
        out["notes"].append(f"resources: {str(exc).splitlines()[0]}")
    return out
