"""The calibration grid of the resource model: RTL configurations synthesized with Yosys.

Each point is a small plane scene (rows x cols grid, L = dim layers, second order navier) on a chip
derived from falcon-fpga with its own word lengths, rounding and overflow modes, PEs and multipliers,
so the grid spans word lengths 8-24, K = 1-9, P = 1-4, six rounding and two overflow modes and
memories from distributed to block RAM; and the shipped Fig. 3 and Fig. 4 programs on falcon-fpga
(:data:`SCENES`), the configurations users synthesize. :func:`synthesize_point` synthesizes one point (cached by
the configuration, the RTL sources and the tool version, so a rerun resumes); the benchmark
``cnnchip bench synth`` runs them all and compares :mod:`cnn_array.resources` with them.

Public API: :data:`GRID`, :data:`SCENES`, :data:`POINTS`, :func:`point_files`, :func:`point_case`, :func:`point_inputs`,
:func:`synthesize_point`, :func:`cache_dir`.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import yaml

from cnn_array.rtl_verify import RTL_DIR, RTL_SOURCES, RtlCase, case_from_scene
from cnn_array.synth import COUNTING
from templates.atomic import write_text_atomic

__all__ = ["cache_dir", "GRID", "point_case", "point_files", "point_inputs", "POINTS", "SCENES", "synthesize_point"]

#: name -> (rows, cols, layers, P, K, state, coef, velocity, acc_bits, rounding, overflow, noise shaping)
GRID = {
    "g01-4x4x2-p2k3-s18": (4, 4, 2, 2, 3, "s18.14", "s18.16", "s18.22", 48, "half_even", "saturate", "none"),
    "g02-4x4x2-p1k3-s12": (4, 4, 2, 1, 3, "s12.8", "s12.10", "s12.12", 32, "half_up", "saturate", "none"),
    "g03-6x6x2-p2k9-s8": (6, 6, 2, 2, 9, "s8.4", "s8.6", "s8.6", 24, "floor", "wrap", "none"),
    "g04-6x6x3-p3k4-s16": (6, 6, 3, 3, 4, "s16.12", "s16.14", "s16.18", 40, "half_even", "saturate", "none"),
    "g05-8x8x2-p2k2-s24": (8, 8, 2, 2, 2, "s24.18", "s24.20", "s24.26", 56, "toward_zero", "wrap", "none"),
    "g06-12x12x2-p2k3-s18": (12, 12, 2, 2, 3, "s18.14", "s18.16", "s18.22", 48, "half_even", "saturate", "none"),
    "g07-12x12x2-p4k9-s18": (12, 12, 2, 4, 9, "s18.14", "s18.16", "s18.22", 48, "half_away", "saturate", "none"),
    "g08-8x8x3-p2k6-s14": (8, 8, 3, 2, 6, "s14.10", "s14.12", "s14.16", 36, "half_up", "saturate", "none"),
    "g09-10x10x2-p2k3-s20-ef": (10, 10, 2, 2, 3, "s20.16", "s20.18", "s20.24", 52, "half_even", "saturate",
                                "error_feedback"),
    "g10-6x6x2-p2k3-s10": (6, 6, 2, 2, 3, "s10.6", "s10.8", "s10.10", 28, "half_zero", "wrap", "none"),
    "g11-16x16x2-p2k3-s18": (16, 16, 2, 2, 3, "s18.14", "s18.16", "s18.22", 48, "half_even", "saturate", "none"),
    "g12-4x4x2-p2k1-s18": (4, 4, 2, 2, 1, "s18.14", "s18.16", "s18.22", 48, "half_even", "saturate", "none"),
    "g13-20x20x3-p4k9-s18": (20, 20, 3, 4, 9, "s18.14", "s18.16", "s18.22", 48, "half_even", "saturate", "none"),
}
#: shipped scenes on shipped chips: name -> (scene, chip); their programs are what users synthesize
SCENES = {
    "s01-fig3-ellipsoid-falcon": ("fig3-ellipsoid", "falcon-fpga"),
    "s02-fig4-shoe-falcon": ("fig4-shoe", "falcon-fpga"),
}
POINTS = (*GRID, *SCENES)


def cache_dir() -> Path:
    """Where synthesized points are kept between runs (a rerun resumes)."""
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "cnnchip" / "synth-grid"


def point_files(name: str) -> tuple[str, str]:
    """The scene and chip YAML texts of grid point ``name``."""
    rows, cols, L, P, K, st, cf, vel, acc, rnd, ovf, shaping = GRID[name]
    chip = {"name": f"grid-{name}", "kind": "digital", "description": f"calibration point {name}",
            "arithmetic": {"state": st, "coef": cf, "velocity": vel, "acc_bits": acc, "rounding": rnd,
                           "overflow": ovf, "coef_rounding": "half_even", "acc_overflow": "saturate",
                           **({"noise_shaping": shaping} if shaping != "none" else {})},
            "microarch": {"clock_hz": 2.0e8, "pes": P, "multipliers_per_pe": K, "template_words_per_cycle": K,
                          "pipeline_depth": 5 + (K - 1).bit_length() + 1, "barrier_cycles": 4,
                          "halo_words_per_cycle": 2, "bus": {"latency_cycles": 200, "words_per_cycle": 0.5}}}
    scene = {"name": f"grid-{name}", "description": "resource-model calibration point",
             "mesh": {"generator": "plane", "rows": rows, "cols": cols, "size": [0.05, 0.05], "dim": L},
             "material": {"E": 1.0e4, "nu": 0.3, "thickness": 2.0e-3, "areal_density": 2.0, "damping": 40.0},
             "operator": "navier", "fixed": {"rows": [0]},
             "loads": [{"vertex": rows * cols - 1, "force": [0.0, 0.2, 0.05][:L],
                        "profile": {"kind": "ramp", "t_ramp": 0.002}}],
             "chip": f"grid-{name}", "integrator": "symplectic_euler", "dt": 2.0e-4, "duration": 0.004,
             "model": "fixed", "outputs": ["u", "v"]}
    return yaml.safe_dump(scene, sort_keys=False), yaml.safe_dump(chip, sort_keys=False)


def point_case(name: str) -> RtlCase:
    """The RTL case of grid point ``name`` (a :data:`GRID` or :data:`SCENES` name)."""
    if name in SCENES:
        return case_from_scene(SCENES[name][0], 1, chip=SCENES[name][1])
    scene, chip = point_files(name)
    with tempfile.TemporaryDirectory() as tmp:
        sp, cp = Path(tmp) / f"{name}.yaml", Path(tmp) / f"grid-{name}.yaml"
        sp.write_text(scene)
        cp.write_text(chip)
        return case_from_scene(str(sp), 1, chip=str(cp))


def point_inputs(name: str) -> tuple[dict[str, int], dict]:
    """The RTL parameters of grid point ``name`` and its program shape (the resource model's
    inputs, :func:`cnn_array.resources.estimate`)."""
    from cnn_array.resources import program_shape
    from cnn_array.rtl_verify import case_params
    case = point_case(name)
    params = case_params(case)
    return params, program_shape(case, params)


def _key(name: str, target: str) -> str:
    h = hashlib.sha256(repr((GRID.get(name) or SCENES[name], target)).encode())
    for s in (*RTL_SOURCES, "cnn_fixed.vh"):
        h.update((RTL_DIR / s).read_bytes())
    h.update(f"counting {COUNTING}".encode())                        # how the resources are counted
    return h.hexdigest()[:16]


def synthesize_point(name: str, target: str = "ecp5", work: Path | None = None) -> dict:
    """Synthesize grid point ``name`` (or return the cached result): its RTL parameters, the
    resources per module and in total, the synthesis time. Raises ValueError if a tool fails."""
    from cnn_array.synth import synthesize
    path = cache_dir() / f"{name}-{target}-{_key(name, target)}.json"
    if path.is_file():
        return json.loads(path.read_text())
    case = point_case(name)
    with tempfile.TemporaryDirectory() as tmp:
        res = synthesize(case, target, work or Path(tmp) / name)
    doc = {"name": name, "target": target, "params": res.params, "total": res.total, "modules": res.modules,
           "instances": res.instances, "seconds": res.seconds, "memories": res.memories}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return doc
