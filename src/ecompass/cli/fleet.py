"""``ecompass fleet PATH... --out fleet.parquet [--report fleet.html]``."""
from __future__ import annotations

from ..names import MODELS
from .options import say


def register(sub) -> None:
    p = sub.add_parser(
        "fleet", help="compass health of every log in folders or globs, on a Dask cluster",
        description="Check the compass of every flight log under the PATHs (ULog, DataFlash, ROS bags; folders "
                    "are searched recursively): field against the World Magnetic Model at the log's GPS position "
                    "and date, the onboard calibration, a fresh calibration, motor interference and heading "
                    "against the gyro, with a verdict (ok, warn, fail, unreadable) and the reasons. One row per "
                    "log and magnetometer, written as Parquet partitions as results complete; a rerun skips "
                    "logs whose content is already in the output.")
    p.add_argument("paths", nargs="+", metavar="PATH", help="log files, folders or globs")
    p.add_argument("--out", required=True, metavar="FLEET.parquet", help="output folder of Parquet partitions")
    p.add_argument("--report", metavar="FLEET.html", help="also write a self-contained HTML report")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask scheduler (default: a local "
                                                                  "cluster, one worker process per core)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes of the local cluster")
    p.add_argument("--force", action="store_true", help="redo logs already in the output")
    p.add_argument("--model", default="auto", choices=list(MODELS), help="model of the fresh calibrations")
    p.add_argument("--all-formats", action="store_true", help="also read tables (CSV, .npy, Parquet)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..fleet import engine

    if args.workers is not None and args.scheduler:
        say("note: --workers is for the local cluster; the cluster at --scheduler has its own workers")
    res = engine.run_fleet(args.paths, args.out, scheduler=args.scheduler, workers=args.workers, force=args.force,
                           model=args.model, progress=not args.no_progress, all_formats=args.all_formats)
    for line in res.lines():
        print(line)
    print(f"wrote {args.out}")
    if args.report:
        from ..fleet.report import write_report

        write_report(args.out, args.report)
        print(f"wrote {args.report}")
    return 0
