"""Options shared by the commands that read data files."""
from __future__ import annotations

import sys


def add_input_options(p) -> None:
    """Conventions and reader options (all default to None = file format or detection)."""
    g = p.add_argument_group("conventions (default: the file format's own, else detected)")
    g.add_argument("--accel-convention", choices=["gravity", "specific-force", "auto"],
                   help="accelerometer sign: gravity = +1 g on the downward axis (the note), "
                        "specific-force = +1 g on the upward axis (real sensors)")
    g.add_argument("--accel-axes", metavar="MAP", help="remap accelerometer columns onto body axes, e.g. y,x,-z")
    g.add_argument("--mag-axes", metavar="MAP", help="remap magnetometer columns onto body axes, e.g. y,x,-z")
    g.add_argument("--mag-units", choices=["gauss", "ut", "nt", "mgauss", "tesla", "auto"])
    g.add_argument("--accel-units", choices=["g", "m/s2", "auto"])
    g.add_argument("--mag-scale", type=float, metavar="COUNTS",
                   help="raw integer magnetometer: counts per --mag-units unit (e.g. 6.67 per ut); ecompass "
                        "inspect suggests it")
    g.add_argument("--accel-scale", type=float, metavar="COUNTS",
                   help="raw integer accelerometer: counts per --accel-units unit (e.g. 16384 per g)")
    g.add_argument("--frame", choices=["z-down", "z-up", "auto"],
                   help="which way body z points when level (only roll and pitch depend on it)")
    g.add_argument("--forward", metavar="AXIS", choices=["x", "-x", "y", "-y", "z", "-z"],
                   help="the board axis that points forward, whose heading is wanted (default x; z for a board "
                        "mounted upright): both axis maps are turned so it becomes body x, and it is recorded")
    r = p.add_argument_group("readers")
    r.add_argument("--instance", type=int, metavar="N", help="sensor instance in a multi-sensor log")
    r.add_argument("--imu-topic", metavar="TOPIC", help="ROS topic of sensor_msgs/Imu")
    r.add_argument("--mag-topic", metavar="TOPIC", help="ROS topic of sensor_msgs/MagneticField")
    r.add_argument("--ardupilot-raw", dest="raw_mag", action="store_true", default=None,
                   help="ArduPilot logs: undo the onboard correction (raw = stored field minus offsets) "
                        "instead of using the corrected field ArduPilot stored")
    r.add_argument("--rate", type=float, metavar="HZ",
                   help="sample rate of a table or MATLAB file without a time column (else t is the sample number)")
    r.add_argument("--time-units", choices=["s", "ms", "us", "ns", "auto"],
                   help="units of a time column whose name states none (t, time, timestamp); default: decided "
                        "from the step between rows (a median step of 2 or more is not seconds) and said")
    r.add_argument("--mat-vars", dest="variables", metavar="KEY=VAR,...",
                   help="MATLAB files: the variables to use, keys acc, mag, gyr, t, rate (Hz) or data "
                        "(one N x 6/7/9/10 matrix), e.g. acc=imu_acc,mag=imu_mag,gyr=imu_gyr,rate=sampling_rate")


def input_options(args) -> dict:
    keys = ["accel_convention", "accel_axes", "mag_axes", "mag_units", "accel_units", "frame",
            "mag_scale", "accel_scale", "forward",
            "instance", "imu_topic", "mag_topic", "raw_mag", "rate", "variables", "time_units"]
    return {k: getattr(args, k, None) for k in keys}


def say(msg: str) -> None:
    """Progress and notes go to stderr so ``-o -`` output stays clean."""
    print(msg, file=sys.stderr)


def add_location_options(p, what: str) -> None:
    """``--location LAT,LON[,ALT_KM]`` and ``--date`` (World Magnetic Model)."""
    from .field import allow_negative_coordinates

    allow_negative_coordinates(p)
    p.add_argument("--location", metavar="LAT,LON[,ALT_KM]", help=what)
    p.add_argument("--date", metavar="YYYY-MM-DD", help="date for --location (default: today, UTC)")


def site_from_args(args):
    """The World Magnetic Model field at ``--location`` (None without it); prints its warnings."""
    from .. import wmm
    from ..errors import UserError

    if not args.location:
        if args.date:
            raise UserError("--date is used with --location only; add --location LAT,LON[,ALT_KM]")
        return None
    site = wmm.field_at_location(args.location, args.date)
    for w in site.warnings:
        say("warning: " + w)
    return site
