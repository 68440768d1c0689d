"""The terminal view (rich): coverage map, progress to the level, numbers, guidance, stream health.

It redraws in place (``rich.live.Live``, no full-screen mode), so it
neither flickers nor needs more than a plain terminal, and works over SSH.
"""
from __future__ import annotations

import numpy as np

from ..coverage import BANDS, _CUM
from .engine import LEVELS
from .motioncal import LIMITS


def coverage_map(occupied: np.ndarray) -> list[str]:
    """The 100 equal-area regions as ten text rows, north pole first (``#`` = has samples)."""
    width = max(BANDS) * 2 - 1
    rows = []
    for b, count in enumerate(BANDS):
        cells = " ".join("#" if occupied[_CUM[b] + k] else "." for k in range(count))
        rows.append(cells.center(width))
    return rows


def _f(v, fmt="{:.1f}"):
    return "-" if v is None or not np.isfinite(v) else fmt.format(v)


_CACHE: dict = {}


def render(status, health: dict, target: str, width: int | None = None):
    """A rich renderable of the whole panel.

    The part that changes only at a refit is laid out once per refit (and
    terminal width) and kept as styled text; each redraw then lays out only
    the stream's health line, so a redraw costs little at any input rate.
    """
    from rich.console import Group
    from rich.panel import Panel

    key = (id(status), status.refit, target, width)
    body = _CACHE.get("key") == key and _CACHE.get("body")
    if not body:
        body = _styled_text(_refit_part(status, target), width)
        _CACHE.update(key=key, body=body)
    return Panel(Group(body, _health_line(health)), title="ecompass live", expand=False)


def _styled_text(renderable, width):
    import io

    from rich.console import Console
    from rich.text import Text

    con = Console(width=(width or 110) - 4, file=io.StringIO(), force_terminal=True, color_system="standard")
    with con.capture() as cap:
        con.print(renderable)
    return Text.from_ansi(cap.get().rstrip("\n"))


def _refit_part(status, target):
    from rich.console import Group
    from rich.progress_bar import ProgressBar
    from rich.table import Table
    from rich.text import Text

    st = status
    left = Text("\n".join(coverage_map(st.occupied)), style="cyan")
    mc = st.motioncal or {}
    nums = Table.grid(padding=(0, 1))
    nums.add_column(justify="right", style="bold")
    nums.add_column()
    e = st.heading_error_deg
    nums.add_row("heading error", f"{_f(e, '{:.2f}')} deg at 30 deg tilt (level {_f(st.heading_error_level_deg, '{:.2f}')})")
    nums.add_row("level", f"{st.level or '-'} (good <= {LEVELS['good']} deg, excellent <= {LEVELS['excellent']} deg)")
    for k, label in (("gaps", "gaps"), ("variance", "variance"), ("wobble", "wobble"), ("fit_error", "fit error")):
        v = mc.get(k)
        ok = v is not None and np.isfinite(v) and v < LIMITS[k]
        nums.add_row(label, Text(f"{_f(v)} %  (MotionCal < {LIMITS[k]:g})", style="green" if ok else "yellow"))
    model = st.run.calibration.model if st.run is not None else "-"
    nums.add_row("fit", f"{model}, {st.kept} kept samples, refit {st.refit} in {_f(st.fit_seconds * 1e3, '{:.0f}')} ms")
    top = Table.grid(padding=(0, 3))
    top.add_row(left, nums)
    bar = Table.grid(padding=(0, 1))
    bar.add_row(Text(f"to {target}", style="bold"), ProgressBar(total=1.0, completed=st.progress, width=40),
                Text(f"{100 * st.progress:.0f} %"))
    guide = Text()
    if st.run is None and st.refused:
        guide.append("not yet: ", style="bold yellow")
        guide.append("; ".join(st.refused[:3]) + "\n")
    for m in st.motions:
        guide.append("-> " + m["text"] + "\n", style="bold")
    if not st.motions and st.run is not None:
        guide.append("every region has samples\n", style="green")
    return Group(top, Text(""), bar, guide)


def _health_line(h):
    from rich.text import Text

    sk = h["skipped"]
    health_line = Text(
        f"{h['source']} [{h['state']}] | {h['format']} | {h['rate_hz']:.0f} samples/s | {h['samples']} received"
        + (f", {h['recorded']} recorded" if h["recorded"] is not None else "")
        + f" | skipped {sum(sk.values())} lines ({sk.get('garbage', 0)} garbage, {sk.get('partial', 0)} cut, "
          f"{sk.get('echo', 0)} echo) | reconnects {h['reconnects']}", style="dim")
    return health_line


def render_text(status, health, target, width: int = 110) -> str:
    """The panel as plain text (for logs, tests and the README)."""
    import io

    from rich.console import Console

    con = Console(width=width, record=True, file=io.StringIO(), color_system=None)
    con.print(render(status, health, target, width))
    return con.export_text()
