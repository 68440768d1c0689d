"""Build the package's compiled column kernels (c/host/columns.c, fixed_text.c, fit_rows.c) at install.

Everything else is in pyproject.toml. The kernels are a plain C library that
ecompass.compiled loads with ctypes (no Python C API), built like an
extension so that pip compiles them for the target interpreter. The build is
optional: without a C compiler the install goes on and the numpy code runs.
"""
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildPlainC(build_ext):
    """No ``PyInit_`` export (it is not a Python module); no contraction of a*b+c into FMA."""

    def get_export_symbols(self, ext):
        return []

    def build_extensions(self):
        # The same operations in the same order as the numpy code: no fused multiply-add.
        flags = ["/O2", "/fp:precise"] if self.compiler.compiler_type == "msvc" else \
            ["-O3", "-std=c99", "-fno-math-errno", "-ffp-contract=off"]
        for ext in self.extensions:
            ext.extra_compile_args = flags
        super().build_extensions()


setup(
    ext_modules=[Extension("ecompass._columns", sources=["c/host/columns.c", "c/host/fixed_text.c", "c/host/fit_rows.c"],
                           include_dirs=["c/include"], depends=["c/include/ecompass_columns.h", "c/include/ecompass_fixed_text.h",
                                                                "c/include/ecompass_fit_rows.h", "c/include/ecompass_clones.h"],
                           optional=True)],
    cmdclass={"build_ext": BuildPlainC},
)
