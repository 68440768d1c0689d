"""``ecompass`` command line: a thin layer over the library.

Each sub-command lives in its own module with ``register(subparsers)``;
user mistakes (:class:`ecompass.errors.UserError`) become one line on stderr
and exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .. import __version__
from ..errors import UserError

COMMANDS = ["inspect", "calibrate", "heading", "export", "field", "demo"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ecompass",
        description="Calibrate a magnetometer and compute tilt-compensated compass heading from raw IMU data.")
    p.add_argument("--version", action="version", version=f"ecompass {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name.replace('-', '_')}").register(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as e:
        print(f"ecompass {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ecompass: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
