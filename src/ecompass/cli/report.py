"""``ecompass report CAL.json [FILE] [-o REPORT.html] [--plot DIR]``: the report of an existing calibration."""
from __future__ import annotations

import os

from ..atomic import check_output
from ..errors import UserError
from . import lazy
from .options import add_input_options, add_location_options, input_options, say, site_from_args

calfile, pipeline, report_pages = (lazy.module(f"ecompass.{m}") for m in ("calfile", "pipeline", "report_pages"))
calibration_report = lazy.function("ecompass.report", "calibration_report")


def register(sub) -> None:
    p = sub.add_parser("report", help="write the HTML report (and PNG figures) of an existing calibration",
                       description="Write one self-contained HTML report of a calibration file: its text report "
                                   "and warnings, the expected heading error and the model selection; with the "
                                   "data FILE also the points on the sphere, coverage, |m|, dip and residual "
                                   "figures, with the calibration applied to those data.")
    p.add_argument("calibration", metavar="CAL.json", help="calibration file")
    p.add_argument("file", nargs="?", help="data file the calibration was made from (or any recording)")
    p.add_argument("-o", "--output", metavar="REPORT.html",
                   help="HTML file to write (default: CAL.json with .html in place of .json)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing default report (CAL.html); without it, an existing one is kept")
    p.add_argument("--plot", metavar="DIR", help="also write the figures as PNG files into DIR")
    p.add_argument("--inclination", type=float, metavar="DEG",
                   help="expected inclination at the site, degrees, positive down (drawn on the dip figures)")
    add_location_options(p, "site: the World Magnetic Model's inclination is drawn on the dip figures")
    add_input_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    cal = calfile.load(args.calibration)
    out = args.output or os.path.splitext(args.calibration)[0] + ".html"
    if not args.output and not args.force and os.path.lexists(out):
        # A name the user did not type is never written over silently.
        raise UserError(f"{out} exists (the default report name for {args.calibration}); give -o REPORT.html "
                        "for another file, or --force to replace it")
    check_output(out, inputs=(args.calibration, args.file))
    site = site_from_args(args)
    incl = args.inclination if args.inclination is not None else (site.inclination_deg if site else None)
    q = cal.quality or {}
    text = calibration_report(cal, q.get("residual_before_pct"))
    if args.file is None:
        lines = report_pages.calibration_file_outputs(cal, args.calibration, text, out, args.plot)
    else:
        opts = input_options(args)
        from ..conventions import board_axes       # numpy: not at start-up (ecompass --help)

        cc = cal.conventions
        for k, v in cc.to_dict().items():
            if opts.get(k) is None:
                # The recorded maps have the calibration's --forward composed in; normalise composes it again.
                opts[k] = board_axes(v, cc.forward) if k in ("accel_axes", "mag_axes") else v
        if opts.get("forward") is None:
            opts["forward"] = cc.forward
        norm, _ = pipeline.load_normalised(args.file, **opts)
        for m in norm.messages:
            say("note: " + m)
        view = report_pages.file_view(cal, norm, args.file, incl)
        lines = report_pages.calibration_outputs(view, text, out, args.plot, inputs=(args.file, args.calibration))
    for line in lines:
        say(line)
    return 0
