"""``cnnchip bench [NAME ...] [--json FILE] [--quick]``: run the benchmarks in ``bench/``."""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import platform
import sys
from pathlib import Path

from cnn_array.provenance import host, host_line, versions
from templates.atomic import write_text_atomic

__all__ = ["add_parser", "available", "BENCH_DIR", "PACKAGE", "run"]

#: The benchmarks live in the source checkout (``bench/``), not in the installed package.
BENCH_DIR = Path(__file__).resolve().parents[2] / "bench"
PACKAGE = "_cnnchip_bench"          # the private name they are imported under


def _package() -> None:
    """Import ``bench/`` of the checkout as the package ``_cnnchip_bench`` (once)."""
    if PACKAGE in sys.modules:
        return
    init = BENCH_DIR / "__init__.py"
    if not init.is_file():
        raise ValueError(f"no benchmarks at {BENCH_DIR}: they live in the source checkout's bench/ folder and are "
                         "not installed; run cnnchip bench from a checkout installed with pip install -e .")
    spec = importlib.util.spec_from_file_location(PACKAGE, init, submodule_search_locations=[str(BENCH_DIR)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = mod
    spec.loader.exec_module(mod)


def available() -> dict[str, str]:
    """Benchmark name -> module name, for every ``bench/bench_<name>.py``."""
    return {p.stem[len("bench_"):]: f"{PACKAGE}.{p.stem}" for p in sorted(BENCH_DIR.glob("bench_*.py"))}


def add_parser(sub: argparse._SubParsersAction, name: str, summary: str) -> None:
    p = sub.add_parser(name, help=summary)
    p.add_argument("names", nargs="*", metavar="NAME", help=f"benchmarks to run (default: all): {', '.join(available())}")
    p.add_argument("--json", metavar="FILE", help="also write every figure as flat dotted keys to FILE")
    p.add_argument("--quick", action="store_true", help="smaller sizes and fewer repeats (smoke test)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from threadpoolctl import threadpool_limits
    table = available()
    names = args.names or list(table)
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ValueError(f"unknown benchmark {unknown[0]!r}; choose from: {', '.join(table)}")
    figures: dict[str, object] = {}
    _package()
    machine = host()
    print(f"host: {host_line(machine)}", flush=True)
    for name in names:
        mod = importlib.import_module(table[name])
        print(f"[{name}]", flush=True)
        # numpy's BLAS on one thread: OpenBLAS's workers spin for about 0.1 s after each call and
        # took the second core from the kernels timed next (docs/performance.md, "What the array
        # bench's slow phases were"); the array bench's DGEMM peak is one core's for the same reason
        with threadpool_limits(limits=1, user_api="blas"):
            res = mod.run(quick=args.quick)
        for line in res.lines:
            print(line, flush=True)
        figures.update(res.figures)
    if args.json:
        doc = {"versions": versions(), "machine": platform.processor() or platform.machine(), "host": machine,
               **figures}
        write_text_atomic(args.json, json.dumps(doc, indent=2, sort_keys=True) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0
