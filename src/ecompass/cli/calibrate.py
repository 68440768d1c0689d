"""``ecompass calibrate FILE -o CAL.json``."""
from __future__ import annotations

from .. import calfile, pipeline
from ..fit import MODELS
from ..report import calibration_report
from .options import add_input_options, input_options


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="fit a magnetometer calibration and print its report",
                       description="Fit a magnetometer calibration (m_cal = M (m_raw - b)) and print its report.")
    p.add_argument("file", help="data file (CSV/TSV/whitespace, .npy, .parquet, ...)")
    p.add_argument("--model", default="full", choices=list(MODELS),
                   help="offset (sphere), diagonal, full (symmetric soft iron), 2d (the note's planar method)")
    p.add_argument("--field", type=float, metavar="G", help="known field strength, Gauss")
    p.add_argument("-o", "--output", metavar="CAL.json", help="write the calibration file here (- for stdout)")
    add_input_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    norm, _ = pipeline.load_normalised(args.file, **input_options(args))
    result = pipeline.calibrate(norm, model=args.model, field_strength=args.field)
    text = calibration_report(result.calibration, result.residual_before_pct, result.messages)
    if args.output == "-":
        calfile.save(result.calibration, "-")
        import sys
        sys.stderr.write(text)
    else:
        print(text, end="")
        if args.output:
            calfile.save(result.calibration, args.output, inputs=(args.file,))
            print(f"wrote {args.output}")
    return 0
