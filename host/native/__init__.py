"""The host's compiled parts, through cffi: the tracker's EKF algebra (host/native/ekf.c), a Sweep
frame's pulses to angles and times for the pipeline's steady path (host/native/sweep.c) and the pose
solve's normal equations and Gauss–Newton (host/native/solver.c).

Optional: ``library()`` is None when the extension was not built (no compiler at install) or the
environment sets DUALSWEEP_PURE_PYTHON=1; host/ekf.py and host/filter.py's numpy code, the
pipeline's decoded-Sweep path and host/solvers/scalar.py's Python then run, and they are the
reference the C is tested against (tests/host/test_native_ekf*.py,
tests/host/test_pipeline_fastpath_native.py, tests/host/test_native_solver.py: the solver bit for bit).
"""
from __future__ import annotations

import os

try:
    from host.native import _ekf
except ImportError:     # not built: the pure-Python code runs
    _ekf = None

PURE_PYTHON_VARIABLE = "DUALSWEEP_PURE_PYTHON"


def pure_python_requested() -> bool:
    """True when the environment asks for the pure-Python code (DUALSWEEP_PURE_PYTHON set, not 0)."""
    return os.environ.get(PURE_PYTHON_VARIABLE, "") not in ("", "0")


def library():
    """The compiled EKF module (its ``ffi`` and ``lib``), or None: not built, or pure Python asked for.
    Read when a tracker is made, so one process can run both (the tests compare them)."""
    if _ekf is None or pure_python_requested():
        return None
    return _ekf
