"""`dualsweep calibrate`: the base stations' poses and rotor calibrations from a recording of an object
moved through the room, by one sparse least-squares problem over every station and the object's
trajectory, with its Cramér–Rao bound (docs/calibrate.md)."""
from importlib import import_module

from host.calibrate.names import CAL_NAMES

# The solver needs scipy, the slowest import of the project (0.4 s): its names load on first use, so
# that every other command (and the `dualsweep` parser, which lists calibrate's options) starts without it.
_LAZY = {"StationCalibration": "problem", "CalibrationDataError": "samples", "Observations": "samples",
         "observations": "samples", "read_streams": "samples", "CalibrationResult": "solve",
         "StationEstimate": "solve", "calibrate": "solve"}

__all__ = ["CAL_NAMES", *sorted(_LAZY)]


def __getattr__(name: str):
    """A solver name, imported from its module when first asked for."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
