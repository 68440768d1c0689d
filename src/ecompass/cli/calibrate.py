"""``ecompass calibrate FILE -o CAL.json``."""
from __future__ import annotations

import sys

from ..atomic import check_output
from ..errors import UserError
from ..names import ALIGN, MODELS
from . import lazy
from .options import add_input_options, add_location_options, input_options, say, site_from_args

calfile, pipeline, report_pages, calibrate_stream = (lazy.module(f"ecompass.{m}") for m in
                                                     ("calfile", "pipeline", "report_pages", "calibrate_stream"))
fit = lazy.module("ecompass.fit")
calibration_report = lazy.function("ecompass.report", "calibration_report")


def register(sub) -> None:
    p = sub.add_parser(
        "calibrate", help="fit a magnetometer calibration and print its quality report",
        description="Fit a magnetometer calibration (m_cal = M (m_raw - b)) and print its quality report. "
                    "With --model auto (the default) only the parameters the data determine are fitted; "
                    "data that cannot support a calibration are refused with the reasons and the motion "
                    "to add, and no file is written.")
    p.add_argument("file", help="data file (CSV/TSV/whitespace, .npy, .parquet, ...)")
    p.add_argument("--model", default="auto", choices=list(MODELS),
                   help="auto (default: what the data determine), offset (sphere), diagonal, full "
                        "(symmetric soft iron), 2d (level turns: robust ellipse, z offset from "
                        "--inclination/--field or the tilts), note-2d (the application note's method)")
    p.add_argument("--align", default="auto", choices=list(ALIGN),
                   help="magnetometer-to-accelerometer rotation: auto keeps it only where it reduces the "
                        "dip-angle spread beyond noise")
    p.add_argument("--field", type=float, metavar="G", help="known field strength at the site, Gauss")
    p.add_argument("--inclination", type=float, metavar="DEG",
                   help="known inclination at the site, degrees, positive down (fixes the z offset of "
                        "level data and the accelerometer sign)")
    add_location_options(p, "site: the World Magnetic Model gives the expected field and inclination "
                            "(as --field and --inclination, which take precedence)")
    p.add_argument("--report", metavar="REPORT.html",
                   help="also write one self-contained HTML report (figures, warnings; needs no network); "
                        "written for a refused calibration too, with the reasons")
    p.add_argument("--plot", metavar="DIR", help="also write the report's figures as PNG files into DIR")
    p.add_argument("--note-plot", metavar="DIR",
                   help="also write the application note's figures (its own method) for these data into DIR")
    p.add_argument("--segment", default="auto", metavar="N|auto",
                   help="when the distortion changes within the log, calibrate on segment N "
                        "(default: the longest)")
    p.add_argument("--motor", choices=["current", "throttle"],
                   help="also fit the motor interference: the field change per amp of battery current or per "
                        "unit of throttle, from the log's own battery/throttle messages (ULog, DataFlash; a bag's "
                        "BatteryState), jointly with the static calibration; exported as COMPASS_MOT* / "
                        "CAL_MAGn_*COMP")
    p.add_argument("--chunk-rows", type=int, metavar="N",
                   help="read the file in chunks of N rows, keeping a bounded, evenly thinned set of rows for the "
                        "fit and its checks and streaming the algebraic stage over every row (0: read it whole; "
                        "default: chunks of 1000000 rows for a text, .npy or Parquet file over 256 MB; --motor reads the "
                        "file whole)")
    p.add_argument("--battery", type=int, metavar="N",
                   help="with --motor current: the battery whose current to fit (ULog battery_status instance, "
                        "DataFlash BAT Inst, a bag's BatteryState topics in name order; default 0, else the only "
                        "one logged); PX4's CAL_MAG_COMP_TYP is 3 for battery 1")
    p.add_argument("-v", "--verbose", action="store_true", help="also print the model-selection log")
    p.add_argument("-o", "--output", metavar="CAL.json", help="write the calibration file here (- for stdout)")
    add_input_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    check_output(args.output, inputs=(args.file,))
    check_output(args.report, inputs=(args.file, args.output))
    site = site_from_args(args)
    if site is not None:
        field, incl = site.intensity_gauss, site.inclination_deg
        say(f"note: World Magnetic Model at {args.location} on {site.date.isoformat()}: field {field:.4f} G, "
            f"inclination {incl:+.2f} deg (used as priors; override with --field/--inclination)")
        args.field = field if args.field is None else args.field
        args.inclination = incl if args.inclination is None else args.inclination
    # --motor needs the whole log (its telemetry, at every sample).
    norm, rec, thinned = calibrate_stream.load(args.file, 0 if args.motor else args.chunk_rows,
                                               inclination_deg=args.inclination, **input_options(args))
    # Read the current/throttle first: a log without them fails before the fit.
    u, source, notes = pipeline.motor_series(rec, args.motor, battery=args.battery) if args.motor else (None, None, [])
    if args.battery is not None and not args.motor:
        raise UserError(f"--battery {args.battery}: needs --motor current")
    for n in notes:
        say("note: " + n)
    if args.note_plot:
        files = pipeline.note_figures(norm, args.note_plot)
        print(f"note: wrote {len(files)} figures of the application note's method to {args.note_plot}",
              file=sys.stderr)
    try:
        result = calibrate_stream.calibrate(norm, thinned, model=args.model, field_strength=args.field,
                                            inclination_deg=args.inclination, align=args.align,
                                            segment=args.segment,
                                            reference_field_g=site.intensity_gauss if site is not None else None)
    except fit.CalibrationRefused as e:
        for w in norm.warnings:
            say("warning: " + w)
        for m in norm.messages:
            print("note: " + m, file=sys.stderr)
        print(f"ecompass calibrate: error: {args.file}: {e.summary}; no calibration written", file=sys.stderr)
        for r in e.reasons:
            print("  - " + r, file=sys.stderr)
        if args.report or args.plot:
            for line in report_pages.refusal_outputs(norm, args.file, e.summary, e.reasons, norm.messages,
                                                     args.report, args.plot, inputs=(args.file,)):
                say(line)
        return 2
    if args.motor:
        result = pipeline.calibrate_motor(result, u, args.motor, source, model=args.model, field_strength=args.field,
                                          inclination_deg=args.inclination, align=args.align, segment=args.segment)
    for w in pipeline.unreported_warnings(norm.warnings, result.calibration.quality):
        say("warning: " + w)
    text = calibration_report(result.calibration, result.residual_before_pct, result.messages,
                              verbose=args.verbose)
    if args.output == "-":
        calfile.save(result.calibration, "-")
        sys.stderr.write(text)
    else:
        print(text, end="")
        if args.output:
            calfile.save(result.calibration, args.output, inputs=(args.file,))
            print(f"wrote {args.output}")
    if args.report or args.plot:
        view = report_pages.run_view(result, args.file, args.inclination)
        for line in report_pages.calibration_outputs(view, text, args.report, args.plot,
                                                     inputs=(args.file, args.output)):
            say(line)
    return 0
