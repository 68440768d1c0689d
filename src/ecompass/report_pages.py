"""The calibration and heading reports as HTML pages and as PNG files.

``calibrate --report``, ``ecompass report`` and ``heading --report`` call
these; the figures come from :mod:`ecompass.figures`, the page from
:mod:`ecompass.html_report`.
"""
from __future__ import annotations

from datetime import datetime, timezone

from .atomic import write_text
from .html_report import Section, render


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def calibration_page(view, text: str, title: str | None = None) -> str:
    """The calibration report page.

    Parameters
    ----------
    view : ecompass.figures.calibration.CalibrationView
    text : str
        The text report, as ``ecompass calibrate`` prints it (warnings and
        failure reasons included).
    title : str, optional
    """
    from .figures.calibration import calibration_figures

    lines = [ln for ln in text.splitlines() if ln.startswith(("warning:", "info:"))]
    figs = calibration_figures(view)
    sections = [Section("Warnings and notes", lines=lines or ["no warnings"]),
                Section("Report", text=text),
                Section("Figures", figures=figs)]
    cal = view.calibration
    sub = f"{view.source} · model {cal.model} · {cal.samples} samples · {_now()}"
    return render(title or f"ecompass calibration report: {view.source}", sections, sub)


def write_page(path: str, page: str, inputs=()) -> int:
    """Write a page atomically (never over an input); returns its size in bytes."""
    write_text(path, page, inputs=tuple(i for i in inputs if i))
    return len(page.encode("utf-8"))


def write_pngs(figures, out_dir: str) -> list:
    """Each figure as ``DIR/NN-name.png`` (matplotlib); returns the paths."""
    from .figures.png import save_all

    return save_all(figures, out_dir)
