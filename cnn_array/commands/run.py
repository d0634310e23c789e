"""``cnnchip run [SCENE] [--model LEVEL] [--chip CHIP] [--out DIR] [--compare]``."""
from __future__ import annotations

import argparse
import math
import sys

__all__ = ["add_parser", "MODELS", "run", "TILED"]

MODELS = ("exact", "float", "fixed", "cycle", "analog", "rtl")     # cnn_array.levels.REGISTRY
TILED = ("fixed", "cycle", "analog")                                 # levels with tiling and halo options


def add_parser(sub: argparse._SubParsersAction, name: str, summary: str) -> None:
    p = sub.add_parser(name, help=summary,
                       description="Run a scene on one model level and write result.h5, summary.json, report.md "
                       "and a PNG. A model that cannot run the scene on its chip is refused in one line (exit 2).")
    p.add_argument("scene", nargs="?", help="scene YAML path or shipped scene name (default: fig3-ellipsoid)")
    p.add_argument("--model", choices=MODELS, help="override the scene's model level")
    p.add_argument("--out", default="out/run", help="output folder (default: out/run)")
    p.add_argument("--compare", action="store_true",
                   help="also run the float discrete and exact models; report error split into parts")
    p.add_argument("--template", help="short form of an image scene: a standard template name")
    p.add_argument("--input", help="with --template: the input image (PNG)")
    p.add_argument("--chip", help="override the scene's chip")
    p.add_argument("--force-unstable", action="store_true", help="run even if dt exceeds the stable bound")
    p.add_argument("--tol", type=float, default=1e-2,
                   help="static error tolerance relative to the largest static displacement: a fixed-point run "
                   "predicted to miss it is refused, and until: steady needs the residual within it (default 1e-2)")
    p.add_argument("--accept-imprecise", action="store_true",
                   help="run a fixed-point program predicted to miss --tol, with a warning instead of a refusal")
    p.add_argument("--yes", action="store_true", help="run even a run estimated above an hour or 4 GiB")
    p.add_argument("--vcd", metavar="FILE", help="with --model cycle: waveform of the first 2 steps (VCD, opens in GTKWave)")
    p.add_argument("--simulator", choices=("verilator", "iverilog"), default="verilator",
                   help="with --model rtl: the HDL simulator (default: verilator)")
    p.add_argument("--halo", type=int, metavar="CELLS",
                   help="tiled runs (fixed, cycle, analog): cells of overlap between tiles; digital: also the steps "
                   "per round (default: the planner's choice; analog: 1 for uncoupled templates, 8 otherwise)")
    p.add_argument("--no-tiling", action="store_true",
                   help="run a net larger than the chip's memories untiled, as on a chip large enough (fixed, cycle); "
                   "refuse an image larger than the analog array")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.tol) and 0 < args.tol < 1):
        raise ValueError(f"--tol {args.tol!r}: expected a relative error between 0 and 1, e.g. 1e-2")
    if args.input and not args.template:
        raise ValueError("--input IMG needs --template NAME (an image scene is a template on an image)")
    if args.template and args.scene:
        raise ValueError(f"give either a SCENE ({args.scene}) or --template NAME --input IMG, not both")
    from cnn_array.scene import image_scene, load_scene
    if args.template:
        if not args.input:
            raise ValueError("--template needs --input IMG (a PNG; black = +1, white = -1)")
        from cnn_array.chips import load_chip
        chip = args.chip or "falcon-fpga"
        sc = image_scene(args.template, args.input, chip=chip,
                         model="analog" if load_chip(chip).kind == "analog" else "fixed")
    else:
        sc = load_scene(args.scene)
    from cnn_array.api import run as run_api
    opts = {"vcd": args.vcd} if args.vcd else {}
    if args.model == "rtl":
        opts["simulator"] = args.simulator
    if args.halo is not None or args.no_tiling:
        if (args.model or sc.model) not in TILED:
            raise ValueError(f"--halo / --no-tiling: the {args.model or sc.model} model does not tile; they apply to "
                             f"--model {', '.join(TILED)}")
        if args.halo is not None:
            opts["halo"] = args.halo
        if args.no_tiling:
            opts["tiling"] = "off"
    res = run_api(sc, args.model, args.chip, args.out, compare=args.compare, force_unstable=args.force_unstable,
                  tol=args.tol, accept_imprecise=args.accept_imprecise, progress=sys.stderr.isatty(), yes=args.yes,
                  announce=lambda say: print(f"cnnchip run: {say}", file=sys.stderr, flush=True), **opts)
    print(f"{sc.name}: {res.model} model, {res.steps} steps in {res.wall_s:.2f} s, "
          f"{res.saturation_events} saturation events")
    t = res.report.get("tiling")
    if t and "border_diff_pixels" in t:
        print(f"  tiled: {t['tiles']} windows of the {t['array'][0]} x {t['array'][1]} array, halo {t['halo']} "
              f"({t['halo_min_achieved']} achieved), {t['bytes_in'] + t['bytes_out']} bytes over the bus, "
              f"{t['latency_s'] * 1e6:.1f} us; tile-border effect {t['border_diff_pixels']} pixels")
    elif t:
        print(f"  tiled: {t['tiles']} tiles, halo {t['halo']} = {t['steps_per_round']} steps per round, "
              f"{t['transfer_words_per_step']:.0f} host words and {t['cycles_per_step']:.0f} cycles per step "
              f"({t['untiled_cycles_per_step']} untiled)")
    for k, v in res.report.get("compare", {}).items():
        print(f"  error {k:<15} max abs {v['max_abs']:.3e}  relative L2 {v['rel_l2']:.3e}")
    if res.stopped:
        print(f"  stopped early: {res.stopped}", file=sys.stderr)
    for w in res.report.get("warnings", []):
        print(f"  warning: {w}", file=sys.stderr)
    for f in res.files:
        print(f"  wrote {f}")
    return 3 if res.stopped or res.steady in ("not reached", "frozen") else 0
