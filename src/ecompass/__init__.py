"""ecompass."""
__version__ = "0.1.0"


def __getattr__(name):
    # ecompass.fuse without importing numpy and vqf on a bare "import ecompass".
    if name == "fuse":
        from .fusion import fuse

        return fuse
    raise AttributeError(f"module 'ecompass' has no attribute {name!r}")
