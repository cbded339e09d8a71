"""The rotor calibration terms `dualsweep calibrate` can estimate (host/calibrate/problem.py's order)."""

CAL_NAMES = ("offset_r2_y", "tilt_az", "tilt_el", "phase_az", "phase_el",
             "gib_sin_az", "gib_sin_el", "gib_cos_az", "gib_cos_el")
