"""``ecompass heading FILE [--cal CAL.json] [--fusion auto|vqf|off] [--gyro FILE] [--location ...] -o OUT.csv``."""
from __future__ import annotations

from ..atomic import check_output
from ..errors import UserError
from ..names import FUSION_CHOICES
from . import lazy
from .options import add_input_options, add_location_options, input_options, say, site_from_args

calfile, heading_run, pipeline, reference, report_pages, wmm = (
    lazy.module(f"ecompass.{m}") for m in ("calfile", "heading_run", "pipeline", "reference", "report_pages", "wmm"))
stream_heading = lazy.function("ecompass.stream", "stream_heading")
stream_writer = lazy.function("ecompass.write_columns", "stream_writer")


def register(sub) -> None:
    p = sub.add_parser("heading", help="compute orientation and tilt-compensated heading per row",
                       description="Write t, roll_deg, pitch_deg, heading_deg (compass heading of body +x, "
                                   "degrees clockwise from magnetic north, [0, 360)), qw, qx, qy, qz (body-to-earth "
                                   "quaternion, Hamilton, scalar first) and mag_disturbed (0/1) for every row. "
                                   "With a gyro the orientation is fused (VQF); without one it is per sample. "
                                   "A fused heading with rows less right than the rest (the online filter "
                                   "settling, a held gyro reading) also gets heading_flags (bits 1, 2).")
    p.add_argument("file", help="data file")
    p.add_argument("--cal", metavar="CAL.json", help="calibration file (without it the field is used as it is)")
    p.add_argument("-o", "--output", default="-", metavar="OUT.csv",
                   help="output CSV (default: - for stdout); OUT.parquet writes typed float64 columns instead")
    f = p.add_argument_group("fusion (gyro-aided orientation)")
    f.add_argument("--fusion", choices=FUSION_CHOICES, default="auto",
                   help="auto (default): fuse when there is a gyro; vqf: fuse, refuse without a gyro; "
                        "off: per-sample heading from the accelerometer and magnetometer")
    f.add_argument("--gyro", metavar="FILE", help="gyro table with the same rows as FILE (header gx,gy,gz, "
                                                  "optionally t), for example BROAD's <name>_gyr.csv")
    f.add_argument("--gyro-units", choices=["auto", "rad/s", "deg/s"],
                   help="gyro units (default: the format's, else detected from the rotation)")
    f.add_argument("--gyro-axes", metavar="MAP", help="remap gyro columns onto body axes (default: the "
                                                      "accelerometer's map)")
    f.add_argument("--gyro-offset", default="auto", metavar="SECONDS|auto|off",
                   help="gyro time offset to the other sensors, seconds, positive when the gyro lags "
                        "(default auto: estimated, applied when significant)")
    f.add_argument("--earth", choices=["ned", "enu"], default="ned", help="earth frame of the quaternion "
                                                                         "(default ned)")
    f.add_argument("--apply-cal", choices=["auto", "always"], default="auto",
                   help="auto (default): apply --cal in each calibrated span only where it makes the field agree "
                        "better with the gyro's rotation than the field as recorded (the notes give both "
                        "figures); always: apply it throughout")
    f.add_argument("--filter-mode", choices=["offline", "online"], default="offline",
                   help="offline (default): VQF forward and backward over the file; online: causal, as live")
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


#: The options that only the fused heading reads, with their defaults: given without a gyro to fuse, they
#: would change nothing, and the per-sample heading says so rather than take them in silence.
FUSED_ONLY = (("filter_mode", "offline", "--filter-mode"), ("gyro_units", None, "--gyro-units"),
              ("gyro_axes", None, "--gyro-axes"), ("gyro_offset", "auto", "--gyro-offset"),
              ("apply_cal", "auto", "--apply-cal"))


def unused_fusion_options(args) -> str | None:
    """The note for fusion options given to a per-sample heading, or None when none was."""
    given = ([f"--gyro {args.gyro}"] if args.gyro else []) + [
        f"{flag} {getattr(args, dest)}" for dest, default, flag in FUSED_ONLY if getattr(args, dest) != default]
    if not given:
        return None
    why = "--fusion off is given" if args.fusion == "off" else "there is no gyro to fuse (give --gyro FILE)"
    return (f"note: {', '.join(given)}: {'these apply' if len(given) > 1 else 'this applies'} to the fused heading "
            f"only, and {why}; the heading is per sample, each row from its own accelerometer and magnetometer "
            "sample")


def run(args) -> int:
    check_output(args.output, inputs=(args.file, args.cal, args.gyro))
    check_output(args.report, inputs=(args.file, args.cal, args.output, args.gyro))
    if args.reference and not (args.report or args.plot):
        raise UserError(f"--reference {args.reference}: the reference is drawn in the report; add --report "
                        "REPORT.html or --plot DIR")
    # A bad SPEC is found now, not after the headings are written.
    ref = reference.check_reference(args.reference, args.file) if args.reference else None
    cal = calfile.load(args.cal) if args.cal else None
    opts = input_options(args)
    site = site_from_args(args)
    if site is not None:
        say(f"declination {site.declination_deg:+.2f} deg, inclination {site.inclination_deg:+.2f} deg "
            f"at {args.location} on {site.date.isoformat()}, from {site.model}")
    incl = site.inclination_deg if site else None
    decl = site.declination_deg if site else None
    run = fused_norm = None
    lines = []
    if heading_run.wants_fusion(args.file, args.fusion, args.gyro, opts):
        run, fused_norm, lines = _fused(args, cal, opts, incl, decl)
    else:
        # Per sample, chunk by chunk (ecompass.stream): bounded memory for a log of any length.
        if args.fusion != "off":
            pipeline.sidecar_note(args.file, say)
        unused = unused_fusion_options(args)
        if unused:
            say(unused)
        res = stream_heading(args.file, args.output, cal, args.cal or "the calibration", inclination_deg=incl,
                             declination_deg=decl, say=say, inputs=(args.file, args.cal), earth=args.earth,
                             fusion=args.fusion, **opts)
        say(f"{res.rows} rows, {res.unusable} unusable (NaN)" +
            ("" if args.output == "-" else f"; wrote {args.output}"))
    if args.report or args.plot:
        for line in report_pages.heading_report(args.file, cal, args.cal, opts, incl, ref, args.report,
                                                args.plot, inputs=(args.file, args.cal, args.output),
                                                result=run, norm=fused_norm, lines=lines):
            say(line)
    return 0


def _fused(args, cal, opts, incl, decl):
    """The whole recording at once: the fusion filter runs forward and backward over it."""
    res, norm, lines = heading_run.heading_of_file(
        args.file, cal, args.cal, args.gyro, fusion=args.fusion, earth=args.earth, mode=args.filter_mode,
        gyro_units=args.gyro_units, gyro_axes=args.gyro_axes, gyro_offset=args.gyro_offset,
        inclination_deg=incl, options=opts, say=say, apply_cal=args.apply_cal)
    columns = res.columns()
    if decl is not None:
        columns["true_heading_deg"] = wmm.true_heading_deg(res.heading_deg, decl)
    precision = {"mag_disturbed": 0, "heading_flags": 0}           # integers
    with stream_writer(args.output, (args.file, args.cal, args.gyro), precision) as write:
        write(columns)
    say(f"{len(res.t)} rows, {res.unusable} unusable (NaN)" +
        ("" if args.output == "-" else f"; wrote {args.output}"))
    return res, norm, lines
