"""The native parts: C compiled through cffi while `pip install` builds the project.

Each layer that has one keeps its C and its cffi builder in its own ``native/`` folder and lists the
builder here. A native part is optional: with no C compiler (or a failed build) the install goes on
with a warning and the pure-Python code runs: the boards give the same bytes, the host's tracker poses
equal to 1e-9 (numpy sums in its own order; each native part's tests say how that is checked).
Configuration stays in pyproject.toml; this file only adds the builds.
"""
import sys

from setuptools import setup
from setuptools.command.build_ext import build_ext

NATIVE = [
    "firmware_model/native/build.py:ffibuilder",  # the board's chip and firmware core (firmware_model/native)
    "host/native/build.py:ffibuilder",            # the tracker's EKF algebra and the pose solve's Gauss-Newton (host/native)
]


class OptionalBuildExt(build_ext):
    """build_ext that turns a failed native build into a warning: the pure-Python code takes over."""

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as error:  # a missing compiler raises from distutils, setuptools or the OS
            print(f"warning: the native part {ext.name} was not built ({error}); its pure-Python code runs "
                  f"instead, more slowly (the same board bytes; host poses equal to 1e-9)", file=sys.stderr)


setup(cffi_modules=NATIVE, cmdclass={"build_ext": OptionalBuildExt})
