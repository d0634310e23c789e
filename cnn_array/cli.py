"""The ``cnnchip`` command line: one subcommand module each under ``cnn_array.commands``.

Only the chosen subcommand's module is imported (``cnnchip --help`` imports none of them), so help
and one-line user errors come back at once. User mistakes (bad files, bad values) surface as
``ValueError`` / ``OSError`` with a one-line message naming what, where and how to fix; the CLI
prints that line and exits 2. ``--debug`` shows the traceback instead.
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from pathlib import Path

from cnn_array import __version__

__all__ = ["build_parser", "COMMANDS", "main"]

# subcommand -> (module under cnn_array.commands with add_parser(sub, name, summary) and a handler, summary)
COMMANDS = {
    "run": ("run", "run a scene (default: the embedded Fig. 3 ellipsoid) and write its results"),
    "templates": ("templates_cmd", "build a template file from a mesh or generator, or summarise one"),
    "export": ("export", "quantize a template for a chip and export memory images, C header, manifest"),
    "study": ("study", "quantization, stability and precision studies (resumable sweeps, local or Dask) and the "
              "word-length search"),
    "report": ("report", "regenerate a study report from its stored points"),
    "haptics": ("haptics_cmd", "1 kHz servo loop around the chip model; latency report against the 1 ms budget"),
    "verify-rtl": ("verify_rtl", "build the Verilog reference design, run it on a scene and compare every state "
                   "word and cycle count with the cycle model"),
    "synth": ("synth", "synthesize the RTL for a scene on a chip with Yosys (and nextpnr): LUTs, FFs, DSPs, "
              "block RAM per module, Fmax"),
    "energy": ("energy_cmd", "energy per step and per haptic tick, and the power at 1 kHz, by action and module "
               "(cited per-action energies x the cycle model's counts)"),
    "reproduce": ("reproduce_cmd", "the paper's Fig. 3 and Fig. 4 with its operator, navier, elastic and mass-spring "
                  "against a refined reference, and its claims measured"),
    "bench": ("bench_cmd", "run benchmarks side by side with their baselines; print ratios"),
}


def _default_numba_cache() -> None:
    """Point numba's cache somewhere that survives between runs unless the user chose a place."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
        os.environ["NUMBA_CACHE_DIR"] = str(base / "cnnchip" / "numba")


#: glibc ``mallopt`` parameters: blocks up to 32 MB come from the heap, which is trimmed only
#: above 256 MB of free memory at its top (M_MMAP_THRESHOLD = -3, M_TRIM_THRESHOLD = -1)
_MALLOPT = ((-3, 32 << 20), (-1, 256 << 20))


def _keep_freed_memory() -> None:
    """glibc: keep freed blocks in this process's heap so that a run's next buffers reuse pages
    instead of faulting fresh ones in. With glibc's defaults, blocks above its moving mmap
    threshold go back to the kernel when freed: EDGE on a 256 x 256 image through
    ``run_template`` took 874 minor page faults per run (of its 6.6-8 ms), and 128 with this
    (docs/performance.md, "Page faults in a short run"). Done only for ``cnnchip`` processes (a
    library user sets ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_``), and skipped when
    the user set either."""
    if not sys.platform.startswith("linux") or {"MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"} & os.environ.keys():
        return
    import ctypes
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):        # not glibc
        return
    for param, value in _MALLOPT:
        mallopt(param, value)


def _chosen(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (the first argument that is not an option), if any."""
    for a in argv:
        if not a.startswith("-"):
            return a if a in COMMANDS else None
    return None


#: what counts as a (negative) number rather than an option: -1, -.5, -1e-4 (argparse knows only the first two)
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors in the CLI's one-line form (no usage block), exit 2."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _numbers_may_be_negative(parser: argparse.ArgumentParser) -> None:
    """Let ``--dt -1e-4`` reach the option's own check instead of being taken for an option."""
    parser._negative_number_matcher = _NEGATIVE_NUMBER
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for p in action.choices.values():
                _numbers_may_be_negative(p)


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, a Ctrl-C (numba can wrap it during a compile)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: every subcommand listed; ``command``'s in full (every one for None,
    none for "": the overview ``cnnchip --help`` shows)."""
    parser = OneLineParser(
        prog="cnnchip",
        description="Emulate cellular-neural-network chips running soft-object deformation "
        "templates, and measure precision and latency against a 1 kHz haptic loop.",
    )
    parser.add_argument("--version", action="version", version=f"cnnchip {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, (module, summary) in COMMANDS.items():
        if command is None or name == command:
            importlib.import_module(f"cnn_array.commands.{module}").add_parser(sub, name, summary)
        else:
            sub.add_parser(name, help=summary)
    _numbers_may_be_negative(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``cnnchip``; returns the process exit code."""
    _default_numba_cache()
    argv = sys.argv[1:] if argv is None else list(argv)
    command = _chosen(argv)
    parser = build_parser(command or "")
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    _keep_freed_memory()
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:
        # the reader went away (cnnchip run | head -1): the work is done, stop writing quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except BaseException as exc:
        if _interrupted(exc):
            print("cnnchip: interrupted", file=sys.stderr)
            return 130
        if not isinstance(exc, (ValueError, OSError)) or args.debug:
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"cnnchip {args.command}: error: {msg}", file=sys.stderr)
        return 2

