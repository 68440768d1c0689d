"""``ecompass field LAT,LON[,ALT_KM] [--date YYYY-MM-DD]``: the World Magnetic Model at a place."""
from __future__ import annotations

import json
import re

from . import lazy
from .options import say

wmm = lazy.module("ecompass.wmm")

# "-33.86,151.21" is not an option: let the parser read it as a value.
_COORDINATES = re.compile(r"^-\d*\.?\d+(?:[eE][-+]?\d+)?(?:,[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)*$")


def allow_negative_coordinates(parser) -> None:
    """Make ``parser`` take ``-33.9,151.2`` as a value, like a negative number.

    argparse only recognises plain negative numbers; a coordinate pair that
    starts with a minus sign would otherwise be taken for an unknown option.
    """
    if hasattr(parser, "_negative_number_matcher"):
        parser._negative_number_matcher = _COORDINATES


def register(sub) -> None:
    p = sub.add_parser("field", help="declination, inclination and intensity of the Earth's field at a place",
                       description="Print the World Magnetic Model's declination (east positive), inclination "
                                   "(down positive) and intensity at a place and date. Southern or western "
                                   "coordinates start with '-': write them as they are, for example "
                                   "ecompass field -33.86,151.21")
    p.add_argument("location", metavar="LAT,LON[,ALT_KM]",
                   help="degrees north and east, and km above the WGS-84 ellipsoid (default 0)")
    p.add_argument("--date", metavar="YYYY-MM-DD", help="date (default: today, UTC)")
    p.add_argument("--json", action="store_true", help="print the values as JSON")
    allow_negative_coordinates(p)
    p.set_defaults(func=run)


def run(args) -> int:
    info = wmm.field_at_location(args.location, args.date, what="location")
    if args.json:
        d = {k: getattr(info, k) for k in ("declination_deg", "inclination_deg", "intensity_gauss",
                                             "horizontal_gauss", "vertical_gauss", "north_gauss", "east_gauss",
                                             "decimal_year", "lat_deg", "lon_deg", "alt_km", "model", "warnings")}
        d["date"] = info.date.isoformat()
        print(json.dumps(d, indent=2))
    else:
        print(wmm.describe(info), end="")
    for w in info.warnings:
        say("warning: " + w)
    return 0
