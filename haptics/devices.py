"""PHANToM-class device models: rendering limits, resolutions, delays; force clamping.

Devices are YAML files (``haptics/devices/<name>.yaml``) read through the guarded YAML reader (``templates.yamlio``) and validated:
every figure carries a ``sources`` entry with its basis (``library``, ``datasheet-estimate``,
``assumption``) and a reference. Units are SI (N, N/m, N s/m, m, s, kg).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from haptics.yamlio import load_mapping

__all__ = ["available_devices", "Device", "DEVICE_DIR", "load_device"]

DEVICE_DIR = Path(__file__).parent / "devices"

#: numeric fields of a device file: name -> (what, must be > 0)
_NUMERIC = {
    "max_force_N": "max force, N",
    "max_stiffness_N_per_m": "renderable stiffness, N/m",
    "max_damping_Ns_per_m": "renderable damping, N s/m",
    "workspace_radius_m": "workspace radius, m",
    "encoder_resolution_m": "encoder resolution, m",
    "transport_latency_s": "one-way transport latency, s",
    "read_s": "device read time, s",
    "write_s": "device write time, s",
    "physical_damping_Ns_per_m": "device physical damping, N s/m",
    "apparent_mass_kg": "apparent mass at the tip, kg",
}
_BASES = ("library", "datasheet-estimate", "assumption")


@dataclass(frozen=True)
class Device:
    """A haptic device model (SI units). Build with ``load_device``.

    ``force_resolution_N`` is the force-output LSB per axis (from ``dac_bits`` over +-max force, or
    given directly). ``sources`` maps each figure to ``{"basis": ..., "ref": ...}``.
    """

    name: str
    max_force_N: float
    max_stiffness_N_per_m: float
    max_damping_Ns_per_m: float
    workspace_radius_m: float
    encoder_resolution_m: float
    force_resolution_N: float
    transport_latency_s: float
    read_s: float
    write_s: float
    physical_damping_Ns_per_m: float
    apparent_mass_kg: float
    sources: dict = field(default_factory=dict, compare=False)

    def clamp(self, force: np.ndarray) -> tuple[np.ndarray, np.ndarray | bool]:
        """Clamp force vector(s) to the device and quantize them to the force-output resolution.

        ``force`` is (3,) or (m, 3), N. Each vector whose norm exceeds ``max_force_N`` is scaled down
        to that norm (direction kept); then each component is quantized toward zero to a multiple of
        ``force_resolution_N`` (so quantizing never raises the norm). Non-finite vectors become zero.
        Returns ``(clamped, was_clamped)``: same shape as ``force``, and a bool (or (m,) bools) that
        is True where the norm limit was hit or the input was not finite. The output norm is always
        <= ``max_force_N``.
        """
        f = np.asarray(force, dtype=float)
        single = f.ndim == 1
        if single and f.shape == (3,):
            return self._clamp_one(f)
        q, was = _clamp_rows(np.ascontiguousarray(f.reshape(-1, 3)), self.max_force_N, self.force_resolution_N)
        return (q[0], bool(was[0])) if single else (q, was)

    def _clamp_one(self, f: np.ndarray, sign: float = 1.0) -> tuple[np.ndarray, bool]:
        """``clamp`` of ``sign`` x one (3,) vector, in one compiled call (the per-tick path)."""
        return _clamp_vector(np.ascontiguousarray(f, dtype=np.float64), float(sign), self.max_force_N,
                             self.force_resolution_N)

    def reaction(self, f_cell: np.ndarray) -> tuple[np.ndarray, bool]:
        """What the user feels for the coupling force ``f_cell`` ((3,) N) on the contact cell:
        ``clamp(-f_cell)`` (same floats), without the temporary -f_cell."""
        return self._clamp_one(f_cell, -1.0)

    def quantize_position(self, pos: np.ndarray) -> np.ndarray:
        """Round position(s) (m) to the nearest multiple of the encoder resolution on each axis.

        A Cartesian approximation: the real encoders sit on the joints.
        """
        r = self.encoder_resolution_m
        return np.rint(np.asarray(pos, dtype=float) * (1.0 / r)) * r

    def outside_workspace(self, pos: np.ndarray, center: np.ndarray) -> np.ndarray:
        """Boolean mask of positions (m, (3,) or (k, 3)) farther than the workspace radius from ``center``."""
        d = np.asarray(pos, dtype=float) - np.asarray(center, dtype=float)
        return np.linalg.norm(d, axis=-1) > self.workspace_radius_m


@njit(cache=True)
def _clamp_vector(f, sign, fmax, res):
    """(q, clamped) of ``Device.clamp`` for the one vector sign x f (3,): scaled to norm fmax if
    above it, each component truncated toward zero to a multiple of res, one LSB more toward zero
    on every non-zero axis if rounding left it an ulp above; a non-finite vector gives zeros, True."""
    fx, fy, fz = sign * f[0], sign * f[1], sign * f[2]
    q = np.zeros(3)
    if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
        return q, True
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    over = norm > fmax
    if over:
        s = fmax / norm
        fx, fy, fz = fx * s, fy * s, fz * s
    qx, qy, qz = np.trunc(fx / res) * res, np.trunc(fy / res) * res, np.trunc(fz / res) * res
    if qx * qx + qy * qy + qz * qz > fmax * fmax:
        qx -= math.copysign(res, qx) if qx else 0.0
        qy -= math.copysign(res, qy) if qy else 0.0
        qz -= math.copysign(res, qz) if qz else 0.0
    q[0], q[1], q[2] = qx, qy, qz
    return q, over


@njit(cache=True)
def _clamp_rows(rows, fmax, res):
    """``_clamp_vector`` of every row of ``rows`` (m, 3): (q (m, 3), clamped (m,))."""
    q = np.empty_like(rows)
    was = np.empty(rows.shape[0], np.bool_)
    for i in range(rows.shape[0]):
        q[i], was[i] = _clamp_vector(rows[i], 1.0, fmax, res)
    return q, was


def available_devices() -> list[str]:
    """Names of the shipped device files (``load_device`` accepts each)."""
    return sorted(p.stem for p in DEVICE_DIR.glob("*.yaml"))


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ValueError(f"load_device: no device file {p}; shipped devices: {', '.join(available_devices())}")
        return p
    key = str(name_or_path).strip().lower().replace(" ", "_").replace(".", "_").replace("-", "_")
    key = key.removeprefix("phantom_")
    cand = DEVICE_DIR / f"{key}.yaml"
    if not cand.is_file():
        raise ValueError(f"load_device: unknown device {name_or_path!r}; expected one of "
                         f"{', '.join(available_devices())} or a path to a .yaml file")
    return cand


def load_device(name_or_path: str | Path) -> Device:
    """Load and validate a device: a shipped name (``omni``, ``touch``, ``desktop``, ``premium_1_5``;
    case, spaces and a ``PHANTOM`` prefix are ignored) or a path to a YAML file.

    Raises ``ValueError`` with one line naming the file, the field and what was expected.
    """
    path = _resolve(name_or_path)
    data = load_mapping(path, "a mapping of device fields")

    def bad(fld: str, expected: str, got: object) -> ValueError:
        return ValueError(f"{path}: field '{fld}': expected {expected}, got {got!r}")

    allowed = set(_NUMERIC) | {"name", "dac_bits", "force_resolution_N", "sources"}
    extra = sorted(set(data) - allowed)
    if extra:
        raise bad(extra[0], f"one of {', '.join(sorted(allowed))}", "unknown field")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise bad("name", "a non-empty string", name)
    values: dict[str, float] = {}
    for fld, what in _NUMERIC.items():
        val = data.get(fld)
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) or val <= 0:
            raise bad(fld, f"a finite number > 0 ({what})", val)
        values[fld] = float(val)
    has_bits, has_res = "dac_bits" in data, "force_resolution_N" in data
    if has_bits == has_res:
        raise bad("dac_bits", "exactly one of 'dac_bits' (integer 1..32) or 'force_resolution_N' (N > 0)",
                  "both" if has_bits else "neither")
    if has_bits:
        bits = data["dac_bits"]
        if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 32:
            raise bad("dac_bits", "an integer 1..32", bits)
        res_field, res = "dac_bits", 2.0 * values["max_force_N"] / 2 ** bits
    else:
        res = data["force_resolution_N"]
        if isinstance(res, bool) or not isinstance(res, (int, float)) or not 0 < res < values["max_force_N"]:
            raise bad("force_resolution_N", "a number in (0, max_force_N) N", res)
        res_field, res = "force_resolution_N", float(res)
    sources = data.get("sources")
    if not isinstance(sources, dict):
        raise bad("sources", "a mapping from each figure to {basis, ref}", sources)
    for fld in [*_NUMERIC, res_field]:
        entry = sources.get(fld)
        if not isinstance(entry, dict) or entry.get("basis") not in _BASES or not isinstance(entry.get("ref"), str):
            raise bad(f"sources.{fld}", f"{{basis: {' | '.join(_BASES)}, ref: <text>}}", entry)
    return Device(name=name.strip(), force_resolution_N=res, sources=sources, **values)
