"""`dualsweep calibrate`: the base stations' poses and rotor calibrations from a recording of an object
moved through the room, by one sparse least-squares problem over every station and the object's
trajectory, with its Cramér–Rao bound (docs/calibrate.md)."""
from host.calibrate.problem import CAL_NAMES, StationCalibration
from host.calibrate.samples import CalibrationDataError, Observations, observations, read_streams
from host.calibrate.solve import CalibrationResult, StationEstimate, calibrate

__all__ = ["CAL_NAMES", "CalibrationDataError", "CalibrationResult", "Observations", "StationCalibration",
           "StationEstimate", "calibrate", "observations", "read_streams"]
