"""``ecompass heading FILE [--cal CAL.json] [--location LAT,LON[,ALT_KM] [--date D]] -o OUT.csv``."""
from __future__ import annotations

from .. import calfile, report_pages
from ..atomic import check_output
from ..errors import UserError
from ..stream import stream_heading
from .options import add_input_options, add_location_options, input_options, say, site_from_args


def register(sub) -> None:
    p = sub.add_parser("heading", help="compute roll, pitch and tilt-compensated heading per row",
                       description="Write t, roll_deg, pitch_deg and heading_deg (compass heading of body +x, "
                                   "degrees clockwise from magnetic north, [0, 360)) for every row.")
    p.add_argument("file", help="data file")
    p.add_argument("--cal", metavar="CAL.json", help="calibration file (without it the field is used as it is)")
    p.add_argument("-o", "--output", default="-", metavar="OUT.csv",
                   help="output CSV (default: - for stdout); OUT.parquet writes typed float64 columns instead")
    add_location_options(p, "where the data were recorded (degrees, km above the WGS-84 ellipsoid): adds "
                            "true_heading_deg = heading_deg + declination from the World Magnetic Model, and "
                            "resolves --accel-convention auto in the southern hemisphere")
    p.add_argument("--report", metavar="REPORT.html",
                   help="also write one self-contained HTML report: heading, roll and pitch over time, disturbed "
                        "spans, and the error against --reference")
    p.add_argument("--plot", metavar="DIR", help="also write the report's figures as PNG files into DIR")
    p.add_argument("--reference", metavar="COLUMN|FILE[:COLUMN]",
                   help="reference heading (degrees) for the report: a column of the data file, or a CSV with "
                        "t and a heading column (default heading_x_deg), interpolated onto the data's times")
    add_input_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    check_output(args.output, inputs=(args.file, args.cal))
    check_output(args.report, inputs=(args.file, args.cal, args.output))
    if args.reference and not (args.report or args.plot):
        raise UserError(f"--reference {args.reference}: the reference is drawn in the report; add --report "
                        "REPORT.html or --plot DIR")
    cal = calfile.load(args.cal) if args.cal else None
    opts = input_options(args)
    site = site_from_args(args)
    if site is not None:
        say(f"declination {site.declination_deg:+.2f} deg, inclination {site.inclination_deg:+.2f} deg "
            f"at {args.location} on {site.date.isoformat()}, from {site.model}")
    incl = site.inclination_deg if site else None
    # Chunk by chunk (ecompass.stream): bounded memory for a log of any length.
    res = stream_heading(args.file, args.output, cal, args.cal or "the calibration", inclination_deg=incl,
                         declination_deg=site.declination_deg if site else None, say=say,
                         inputs=(args.file, args.cal), **opts)
    say(f"{res.rows} rows, {res.unusable} unusable (NaN)" +
        ("" if args.output == "-" else f"; wrote {args.output}"))
    if args.report or args.plot:
        for line in report_pages.heading_report(args.file, cal, args.cal, opts, incl, args.reference, args.report,
                                                args.plot, inputs=(args.file, args.cal, args.output)):
            say(line)
    return 0
