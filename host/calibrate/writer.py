"""The calibration as TOML: a `[host]` table with one `[[host.stations]]` per station (id, position_m,
orientation [w, x, y, z] station -> room, and `[host.stations.calibration]`), every estimate commented
with its 1-sigma (Cramér–Rao) and each station's residual."""
from __future__ import annotations

import math

import numpy as np

from host.geometry import quaternion_from_rotation

from .names import CAL_NAMES
from .solve import CalibrationResult, StationEstimate


def _num(v: float) -> str:
    return repr(float(v))


def _sd(est: StationEstimate, slot: int) -> float:
    return math.sqrt(max(float(est.covariance[slot, slot]), 0.0))


def _pair_comment(est: StationEstimate, names: tuple[str, str], free: tuple[str, ...], unit: float, label: str) -> str:
    parts = []
    for n in names:
        if n in free:
            parts.append(f"{_sd(est, 6 + CAL_NAMES.index(n)) / unit:.3g}")
        else:
            parts.append("held")
    return f"  # 1-sigma {' / '.join(parts)} {label}"


def station_table(est: StationEstimate, free: tuple[str, ...], reference: bool) -> str:
    """One `[[host.stations]]` entry."""
    q = quaternion_from_rotation(est.rotation)
    cal = est.calibration
    pos_sd = [_sd(est, i) * 1e3 for i in range(3)]
    rot_sd = [_sd(est, i) * 1e3 for i in range(3, 6)]
    lines = ["[[host.stations]]", f"id = {est.station_id}"]
    if reference:
        lines.append("# the reference (the gauge): its pose is the room frame's definition, not an estimate")
    lines += [
        f"position_m = [{', '.join(_num(v) for v in est.position)}]"
        + ("" if reference else f"  # 1-sigma {' / '.join(f'{s:.3g}' for s in pos_sd)} mm (room x / y / z)"),
        f"orientation = [{', '.join(_num(v) for v in q)}]"
        + ("" if reference else f"  # 1-sigma {' / '.join(f'{s:.3g}' for s in rot_sd)} mrad (rotation about room x / y / z)"),
        f"# residual rms: azimuth {est.residual_rms[0] * 1e6:.3g} urad, elevation {est.residual_rms[1] * 1e6:.3g} "
        f"urad over {est.angles[0]} + {est.angles[1]} angles ({est.rejected} rejected as outliers)",
        f"# noise: independent {est.noise_white[0] * 1e6:.3g} / {est.noise_white[1] * 1e6:.3g} urad, shared per "
        f"sweep {est.noise_shared[0] * 1e6:.3g} / {est.noise_shared[1] * 1e6:.3g} urad (azimuth / elevation)",
        "[host.stations.calibration]",
        f"offset_r1 = [{', '.join(_num(v) for v in cal.offset_r1)}]  # held (the station's position defines it)",
        f"offset_r2 = [{', '.join(_num(v) for v in cal.offset_r2)}]"
        + ("  # y: 1-sigma " + f"{_sd(est, 6) * 1e3:.3g} mm; x, z held" if "offset_r2_y" in free else "  # held"),
        f"tilt = [{_num(cal.tilt[0])}, {_num(cal.tilt[1])}]" + _pair_comment(est, ("tilt_az", "tilt_el"), free, 1e-3, "mrad"),
        f"phase = [{_num(cal.phase[0])}, {_num(cal.phase[1])}]" + _pair_comment(est, ("phase_az", "phase_el"), free, 1e-3, "mrad"),
        f"gib_sin = [{_num(cal.gib_sin[0])}, {_num(cal.gib_sin[1])}]"
        + _pair_comment(est, ("gib_sin_az", "gib_sin_el"), free, 1e-3, "mrad"),
        f"gib_cos = [{_num(cal.gib_cos[0])}, {_num(cal.gib_cos[1])}]"
        + _pair_comment(est, ("gib_cos_az", "gib_cos_el"), free, 1e-3, "mrad"),
    ]
    return "\n".join(lines)


def stations_toml(result: CalibrationResult, source: str) -> str:
    """The whole file: a header saying where it came from, then every station."""
    head = [f"# Base stations estimated by `dualsweep calibrate` from {source}.",
            f"# {result.angles} angles used, {result.rejected} rejected; trajectory spline: {result.knots} "
            f"control poses, {result.spacing_s * 1e3:.1f} ms apart.",
            "# Estimated rotor terms: " + (", ".join(result.free) if result.free else
                                            "none (held at each station's broadcast)") + ".",
            "# 1-sigma values are the Cramér–Rao bound of this problem at the solution.",
            "", "[host]", ""]
    body = [station_table(s, result.free, i == result.reference) for i, s in enumerate(result.stations)]
    return "\n".join(head) + "\n\n".join(body) + "\n"


def summary_lines(result: CalibrationResult) -> list[str]:
    """A short human report, one line per station and a header."""
    out = [f"calibrated {len(result.stations)} station(s) from {result.angles} angles ({result.rejected} "
           f"outliers rejected, {result.rounds} rounds)"]
    for i, s in enumerate(result.stations):
        sd = np.sqrt(np.maximum(np.diag(s.covariance), 0))
        where = "reference (room frame)" if i == result.reference else (
            f"at [{', '.join(f'{v:.4f}' for v in s.position)}] m +- [{', '.join(f'{v * 1e3:.2f}' for v in sd[:3])}] mm, "
            f"rotation +- [{', '.join(f'{v * 1e3:.3f}' for v in sd[3:6])}] mrad")
        out.append(f"  station {s.station_id}: {where}; residual {s.residual_rms[0] * 1e6:.2f} / "
                   f"{s.residual_rms[1] * 1e6:.2f} urad (az / el)")
    return out
