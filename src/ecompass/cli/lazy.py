"""Library modules and functions for the commands, imported when first used.

``ecompass --help`` builds every command's parser; loading the library (numpy,
pyarrow, scipy ...) only when a command runs keeps that start-up short. The
stand-ins import through :func:`importlib.import_module` on every use (under
the import lock: safe from the live command's threads) and never put a
half-loaded module into ``sys.modules``.
"""
from __future__ import annotations

import importlib


class _Module:
    """Module ``name``: attribute access imports it (once; later accesses find it loaded)."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str):
        return getattr(importlib.import_module(self._name), attr)

    def __repr__(self) -> str:
        return f"<lazy module {self._name}>"


def module(name: str) -> _Module:
    """Module ``name`` (absolute), imported at its first attribute access."""
    return _Module(name)


def function(module_name: str, name: str):
    """Function ``name`` of ``module_name``, imported at the first call."""
    def call(*args, **kwargs):
        return getattr(importlib.import_module(module_name), name)(*args, **kwargs)
    call.__name__ = name
    return call
