"""``cnnchip study quantization|stability|precision``: run a study as a resumable sweep and write its report."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cnn_array.studies.sweep import EXECUTORS

__all__ = ["add_parser", "run_precision", "run_quantization", "run_stability"]


def _executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local process pool (default) or dask.distributed")
    p.add_argument("--scheduler", metavar="ADDR", help="with --executor dask: scheduler address (default: a "
                   "LocalCluster of --workers processes)")
    p.add_argument("--workers", type=int, default=2, metavar="N", help="worker processes (default 2)")


def add_parser(sub: argparse._SubParsersAction, name: str, summary: str) -> None:
    p = sub.add_parser(name, help=summary)
    kinds = p.add_subparsers(dest="study", metavar="STUDY", required=True)
    q = kinds.add_parser("quantization", help="sweep word widths, rounding, h, integrators and chips on a scene")
    q.add_argument("scene", nargs="?", help="scene name or YAML (default: the grid's, else fig3-ellipsoid)")
    q.add_argument("--grid", metavar="GRID.yaml",
                   help="sweep grid (default: cnn_array/studies/grids/quantization.yaml)")
    q.add_argument("--out", required=True, metavar="DIR", help="output folder (points/, report.md, results.*)")
    _executor_args(q)
    q.set_defaults(func=run_quantization)
    s = kinds.add_parser("stability", help="stiff and extreme cases: predicted against observed stability")
    s.add_argument("--suite", metavar="SUITE.yaml", help="case suite (default: cnn_array/studies/grids/stability.yaml)")
    s.add_argument("--out", default="out/stability", metavar="DIR", help="output folder (default: out/stability)")
    _executor_args(s)
    s.set_defaults(func=run_stability)
    r = kinds.add_parser("precision", help="a generated family of nets, materials, steps and chips: the precision "
                         "guard against the measured static error (silent failures counted)")
    r.add_argument("--family", metavar="FAMILY.yaml",
                   help="case family (default: cnn_array/studies/grids/precision.yaml)")
    r.add_argument("--out", default="out/precision", metavar="DIR", help="output folder (default: out/precision)")
    _executor_args(r)
    r.set_defaults(func=run_precision)


def _finish(args: argparse.Namespace, pl: dict, tasks: list, fn, desc: str) -> int:
    from cnn_array.provenance import versions
    from cnn_array.studies.report import STUDY_FILES, publish
    from cnn_array.studies.sweep import run_sweep
    from templates.atomic import check_result_folder
    out = Path(args.out)
    check_result_folder(out, STUDY_FILES)
    run_sweep(tasks, fn, out, args.executor, args.workers, args.scheduler, versions(), desc)
    for f in publish(out, pl):          # the plan and the report, as one unit
        print(f"  wrote {f}")
    return 0


def _check_args(args: argparse.Namespace) -> None:
    if args.workers < 1:
        raise ValueError(f"--workers {args.workers!r}: give a positive number of worker processes")


def run_quantization(args: argparse.Namespace) -> int:
    _check_args(args)
    from cnn_array.studies import quantization
    pl, tasks = quantization.plan(quantization.load_grid(args.grid), args.scene)
    print(f"quantization study of {pl['scene']['name']}: {len(tasks)} points in {len(pl['sweeps'])} sweeps "
          f"-> {args.out}", file=sys.stderr)
    return _finish(args, pl, tasks, quantization.run_point, "quantization")


def run_stability(args: argparse.Namespace) -> int:
    _check_args(args)
    from cnn_array.studies import stability
    pl, tasks = stability.plan(stability.load_suite(args.suite))
    print(f"stability study: {len(tasks)} cases -> {args.out}", file=sys.stderr)
    return _finish(args, pl, tasks, stability.run_case, "stability")


def run_precision(args: argparse.Namespace) -> int:
    _check_args(args)
    from cnn_array.studies import precision
    pl, tasks = precision.plan(precision.load_family(args.family))
    print(f"precision study: {len(tasks)} cases -> {args.out}", file=sys.stderr)
    return _finish(args, pl, tasks, precision.run_case, "precision")
