"""``ecompass live SOURCE -o CAL.json``: calibrate while the sensor turns, then send the result back."""
from __future__ import annotations

import sys
import time

from ..errors import UserError
from ..names import ALIGN, MODELS
from .options import add_input_options, input_options, say


def register(sub) -> None:
    p = sub.add_parser(
        "live", help="calibrate live from a serial port, UDP, TCP, MAVLink, stdin or a replayed file",
        description="Stream samples from a device, watch the coverage fill in, and stop when the calibration "
                    "is good enough. SOURCE: serial:PORT[@BAUD], udp://HOST:PORT, tcp://HOST:PORT, "
                    "mavlink:CONNECTION, - (stdin) or replay:FILE[@SPEED]. Levels, by the expected heading "
                    "error at 30 deg tilt (with at least 100 samples kept): good <= 2 deg, excellent <= 0.5 deg.")
    p.add_argument("source", metavar="SOURCE")
    p.add_argument("-o", "--output", metavar="CAL.json", help="write the calibration here (atomically)")
    p.add_argument("--until", choices=["good", "excellent"],
                   help="stop by itself when this level is reached (needs -o)")
    p.add_argument("--timeout", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--record", metavar="FILE", help="append every valid sample to FILE (a CSV calibrate reads)")
    p.add_argument("--send", action="store_true",
                   help="send the calibration to the device when done (MotionCal packet, or MAVLink PARAM_SET)")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], help="MAVLink: override the HEARTBEAT's autopilot")
    p.add_argument("--web", nargs="?", const=8765, type=int, metavar="PORT",
                   help="also serve the browser view (default port 8765), on 127.0.0.1")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address of the browser view (default 127.0.0.1; any other address adds an access token)")
    p.add_argument("--no-terminal", action="store_true", help="print a status line now and then instead of the panel")
    s = p.add_argument_group("serial port")
    s.add_argument("--baud", type=int, help="baud rate (default 115200; serial:PORT@BAUD also works)")
    s.add_argument("--bytesize", type=int, choices=[5, 6, 7, 8], default=8)
    s.add_argument("--parity", choices=["N", "E", "O", "M", "S"], default="N")
    s.add_argument("--stopbits", type=float, choices=[1, 1.5, 2], default=1)
    s.add_argument("--rtscts", action="store_true", help="hardware flow control")
    f = p.add_argument_group("fit")
    f.add_argument("--model", default="auto", choices=list(MODELS))
    f.add_argument("--align", default="auto", choices=list(ALIGN))
    f.add_argument("--field", type=float, metavar="G", help="known field strength, Gauss")
    f.add_argument("--inclination", type=float, metavar="DEG", help="known inclination, degrees, positive down")
    f.add_argument("--buffer", type=int, default=400, metavar="N", help="samples kept on the sphere (default 400)")
    add_input_options(p)
    opts = {o for a in p._actions for o in a.option_strings}
    for flag, what in (("--mag-scale", "magnetometer"), ("--accel-scale", "accelerometer")):
        if flag not in opts:      # calibrate may define them for every reader
            p.add_argument(flag, type=float, metavar="COUNTS",
                           help=f"{what} counts per unit of its --*-units (stream values are divided by it)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..live import app

    if args.until and not args.output:
        raise UserError("--until: give -o CAL.json too (where the calibration is written when it is reached)")
    return app.run(args, input_options(args))
