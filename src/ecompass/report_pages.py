"""The calibration and heading reports as HTML pages and as PNG files.

``calibrate --report/--plot``, ``ecompass report`` and ``heading
--report/--plot`` call these; the figures come from
:mod:`ecompass.figures`, the page from :mod:`ecompass.html_report`. Each
function returns the lines to print (what was written, its size).
"""
from __future__ import annotations

import os
from datetime import datetime, timezone

import numpy as np

from .atomic import write_text
from .html_report import Section, render


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def _warning_lines(text: str) -> list:
    return [ln for ln in text.splitlines() if ln.startswith(("warning:", "info:", "note:"))]


def write_page(path: str, page: str, inputs=()) -> int:
    """Write a page atomically (never over an input); returns its size in bytes."""
    write_text(path, page, inputs=tuple(i for i in inputs if i))
    return len(page.encode("utf-8"))


def _outputs(figures, sections, title, subtitle, html_path, png_dir, inputs) -> list:
    out = []
    if html_path:
        size = write_page(html_path, render(title, sections, subtitle), inputs)
        out.append(f"wrote the report {html_path} ({size / 1e6:.1f} MB, self-contained)")
    if png_dir:
        from .figures.png import save_all

        files = save_all(figures, png_dir)
        out.append(f"wrote {len(files)} figures to {png_dir}")
    return out


def calibration_outputs(view, text: str, html_path=None, png_dir=None, inputs=()) -> list:
    """The calibration report page and/or its PNG figures.

    Parameters
    ----------
    view : ecompass.figures.calibration.CalibrationView
    text : str
        The text report as ``ecompass calibrate`` prints it (its warnings are listed first).
    html_path : str, optional
        Page to write.
    png_dir : str, optional
        Directory for the PNG files.
    inputs : tuple of str
        Input files (never overwritten).
    """
    from .figures.calibration import calibration_figures

    figs = calibration_figures(view)
    sections = [Section("Warnings and notes", lines=_warning_lines(text) or ["no warnings"]),
                Section("Report", text=text), Section("Figures", figures=figs)]
    cal = view.calibration
    sub = f"{view.source} · model {cal.model} · {cal.samples} samples · {_now()}"
    return _outputs(figs, sections, f"ecompass calibration report: {os.path.basename(view.source)}", sub,
                    html_path, png_dir, inputs)


def refusal_outputs(norm, source: str, summary: str, reasons: list, messages: list, html_path=None,
                    png_dir=None, inputs=()) -> list:
    """The report of a refused calibration: the failure reasons as printed, and the raw data's figures."""
    from .figures.calibration import refusal_figures

    figs = refusal_figures(norm.t, norm.down, norm.mag)
    text = "\n".join([f"note: {m}" for m in messages] + [f"error: {source}: {summary}; no calibration written"]
                     + [f"  - {r}" for r in reasons])
    sections = [Section("Why there is no calibration", lines=[f"warning: {r}" for r in reasons]),
                Section("Report", text=text), Section("Figures", figures=figs)]
    return _outputs(figs, sections, f"ecompass calibration refused: {os.path.basename(source)}",
                    f"{source} · {_now()}", html_path, png_dir, inputs)


def run_view(run, source: str, inclination_deg=None):
    """The figures' view of a calibration made in this run."""
    from .figures.calibration import from_run

    return from_run(run, inclination_deg, source)


def file_view(cal, norm, source: str, inclination_deg=None):
    """The figures' view of an existing calibration on a data file (``ecompass report CAL.json FILE``)."""
    from .figures.calibration import from_calibration

    return from_calibration(cal, norm, inclination_deg, source)


def calibration_file_outputs(cal, cal_path: str, text: str, html_path=None, png_dir=None) -> list:
    """The report of a calibration file without its data: text, warnings, tables and the stored numbers."""
    from .figures.calibration import selection_figure, tilt_error_figure

    figs = [tilt_error_figure(cal), selection_figure(cal)]
    sections = [Section("Warnings and notes", lines=_warning_lines(text) or ["no warnings"]),
                Section("Report", text=text),
                Section("Figures", lines=["info: give the data file (ecompass report CAL.json FILE) for the "
                                          "point, coverage, |m|, dip and residual figures"], figures=figs)]
    return _outputs(figs, sections, f"ecompass calibration report: {os.path.basename(cal_path)}",
                    f"{cal_path} · model {cal.model} · {_now()}", html_path, png_dir, (cal_path,))


def heading_outputs(res, norm, source: str, cal=None, cal_path=None, reference=None, lines=(),
                    html_path=None, png_dir=None, inputs=()) -> list:
    """The heading report page and/or its PNG figures.

    Parameters
    ----------
    res : object
        The heading result (``t, heading_deg, roll_deg, pitch_deg``; a fused
        run also ``static_heading_deg``, ``mag_disturbed``, ``method``).
    norm : ecompass.normalise.Normalised
    source : str
        Data file.
    cal : ecompass.calfile.Calibration, optional
    cal_path : str, optional
    reference : ecompass.reference.Reference, optional
    lines : sequence of str
        Notes and warnings as printed (``note:``/``warning:`` lines).
    html_path, png_dir : str, optional
    inputs : tuple of str
    """
    from .figures.heading import from_result, heading_figures

    view = from_result(res, norm, cal, reference, source)
    figs = heading_figures(view)
    n = len(view.t)
    ok = int(np.isfinite(view.heading_deg).sum())
    text = [f"data: {source}", f"rows: {n}, with a heading: {ok}, unusable (NaN): {n - ok}",
            f"method: {view.method}",
            "calibration: " + (f"{cal_path} (model {cal.model}, field {cal.field_strength:.4f} G)" if cal is not None
                               else "none (the field is used as it is)")]
    text += [str(ln) for ln in lines]
    for f in figs:
        text += [f"{f.name}: {nt}" for nt in f.notes]
    text = "\n".join(text) + "\n"
    sections = [Section("Warnings and notes", lines=_warning_lines(text) or ["no warnings"]),
                Section("Summary", text=text), Section("Figures", figures=figs)]
    return _outputs(figs, sections, f"ecompass heading report: {os.path.basename(source)}",
                    f"{source} · {view.method} · {_now()}", html_path, png_dir, inputs)


def heading_report(path: str, cal, cal_path, options: dict, inclination_deg=None, reference=None,
                   html_path=None, png_dir=None, inputs=(), result=None, norm=None, lines=()) -> list:
    """Read ``path`` whole (the report draws the whole run) and write its heading report.

    ``heading`` itself streams the file in chunks; a report needs every row
    at once (thinned for drawing), so it reads the file again here, with the
    same conventions and checks (:func:`ecompass.pipeline.load_for_heading`).

    Parameters
    ----------
    path : str
        Data file.
    cal : ecompass.calfile.Calibration or None
    cal_path : str or None
    options : dict
        Convention and reader options, as for :func:`ecompass.pipeline.load_normalised`.
    inclination_deg : float, optional
        Degrees, positive down.
    reference : str or ecompass.reference.ReferenceSource, optional
        ``--reference`` SPEC (:mod:`ecompass.reference`), or the SPEC already checked.
    html_path, png_dir : str, optional
    inputs : tuple of str
    result, norm : optional
        A run already computed on the whole file (a fused run: ``method``,
        ``static_heading_deg`` and ``mag_disturbed`` are drawn) and its
        normalised data; the file is then not read again.
    lines : sequence of str
        Notes and warnings printed for ``result``.
    """
    from . import pipeline
    from .reference import load_reference

    if result is not None and norm is not None:
        ref = load_reference(reference, path, result.t) if reference else None
        return heading_outputs(result, norm, path, cal, cal_path, ref, list(lines), html_path, png_dir, inputs)
    if cal is None:
        norm, _ = pipeline.load_normalised(path, inclination_deg=inclination_deg, **options)
        notes, warnings = [], []
    else:
        norm, _, cal, notes = pipeline.load_for_heading(path, cal, cal_path or "the calibration",
                                                        inclination_deg=inclination_deg, **options)
        warnings = pipeline.check_calibration(norm, cal, path, cal_path or "the calibration",
                                              inclination_deg=inclination_deg)
    res = pipeline.compute_heading(norm, cal)
    ref = load_reference(reference, path, res.t) if reference else None
    lines = ["note: " + m for m in norm.messages + notes] + ["warning: " + w for w in warnings]
    return heading_outputs(res, norm, path, cal, cal_path, ref, lines, html_path, png_dir, inputs)
