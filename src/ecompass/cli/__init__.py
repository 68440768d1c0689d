"""``ecompass`` command line: a thin layer over the library.

Each sub-command lives in its own module with ``register(subparsers)``;
user mistakes (:class:`ecompass.errors.UserError`) become one line on stderr
and exit status 2.
"""
from __future__ import annotations

import argparse
import errno
import importlib
import os
import re
import sys

# Before numpy loads: the library's linear algebra is small (3 x 3 maps over N x 3 data,
# 10 x 10 SVDs), where one BLAS thread is as fast on an idle machine and many times faster
# on a loaded one (see ecompass.blas). A value the user set is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# Also before numpy loads: numpy asks the kernel for transparent huge pages on every large array, and
# where memory is mostly page cache the kernel compacts memory on the first touch of each one. A
# command's arrays live for one pass or two, so that is paid again and again: `ecompass heading` on
# 10^6 rows spent 1.1-1.5 s of system time with them and 0.25-0.5 s without (load 5, 6 runs each).
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

from .. import __version__
from ..atomic import detach_stdout
from ..errors import UserError

COMMANDS = ["inspect", "calibrate", "report", "live", "heading", "export", "field", "fleet", "demo"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ecompass",
        description="Calibrate a magnetometer and compute tilt-compensated compass heading from raw IMU data.")
    p.add_argument("--version", action="version", version=f"ecompass {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name.replace('-', '_')}").register(sub)
    return p


# An axis-map value such as "-y,x,z" starts with "-": argparse would take it for an option.
_AXIS_VALUE = re.compile(r"^-[xyzXYZ](,|$)")
#: Errors of the output device itself (stdout on a full disk and the like), not bugs.
_OUTPUT_ERRNOS = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}


def axis_values_attached(argv: list[str]) -> list[str]:
    """``--mag-axes -y,x,z`` as ``--mag-axes=-y,x,z``, for every option ending in ``-axes`` and ``--forward``.

    Parameters
    ----------
    argv : list of str
        Command-line words after the program name.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        word = argv[i]
        if (word.startswith("--") and "=" not in word and (word.endswith("-axes") or word == "--forward")
                and i + 1 < len(argv) and _AXIS_VALUE.match(argv[i + 1])):
            out.append(f"{word}={argv[i + 1]}")
            i += 2
            continue
        if word == "--":
            out.extend(argv[i:])
            break
        out.append(word)
        i += 1
    return out


#: Commands whose process ends by ``os._exit`` once :func:`main` has returned, its outputs written, closed
#: and flushed: the interpreter's teardown (every module's objects freed one by one) took 40-55 ms of CPU
#: after a 10^6-row ``heading``, 8-11 ms with this exit (alternated, load 6). Only for commands that leave
#: nothing to atexit handlers (no cluster, no pool still running).
QUICK_EXIT = {"heading"}


def entry() -> None:
    """The ``ecompass`` program (console script and ``python -m ecompass``): :func:`main`, then the exit."""
    status = main()
    if sys.argv[1:2] and sys.argv[1] in QUICK_EXIT:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except OSError:
            sys.exit(status)        # the interpreter words a failed flush, as without the quick exit
        os._exit(status)
    sys.exit(status)


def main(argv=None) -> int:
    parser = build_parser()
    argv = axis_values_attached(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    import numpy as np

    try:
        # Floating-point overflow and 0/0 in the data end as inf/NaN, which every stage checks and words
        # itself; numpy's own RuntimeWarning lines on stderr would only bury those messages.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            status = int(args.func(args) or 0)
        sys.stdout.flush()
        return status
    except UserError as e:
        print(f"ecompass {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ecompass: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        detach_stdout()
        return 0
    except OSError as e:
        if e.errno not in _OUTPUT_ERRNOS:
            raise
        detach_stdout()
        print(f"ecompass {args.command}: error: standard output: cannot write ({e.strerror}); "
              "the output is incomplete; write to a file with -o instead", file=sys.stderr)
        return 2



if __name__ == "__main__":
    sys.exit(main())
