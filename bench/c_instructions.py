#!/usr/bin/env python3
"""Instructions per heading update of the ecompass C library, measured with callgrind.

Builds c/ (Release, -O2) into build/c-bench, runs
the benchmark loop under ``valgrind --tool=callgrind`` with N = 10**6
updates and with N = 0, and reports (Ir(N) - Ir(0)) / N: the instructions
of one update, plus the few instructions of the loop around it. Also
reports apply, heading and roll/pitch alone, and the heading and update
built with ``-DECOMPASS_FAST_ATAN2=ON`` (the polynomial atan2).

These are x86-64 instructions from the host compiler; a Cortex-M4F runs
roughly one instruction a cycle for this code, except sqrtf (14 cycles on the
M4F's VSQRT) and atan2f, whose cost depends on the libm.

Usage: python bench/c_instructions.py [--n 1000000] [--build build/c-bench]
"""
from __future__ import annotations

import argparse
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODES = ("update", "apply", "heading", "rollpitch")


def build(folder: Path, fast_atan2: bool = False) -> Path:
    subprocess.run(["cmake", "-S", str(ROOT / "c"), "-B", str(folder), "-DCMAKE_BUILD_TYPE=Release",
                    "-DECOMPASS_BUILD_TESTS=OFF", "-DCMAKE_C_FLAGS_RELEASE=-O2 -DNDEBUG",
                    f"-DECOMPASS_FAST_ATAN2={'ON' if fast_atan2 else 'OFF'}"],
                   check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(folder), "--target", "ecompass_bench"], check=True,
                   stdout=subprocess.DEVNULL)
    return folder / "ecompass_bench"


def instructions(exe: Path, n: int, mode: str) -> int:
    """Total instructions (Ir) of one run under callgrind."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(exe), str(n), mode],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        text = out.read_text()
    m = re.search(r"^(?:summary|totals):\s*(\d+)", text, re.M)
    if not m:
        raise RuntimeError("no instruction total in the callgrind output")
    return int(m.group(1))


def compiler() -> str:
    try:
        return subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    except (OSError, IndexError):
        return "unknown compiler"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10 ** 6, help="updates per run (default 1000000)")
    ap.add_argument("--build", default=str(ROOT / "build" / "c-bench"), help="build folder")
    args = ap.parse_args(argv)
    for tool in ("valgrind", "cmake"):
        if not shutil.which(tool):
            print(f"{tool} not found: install it to run this benchmark", file=sys.stderr)
            return 2
    exe = build(Path(args.build))
    print(f"ecompass C library, {compiler()}, {platform.machine()}, -O2, callgrind over {args.n} calls")
    for mode in MODES:
        per = (instructions(exe, args.n, mode) - instructions(exe, 0, mode)) / args.n
        label = {"update": "ecompass_update (apply + heading)", "apply": "ecompass_apply",
                 "heading": "ecompass_heading_deg", "rollpitch": "ecompass_roll_pitch_deg"}[mode]
        print(f"{label:<36} {per:7.1f} instructions per call")
    # The compile-time option ECOMPASS_FAST_ATAN2: the heading without libm's atan2f.
    fast = build(Path(args.build + "-fast-atan2"), fast_atan2=True)
    for mode in ("update", "heading"):
        per = (instructions(fast, args.n, mode) - instructions(fast, 0, mode)) / args.n
        label = {"update": "ecompass_update, ECOMPASS_FAST_ATAN2", "heading": "ecompass_heading_deg, ECOMPASS_FAST_ATAN2"}[mode]
        print(f"{label:<36} {per:7.1f} instructions per call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
