"""plotly.js from the installed plotly package: no CDN, works offline.

The report inlines it once per page; a local server (the live view) can
serve the file at :func:`plotly_js_path`.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import UserError


def _plotly():
    try:
        import plotly
    except ImportError:
        raise UserError("the HTML report needs plotly (its JavaScript is inlined into the page); install it "
                        "with pip install 'ecompass[report]'") from None
    return plotly


def plotly_js_path() -> Path:
    """Path of ``plotly.min.js`` inside the plotly package."""
    p = Path(_plotly().__file__).parent / "package_data" / "plotly.min.js"
    if not p.is_file():
        raise UserError(f"the plotly package has no {p}; reinstall it with pip install 'ecompass[report]'")
    return p


def plotly_js() -> str:
    """The text of ``plotly.min.js``."""
    return plotly_js_path().read_text(encoding="utf-8")


def plotly_version() -> str:
    """Version of the plotly Python package (its plotly.js is bundled with it)."""
    return str(getattr(_plotly(), "__version__", "unknown"))
