"""PNG figures (matplotlib): every caption's drawn extent lies inside the figure, clear of the panels."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import shared
from ecompass import pipeline
from ecompass.figures.heading import from_result, heading_figures
from ecompass.figures.model import Figure, Panel, Trace
from ecompass.reference import load_reference

pytest.importorskip("matplotlib")
from ecompass.figures import png  # noqa: E402  (matplotlib needed)


def _caption_inside(fig: Figure):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    mf = png.render(fig)
    if not isinstance(mf.canvas, FigureCanvasAgg):
        FigureCanvasAgg(mf)          # what savefig(..., format="png") draws with
    mf.canvas.draw()                 # the layout engine runs on draw
    r = mf.canvas.get_renderer()
    want = " ".join(" ".join([fig.caption, *fig.key]).split())
    cap = [t for t in mf.texts if t.get_text().replace("\n", " ") == want]
    assert len(cap) == 1, [t.get_text() for t in mf.texts]
    box, page = cap[0].get_window_extent(r), mf.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, (box, page)
    for ax in mf.axes:               # and under the panels, not over their tick labels
        assert box.y1 <= ax.get_tightbbox(r).y0 + 1, (fig.name, box, ax.get_tightbbox(r))
    return cap[0].get_text()


def test_captions_of_the_broad_32_heading_figures_fit():
    path = str(shared("broad/32_disturbed_attached_magnet_1cm.csv"))
    norm, _ = pipeline.load_normalised(path)
    res = pipeline.compute_heading(norm, None)
    ref = load_reference(str(shared("broad/32_disturbed_attached_magnet_1cm_truth.csv")), path, res.t)
    figs = heading_figures(from_result(res, norm, None, ref, path))
    assert [f.name for f in figs] == ["heading", "attitude", "error"]
    for f in figs:
        _caption_inside(f)


def test_the_coverage_key_fits_under_its_caption():
    from ecompass.figures.calibration import coverage_map
    from ecompass.figures.data import coverage_cells
    from ecompass.motion_needed import motions_for_field

    rng = np.random.default_rng(0)
    u = rng.normal(size=(3000, 3))
    u = u[np.abs(u[:, 1]) < 0.7 * np.linalg.norm(u, axis=1)]        # two empty caps, around +y and -y
    fig = coverage_map(coverage_cells(u), "test", motions_for_field(u, 60.0))
    assert len(fig.key) >= 2
    text = _caption_inside(fig)
    assert all(k.split(":")[1].strip()[:10] in text.replace("\n", " ") for k in fig.key)


@pytest.mark.parametrize("panels", [1, 2])
def test_a_long_caption_is_wrapped_to_the_width(panels):
    words = "the caption of a figure with Wide letters WWWW MMMM and many words " * 12
    p = Panel("2d", "", xlabel="x", ylabel="y", traces=[Trace("line", "a", "#000000", np.arange(3.0), np.arange(3.0))])
    text = _caption_inside(Figure("long", "A long caption", words.strip(), [p] * panels))
    assert text.count("\n") >= 2 // panels
