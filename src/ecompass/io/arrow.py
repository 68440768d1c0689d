"""pyarrow, imported without the cloudpickle import it does not use.

``pyarrow.lib`` imports cloudpickle when it is installed (dask installs it),
then binds the standard ``pickle`` over that same name a few lines later
(``types.pxi``), so cloudpickle is loaded for nothing: about 12 ms of a small
command's start-up (``ecompass inspect``). :func:`load_pyarrow` hides it for
the duration of pyarrow's first import, unless something already loaded it.
"""
from __future__ import annotations

import sys


def load_pyarrow():
    """Import and return :mod:`pyarrow` (the first time without cloudpickle)."""
    if "pyarrow" not in sys.modules and "cloudpickle" not in sys.modules:
        sys.modules["cloudpickle"] = None      # "import cloudpickle" raises ImportError: pyarrow takes pickle
        try:
            import pyarrow
        finally:
            if "cloudpickle" in sys.modules and sys.modules["cloudpickle"] is None:
                del sys.modules["cloudpickle"]
        return pyarrow
    import pyarrow

    return pyarrow
