"""Versions recorded in every result file: this package, Python and the numerical libraries; and,
beside every timing, the host it was measured on."""
from __future__ import annotations

import os
import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from cnn_array import __version__

__all__ = ["host", "host_line", "versions"]

_LIBS = ("numpy", "numba", "scipy", "h5py", "pyyaml")


def versions() -> dict[str, str]:
    """Mapping of component name to version string."""
    out = {"cnnchip": __version__, "python": platform.python_version()}
    for lib in _LIBS:
        try:
            out[lib] = version(lib)
        except PackageNotFoundError:
            out[lib] = "absent"
    return out


def host() -> dict[str, object]:
    """The machine a timing ran on: architecture, logical CPUs, and on Linux the CPU's vendor,
    model name, family and model numbers, whether it runs under a hypervisor, and the cache sizes
    of CPU 0 by level (``/proc/cpuinfo``, ``/sys/devices/system/cpu``). What cannot be read is left
    out. Timings on a shared virtual host move with the CPU behind it (docs/performance.md), so
    every bench file carries this."""
    out: dict[str, object] = {"machine": platform.machine(), "cpus": os.cpu_count() or 0}
    try:
        block = Path("/proc/cpuinfo").read_text().split("\n\n")[0]
    except OSError:
        return out
    info = dict(line.split(":", 1) for line in block.splitlines() if ":" in line)
    info = {k.strip(): v.strip() for k, v in info.items()}
    for key, name in (("vendor_id", "vendor"), ("model name", "model_name")):
        if key in info:
            out[name] = info[key]
    for key, name in (("cpu family", "cpu_family"), ("model", "cpu_model")):
        if info.get(key, "").isdigit():
            out[name] = int(info[key])
    if "flags" in info:
        out["hypervisor"] = "hypervisor" in info["flags"].split()
    caches = {}
    for d in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        try:
            level, kind, size = ((d / f).read_text().strip() for f in ("level", "type", "size"))
        except OSError:
            continue
        caches[f"L{level}{ {'Data': 'd', 'Instruction': 'i'}.get(kind, '') }"] = size
    if caches:
        out["caches"] = caches
    return out


def host_line(h: dict[str, object] | None = None) -> str:
    """``host()`` in one line, for the head of a printed report."""
    h = host() if h is None else h
    cpu = h.get("model_name", h["machine"])
    fam = f" (family {h['cpu_family']} model {h['cpu_model']})" if "cpu_family" in h and "cpu_model" in h else ""
    vm = ", virtual" if h.get("hypervisor") else ""
    caches = ", ".join(f"{k} {v}" for k, v in dict(h.get("caches", {})).items() if k[1] in "23")
    return f"{cpu}{fam}, {h['cpus']} logical CPUs{vm}" + (f", {caches}" if caches else "")
