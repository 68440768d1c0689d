"""The demo: calibrate the bundled BROAD trial, compute heading, score it.

Used by ``ecompass demo`` and ``make demo``.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np

from . import pipeline
from .evaluate import heading_error, quasi_static
from .report import calibration_report

#: Conventions of the bundled file (see ``data/README.md``).
DEMO_CONVENTIONS = dict(accel_convention="specific-force", mag_units="gauss", accel_units="g",
                        frame="z-up")
#: Compare only where +x is within this of level: heading of +x is ill-defined near vertical.
MAX_X_ELEVATION_DEG = 40.0


def demo_path() -> str:
    """Path of the bundled demo CSV."""
    return str(resources.files("ecompass") / "data" / "broad_01_demo.csv")


@dataclass
class DemoResult:
    run: pipeline.CalibrationRun
    heading: pipeline.HeadingResult
    error_raw: object
    error_cal: object
    quasi_static: int

    def text(self) -> str:
        r = self.run
        out = ["== 1. calibrate: " + demo_path(),
               calibration_report(r.calibration, r.residual_before_pct, r.messages).rstrip(),
               "== 2. heading: " + f"{len(self.heading.t)} rows, {self.heading.unusable} unusable",
               f"== 3. error against the optical reference on {self.quasi_static} quasi-static samples "
               f"(|a| within 0.02 g of 1 g, rate < 1 rad/s, +x within {MAX_X_ELEVATION_DEG:.0f} deg of level)",
               "   uncalibrated: " + self.error_raw.line(),
               "   calibrated:   " + self.error_cal.line()]
        return "\n".join(out) + "\n"


def run_demo(model: str = "auto") -> DemoResult:
    """Calibrate the demo data with ``model`` and score the heading."""
    path = demo_path()
    norm, _ = pipeline.load_normalised(path, **DEMO_CONVENTIONS)
    ref = np.genfromtxt(path, delimiter=",", names=True)
    run = pipeline.calibrate(norm, model=model)
    head = pipeline.compute_heading(norm, run.calibration)
    raw = pipeline.compute_heading(norm, None)
    qs = quasi_static(norm.down, norm.gyro) & (np.abs(ref["ref_x_elevation_deg"]) < MAX_X_ELEVATION_DEG)
    return DemoResult(run, head, heading_error(raw.heading_deg, ref["ref_heading_x_deg"], qs),
                      heading_error(head.heading_deg, ref["ref_heading_x_deg"], qs), int(qs.sum()))


def demo_report(res: DemoResult, out_dir: str) -> list:
    """Write the demo's HTML report to ``out_dir/report.html``; returns the lines to print.

    Without plotly (extra ``report``) it says so instead.
    """
    import os

    from . import report_pages
    from .errors import UserError

    from .reference import load_reference

    path = os.path.join(out_dir, "report.html")
    hpath = os.path.join(out_dir, "heading.html")
    try:
        view = report_pages.run_view(res.run, demo_path())
        lines = report_pages.calibration_outputs(view, calibration_report(
            res.run.calibration, res.run.residual_before_pct, res.run.messages), path)
        ref = load_reference("ref_heading_x_deg", demo_path(), res.heading.t)
        lines += report_pages.heading_outputs(res.heading, res.run.normalised, demo_path(), res.run.calibration,
                                              "calibration.json", ref, html_path=hpath)
    except UserError as e:
        return [f"note: no HTML report: {e}"]
    return lines + [f"report: {os.path.abspath(path)}", f"heading report: {os.path.abspath(hpath)}"]
