"""``ecompass export CAL.json --to FORMAT [-o FILE]``."""
from __future__ import annotations

from ..atomic import check_output, write_bytes, write_text
from ..errors import UserError
from ..names import EXPORT_TARGETS as TARGETS
from . import lazy
from .options import say

calfile = lazy.module("ecompass.calfile")
export = lazy.function("ecompass.export", "export")
DESCRIPTION = "Write a calibration in another tool's own equation, units and axes."


def register(sub) -> None:
    import argparse

    p = sub.add_parser("export", help="write a calibration in another tool's convention (PX4, ArduPilot, C ...)",
                       formatter_class=argparse.RawDescriptionHelpFormatter, description=DESCRIPTION)
    plain_help = p.format_help

    def format_help():
        # Each format's summary lives in its module: load them only for `ecompass export --help`.
        from ..export import target

        formats = "\n".join(f"  {name:<18} {target(name).SUMMARY}" for name in TARGETS)
        p.description = f"{DESCRIPTION}\n\nformats:\n{formats}"
        return plain_help()

    p.format_help = format_help
    p.add_argument("cal", metavar="CAL.json", help="calibration file from ecompass calibrate")
    p.add_argument("--to", required=True, choices=list(TARGETS), metavar="FORMAT",
                   help="one of " + ", ".join(TARGETS))
    p.add_argument("-o", "--output", default="-", metavar="FILE", help="output file (default: - for stdout)")
    p.add_argument("--units", metavar="U",
                   help="magnetometer units for c-header, fusion and matlab (gauss, ut, nt, mgauss, tesla); "
                        "default: the units of the calibrated file")
    p.add_argument("--axes", choices=["body", "sensor"],
                   help="body: ecompass's body axes; sensor: the file's magnetometer columns before --mag-axes "
                        "(default: where the target applies its calibration)")
    p.add_argument("--instance", type=int, default=0, metavar="N",
                   help="sensor slot: CAL_MAG<N> for px4-params (0..3), compass N+1 for ardupilot-params (0..2)")
    p.add_argument("--packet", metavar="FILE.bin",
                   help="with --to motioncal: also write the 68-byte binary calibration packet to FILE.bin")
    p.add_argument("--lang", choices=["c", "python"], help="snippet language for --to fusion (default c)")
    p.set_defaults(func=run)


def run(args) -> int:
    check_output(args.output, inputs=(args.cal,))
    if args.packet:
        check_output(args.packet, inputs=(args.cal, args.output))
    cal = calfile.load(args.cal)
    out = export(cal, args.to, units=args.units, axes=args.axes, instance=args.instance, lang=args.lang)
    if args.packet and args.to != "motioncal":
        raise UserError("--packet is for --to motioncal only")
    write_text(args.output, out.text, inputs=(args.cal,))
    if args.packet:
        write_bytes(args.packet, out.packet, inputs=(args.cal, args.output))
        say(f"wrote {args.packet} (68-byte MotionCal calibration packet)")
    for w in out.warnings:
        say("warning: " + w)
    for n in out.notes:
        say("note: " + n)
    if args.output != "-":
        say(f"wrote {args.output} ({args.to}, {out.units}, {out.axes} axes)")
    return 0
