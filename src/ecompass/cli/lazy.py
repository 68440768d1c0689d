"""Library modules and functions for the commands, imported when first used.

``ecompass --help`` builds every command's parser; loading the library (numpy,
pyarrow, scipy ...) only when a command runs keeps that start-up short.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys


def module(name: str):
    """Module ``name`` (absolute), executed on its first attribute access."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    loader.exec_module(mod)
    parent, _, child = name.rpartition(".")
    setattr(sys.modules[parent], child, mod)
    return mod


def function(module_name: str, name: str):
    """Function ``name`` of ``module_name``, imported at the first call."""
    def call(*args, **kwargs):
        return getattr(importlib.import_module(module_name), name)(*args, **kwargs)
    call.__name__ = name
    return call
