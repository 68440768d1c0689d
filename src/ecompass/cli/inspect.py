"""``ecompass inspect FILE [--json]``: the conventions doctor."""
from __future__ import annotations

import json

from . import lazy
from .options import add_input_options, input_options

inspect_file = lazy.function("ecompass.inspect", "inspect_file")


def register(sub) -> None:
    p = sub.add_parser("inspect", help="show what a file holds and which conventions it follows",
                       description="Report the format, topics or messages used, durations and rates, the "
                                   "magnetometer units, the accelerometer sign, the mapping of magnetometer "
                                   "axes onto accelerometer axes, the handedness (with a gyro), the orientation "
                                   "coverage and a suggested 'ecompass calibrate' command.")
    p.add_argument("file", help="data file (or rosbag2 folder)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    add_input_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    opts = input_options(args)
    res = inspect_file(args.file, **{k: v for k, v in opts.items() if v is not None})
    if args.json:
        print(json.dumps(res.to_dict(), indent=2))
    else:
        print("\n".join(res.lines()))
    return 0
