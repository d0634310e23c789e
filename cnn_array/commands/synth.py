"""``cnnchip synth [SCENE] --chip CHIP --target ecp5|ice40|generic [--part NAME] [--pnr] --out DIR``.

Configures the reference RTL for the scene's program on the chip, synthesizes it with Yosys and
reports LUTs, flip-flops, carry cells, DSP blocks and block RAM per module and in total; with
``--pnr`` places and routes it with nextpnr on a part and reports the achieved clock against the
chip YAML's ``microarch.clock_hz``. Writes ``report.md``, ``results.json`` and ``resources.csv``
into DIR (the tool's work files under ``DIR/work``); ``--json F`` writes the flat keys to F too. A
result with place and route is also recorded for the chip (``cnn_array.synth.record_path``), and
``cnnchip run`` quotes it in its summary. Exit 0, 2 on bad input or a missing tool.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path

from cnn_array.provenance import versions
from templates.atomic import write_text_atomic

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction, name: str, summary: str) -> None:
    p = sub.add_parser(name, help=summary)
    p.add_argument("scene", nargs="?", default="fig3-ellipsoid",
                   help="scene YAML path or shipped scene name (default: fig3-ellipsoid); a grid program")
    p.add_argument("--chip", help="digital chip name or YAML (default: the scene's chip)")
    p.add_argument("--target", choices=("ecp5", "ice40", "generic"), default="ecp5",
                   help="Yosys flow: synth_ecp5, synth_ice40, or generic synth to 4-input LUTs (default: ecp5)")
    p.add_argument("--part", help="device for --pnr (LFE5UM-85F, LFE5U-45F, LFE5U-25F, iCE40HX8K; "
                                  "default LFE5UM-85F / iCE40HX8K)")
    p.add_argument("--pnr", action="store_true", help="also place and route with nextpnr and report Fmax")
    p.add_argument("--rows", type=int, help="regenerate the scene's grid mesh to R rows (a smaller configuration)")
    p.add_argument("--cols", type=int, help="... and C columns")
    p.add_argument("--pes", type=int, help="override the chip's PE count P")
    p.add_argument("--multipliers", type=int, help="override the multipliers per PE K")
    p.add_argument("--seed", type=int, default=1, help="nextpnr placement seed (default 1)")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds per tool run (default 1800)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--json", metavar="FILE", help="also write the flat keys to FILE")
    p.set_defaults(func=run)


def _csv(res) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    from cnn_array.synth import RESOURCES
    w.writerow(["module", "instances", *RESOURCES])
    for kind in sorted(res.modules):
        w.writerow([kind, res.instances[kind], *(res.modules[kind][r] for r in RESOURCES)])
    w.writerow(["total", "", *(res.total[r] for r in RESOURCES)])
    return buf.getvalue()


def _report(res, label: str, clock_hz: float, note: str) -> str:
    from cnn_array.synth import PARTS, RESOURCES
    lines = [f"# Synthesis: {label}", "",
             f"Target `{res.target}`, {res.tool}, {res.seconds:.0f} s. RTL parameters: "
             + ", ".join(f"{k}={v}" for k, v in res.params.items() if k not in ("STEPS", "NFT")) + ".", "",
             "| module | instances | " + " | ".join(RESOURCES) + " |",
             "|---|---:|" + "---:|" * len(RESOURCES)]
    if note:
        lines[3:3] = [f"Note: {note}.", ""]
    for kind in sorted(res.modules):
        lines.append(f"| {kind} | {res.instances[kind]} | " + " | ".join(str(res.modules[kind][r]) for r in RESOURCES) + " |")
    lines.append("| **total** | | " + " | ".join(f"**{res.total[r]}**" for r in RESOURCES) + " |")
    lines += ["", "`lut`: 4-input LUTs outside carry chains; `carry`: carry cells (ECP5 CCU2C, two LUT4 each; "
              "iCE40 SB_CARRY); `dsp`: hardware multipliers; `bram_blocks`: block RAMs (ECP5 DP16KD 18 kbit, iCE40 "
              "RAM4K, generic: RAM macros); `bram_bits`: bits of the memories mapped to them; `lutram`: distributed "
              "RAM cells (ECP5 TRELLIS_DPR16X4, 64 bits).", ""]
    if res.memories:
        lines += ["Memories in block RAM: " + ", ".join(f"{m['memid'].lstrip(chr(92))} {m['depth']} x {m['width']}"
                                                       for m in res.memories[:12])
                  + (f" and {len(res.memories) - 12} more" if len(res.memories) > 12 else "") + ".", ""]
    if res.pnr is not None and not res.pnr["fits"] and res.pnr["fmax_hz"] is None:
        p = res.pnr
        lines += ["## Place and route", "", f"nextpnr on {p['part']} ({PARTS[p['part']].source}): the design does "
                  f"**not** fit ({p['does_not_fit']}); no Fmax. Choose a larger part with --part.", ""]
    elif res.pnr is not None:
        p = res.pnr
        part = PARTS[p["part"]]
        verdict = ("holds" if p["meets_constraint"] else "does **not** hold")
        lines += ["## Place and route", "",
                  f"nextpnr on {p['part']} ({part.source}), seed {p['seed']}, {p['seconds']:.0f} s: "
                  f"Fmax **{p['fmax_hz'] / 1e6:.1f} MHz**; the chip YAML's clock figure {clock_hz / 1e6:g} MHz "
                  f"{verdict}. The design {'fits' if p['fits'] else 'does **not** fit'} the part.", "",
                  "| resource | used | available |", "|---|---:|---:|"]
        lines += [f"| {k} | {v} | {p['available'][k]} |" for k, v in sorted(p["utilisation"].items())]
        lines.append("")
    else:
        lines += [f"No place and route (add `--pnr` for Fmax); the chip YAML's clock figure is "
                  f"{clock_hz / 1e6:g} MHz, unchecked.", ""]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from cnn_array.rtl_verify import case_from_scene, with_microarch
    from cnn_array.synth import check_options, record_path, synthesize
    for key in ("rows", "cols", "pes", "multipliers"):
        v = getattr(args, key)
        if v is not None and v < 1:
            raise ValueError(f"--{key} {v}: give a positive integer")
    check_options(args.target, args.pnr, args.part)
    from cnn_array.chips import load_chip
    from cnn_array.scene import load_scene
    chip = load_chip(args.chip or load_scene(args.scene).chip)
    if chip.microarch is None:
        raise ValueError(f"chip {chip.name} has no microarch section: cnnchip synth needs a digital chip")
    ma = chip.microarch
    note = ""
    cols = case_from_scene(args.scene, 1, args.rows, args.cols, chip=args.chip,
                           ma=with_microarch(ma, 1)).program.grid[1]
    pes = args.pes or ma.pes
    if pes > cols and not args.pes:         # every PE of the RTL owns a column stripe
        note = (f"{chip.name} has {ma.pes} PEs; the {cols}-column net uses {cols} of them (the other "
                f"{ma.pes - cols} idle and are not synthesized)")
        pes = cols
    case = case_from_scene(args.scene, 1, args.rows, args.cols, chip=args.chip,
                           ma=with_microarch(ma, pes, args.multipliers))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prog = case.program
    label = f"{case.name}, {prog.grid[0]} x {prog.grid[1]} x {prog.n_layers}"
    print(f"synth: {label}, target {args.target}{' + place and route' if args.pnr else ''}", flush=True)
    if note:
        print(f"  note: {note}")
    res = synthesize(case, args.target, out / "work", pnr=args.pnr, part=args.part, timeout=args.timeout,
                     seed=args.seed)
    keys = {"configuration": label, "target": args.target, "chip_clock_hz": case.ma.clock_hz,
            "synth.pes": case.ma.pes, "synth.note": note, **res.as_dict()}
    doc = {"versions": versions(), **keys}
    text = json.dumps(doc, indent=2, sort_keys=True) + "\n"
    write_text_atomic(out / "results.json", text)
    write_text_atomic(out / "resources.csv", _csv(res))
    write_text_atomic(out / "report.md", _report(res, label, case.ma.clock_hz, note))
    if args.json:
        write_text_atomic(args.json, text)
    if res.pnr is not None and res.pnr["fmax_hz"] is not None:
        rec = record_path(case.name.split(" on ")[-1].split(" (")[0])
        rec.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(rec, text)
    t = res.total
    print(f"  {t['lut']} LUT, {t['carry']} carry, {t['ff']} FF, {t['dsp']} DSP, {t['bram_blocks']} block RAM "
          f"({t['bram_bits']} bits), {t['lutram']} LUT-RAM; {res.seconds:.0f} s")
    if res.pnr is not None and res.pnr["fmax_hz"] is None:
        print(f"  {res.pnr['part']}: does not fit ({res.pnr['does_not_fit']})")
    elif res.pnr is not None:
        p = res.pnr
        print(f"  {p['part']}: Fmax {p['fmax_hz'] / 1e6:.1f} MHz against {case.ma.clock_hz / 1e6:g} MHz "
              f"({'holds' if p['meets_constraint'] else 'does not hold'}), {'fits' if p['fits'] else 'does not fit'}")
    print(f"  wrote {out / 'report.md'}, results.json, resources.csv")
    return 0
