"""Matplotlib figures for the application note's 2-D method (:mod:`ecompass.compat`).

matplotlib is optional (``pip install ecompass[plot]``) and imported only when
a figure is drawn.

Where figures go
----------------
A :class:`FigureWriter` collects the figures of one call. With an output
directory, or when no display is available (no ``DISPLAY`` or
``WAYLAND_DISPLAY`` on Linux, or a non-interactive matplotlib backend), each
figure is written as a PNG file, named ``NN-stage-what.png``, to that
directory (default ``./ecompass-plots``, created if needed) and
:meth:`FigureWriter.finish` returns the paths. Otherwise the figures are
shown on screen, as the MATLAB scripts did, and ``finish`` returns ``[]``.

For the command line, :func:`write_note_figures` runs the whole method on
two arrays and returns the files written.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np

from .errors import UserError

#: Directory used when figures must be written and none was given.
DEFAULT_PLOT_DIR = "ecompass-plots"


def _have_display() -> bool:
    if sys.platform in ("win32", "darwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _matplotlib():
    try:
        import matplotlib
    except ImportError:
        raise UserError("plotting needs matplotlib; install it with "
                        "pip install 'ecompass[plot]' or pip install matplotlib") from None
    return matplotlib


class FigureWriter:
    """Collects the figures of one call and writes or shows them.

    Parameters
    ----------
    out_dir : str or os.PathLike, optional
        Directory for PNG files. If None, figures are shown when a display is
        available and written to :data:`DEFAULT_PLOT_DIR` otherwise.
    show : bool, optional
        Force showing (True) or writing (False); default decided as above.
    dpi : int, default 100
        Resolution of the PNG files, dots per inch.

    Attributes
    ----------
    prefix : str
        Stage name put into the next file names (``"cal"``, ``"sens"``).
    files : list of str
        Files written so far.
    """

    def __init__(self, out_dir=None, show: bool | None = None, dpi: int = 100):
        mpl = _matplotlib()
        if show is None:
            show = out_dir is None and _have_display()
        if show:
            import matplotlib.pyplot as plt

            backend = str(plt.get_backend()).lower()
            if backend in ("agg", "pdf", "ps", "svg", "cairo", "template", "pgf") \
                    or "inline" in backend:
                show = False
        self.show = bool(show)
        self.out_dir = Path(out_dir if out_dir is not None else DEFAULT_PLOT_DIR)
        self.dpi = int(dpi)
        self.prefix = ""
        self.files: list[str] = []
        self._count = 0
        self._figs: list = []
        self._mpl = mpl

    def figure(self, name: str, nrows: int = 1, ncols: int = 1, title: str = ""):
        """A new figure with a grid of axes; it is saved by :meth:`finish`.

        Returns
        -------
        fig : matplotlib.figure.Figure
        axes : numpy.ndarray of matplotlib.axes.Axes, shape (nrows, ncols), flattened
        """
        size = (5.0 * ncols + 1.0, 4.0 * nrows + 0.5)
        if self.show:
            import matplotlib.pyplot as plt

            fig = plt.figure(figsize=size, layout="constrained")
        else:
            # a bare Figure renders with Agg whatever the pyplot backend
            from matplotlib.figure import Figure

            fig = Figure(figsize=size, layout="constrained")
        axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
        if title:
            fig.suptitle(title)
        self._count += 1
        stem = "-".join(p for p in (f"{self._count:02d}", self.prefix, name) if p)
        fig._ecompass_stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", stem)
        self._figs.append(fig)
        return fig, axes

    def finish(self) -> list[str]:
        """Write (or show) every figure; return the files written."""
        figs, self._figs = self._figs, []
        if self.show:
            import matplotlib.pyplot as plt

            plt.show()
            for fig in figs:
                plt.close(fig)
            return []
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create the plot directory {self.out_dir}: {exc.strerror}") from None
        for fig in figs:
            path = self.out_dir / (fig._ecompass_stem + ".png")
            try:
                fig.savefig(path, dpi=self.dpi)
            except OSError as exc:
                raise UserError(f"cannot write {path}: {exc.strerror}") from None
            self.files.append(str(path))
        return list(self.files)


# ------------------------------------------------------------------ drawing


def _yx(ax, x, y, title, label="my vs. mx", **kw):
    ax.plot(x, y, ".", markersize=2, label=label, **kw)
    ax.set_xlabel("mx (Gauss)")
    ax.set_ylabel("my (Gauss)")
    ax.set_title(title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def _magnitude(ax, x, y, title):
    ax.plot(np.hypot(x, y), linewidth=0.8)
    ax.set_xlabel("sample")
    ax.set_ylabel("magnitude (Gauss)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)


def _heading(ax, h, title):
    ax.plot(np.degrees(h), ".", markersize=2)
    ax.set_xlabel("sample")
    ax.set_ylabel("heading (deg)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)


def tilt_figures(w: FigureWriter, raw_mx, raw_my, mx, my, raw_heading, heading,
                 bank, elevation) -> None:
    """Three figures for :func:`ecompass.compat.calc_heading`.

    y against x before and after tilt compensation; heading before and after;
    bank and elevation. Fields in Gauss, angles in radians (drawn in degrees).
    """
    _, ax = w.figure("tilt-y-vs-x", 1, 2, "Tilt compensation: magnetic y vs. x")
    _yx(ax[0], raw_mx, raw_my, "Uncorrected (body axes)")
    _yx(ax[1], mx, my, "Tilt compensated")
    _, ax = w.figure("tilt-heading", 2, 1, "Tilt compensation: heading")
    _heading(ax[0], raw_heading, "Uncorrected heading")
    _heading(ax[1], heading, "Tilt-compensated heading")
    _, ax = w.figure("bank-elevation", 1, 1, "Bank and elevation")
    ax[0].plot(np.degrees(bank), linewidth=0.8, label="bank")
    ax[0].plot(np.degrees(elevation), linewidth=0.8, label="elevation")
    ax[0].set_xlabel("sample")
    ax[0].set_ylabel("angle (deg)")
    ax[0].legend()
    ax[0].grid(True, alpha=0.3)


def hard_iron_figure(w: FigureWriter, mx, my, cx, cy, x_offset, y_offset) -> None:
    """One figure for :func:`ecompass.compat.apply_hard_iron_correction`.

    Uncorrected y against x with the found centre, and the corrected data,
    ideally centred on (0, 0). Gauss.
    """
    _, ax = w.figure("hard-iron", 1, 2, "Hard iron correction")
    _yx(ax[0], mx, my, "Uncorrected hard iron")
    ax[0].plot([x_offset], [y_offset], "rx", markersize=10, label="centre")
    ax[0].plot([0.0], [0.0], "k+", markersize=10, label="(0, 0)")
    ax[0].legend(loc="best", fontsize="small")
    _yx(ax[1], cx, cy, "Corrected hard iron")
    ax[1].plot([0.0], [0.0], "rx", markersize=10)


def soft_iron_id_figures(w: FigureWriter, mx, my, cx, cy, theta, r_major, minor_xy) -> None:
    """Two figures for :func:`ecompass.compat.id_soft_iron_correction`.

    The uncorrected ellipse with its major axis (angle ``theta``, radians,
    length ``r_major``, Gauss) and the minor-axis sample, and its two-cycle
    magnitude; then the corrected circle and its magnitude.
    """
    _, ax = w.figure("soft-iron-uncorrected", 1, 2, "Uncorrected soft iron")
    _yx(ax[0], mx, my, "Uncorrected soft iron")
    c, s = np.cos(theta), np.sin(theta)
    ax[0].plot([-r_major * c, r_major * c], [-r_major * s, r_major * s], "r-", label="major axis")
    qx, qy = minor_xy
    ax[0].plot([-qx, qx], [-qy, qy], "g-", label="minor axis")
    ax[0].legend(loc="best", fontsize="small")
    _magnitude(ax[1], mx, my, "Uncorrected soft iron magnitude")
    _, ax = w.figure("soft-iron-corrected", 1, 2, "Corrected soft iron")
    _yx(ax[0], cx, cy, "Corrected soft iron")
    _magnitude(ax[1], cx, cy, "Corrected soft iron magnitude")


def soft_iron_apply_figure(w: FigureWriter, mx, my, cx, cy) -> None:
    """One four-plot figure for :func:`ecompass.compat.apply_soft_iron_correction`.

    Uncorrected y against x and magnitude, corrected y against x and
    magnitude (Gauss).
    """
    _, ax = w.figure("soft-iron", 2, 2, "Soft iron correction")
    _yx(ax[0], mx, my, "Uncorrected soft iron")
    _magnitude(ax[1], mx, my, "Uncorrected magnitude")
    _yx(ax[2], cx, cy, "Corrected soft iron")
    _magnitude(ax[3], cx, cy, "Corrected magnitude")


def summary_figures(w: FigureWriter, raw_heading, tilt_heading, heading,
                    raw_mx, raw_my, mx, my) -> None:
    """Two figures for :func:`ecompass.compat.mag_cal` on the corrected data.

    Heading (radians, drawn in degrees) uncorrected, tilt-compensated only
    and fully corrected; horizontal magnitude (Gauss) before and after.
    """
    _, ax = w.figure("heading", 1, 1, "Heading before and after calibration")
    ax[0].plot(np.degrees(raw_heading), ".", markersize=2, label="uncorrected")
    ax[0].plot(np.degrees(tilt_heading), ".", markersize=2, label="tilt compensated")
    ax[0].plot(np.degrees(heading), ".", markersize=2, label="tilt, hard and soft iron")
    ax[0].set_xlabel("sample")
    ax[0].set_ylabel("heading (deg)")
    ax[0].legend(loc="best", fontsize="small")
    ax[0].grid(True, alpha=0.3)
    _, ax = w.figure("magnitude", 2, 1, "Horizontal magnitude before and after calibration")
    _magnitude(ax[0], raw_mx, raw_my, "Uncorrected magnitude")
    _magnitude(ax[1], mx, my, "Corrected magnitude")


def write_note_figures(cal_data, sens_data, out_dir) -> list[str]:
    """Run the note's method with plotting and write its figures as PNG files.

    Parameters
    ----------
    cal_data, sens_data : array_like, shape (N, 6)
        ``ax ay az`` (g, gravity convention) and ``mx my mz`` (Gauss), as for
        :func:`ecompass.compat.mag_cal`.
    out_dir : str or os.PathLike
        Directory for the files; created if needed.

    Returns
    -------
    list of str
        Paths of the PNG files written (13).
    """
    from .compat import mag_cal

    return mag_cal(cal_data, sens_data, do_plot=True, plot_dir=out_dir)["figures"]
