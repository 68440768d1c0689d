"""``ecompass demo``: calibrate, report and score heading on bundled real data."""
from __future__ import annotations

import os

from ..atomic import check_output, write_text
from ..errors import UserError
from ..names import MODELS
from . import lazy

calfile, pipeline = lazy.module("ecompass.calfile"), lazy.module("ecompass.pipeline")
demo_report, run_demo = lazy.function("ecompass.demo", "demo_report"), lazy.function("ecompass.demo", "run_demo")


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the whole pipeline on the bundled BROAD trial and score it",
                       description="Calibrate the bundled BROAD trial 01 (CC BY 4.0, Laidig et al. 2021), print "
                                   "the report, compute heading and print its error against the optical reference.")
    p.add_argument("--model", default="auto", choices=list(MODELS))
    p.add_argument("--out", metavar="DIR", help="also write calibration.json, heading.csv and the HTML reports "
                                                "report.html and heading.html (when plotly is installed) into DIR")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.out:
        _make_out_dir(args.out)
    res = run_demo(model=args.model)
    print(res.text(), end="")
    if args.out:
        cal_path = os.path.join(args.out, "calibration.json")
        calfile.save(res.run.calibration, cal_path)
        write_text(os.path.join(args.out, "heading.csv"), pipeline.format_csv(res.heading.columns()))
        print(f"wrote {cal_path} and {os.path.join(args.out, 'heading.csv')}")
        for line in demo_report(res, args.out):
            print(line)
    return 0


def _make_out_dir(out: str) -> None:
    """Create ``--out`` (before the demo runs) or refuse it in one line."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise UserError(f"--out {out}: is a file, not a folder; give a folder name (it is created if missing)")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise UserError(f"--out {out}: cannot create the folder ({e.strerror}); choose another --out") from None
    for name in ("calibration.json", "heading.csv", "report.html", "heading.html"):
        check_output(os.path.join(out, name))
