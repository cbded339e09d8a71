"""Which base stations see a room point: the fans, the blinker and the photodiode, from the config alone.

A station sees a sensor at p facing n when, for both rotors, the point is in front (angle in [0, pi)),
inside the fan (within fan_half_angle_rad of the central ray) and the laser pulse clears the
comparator; the sync flood clears it too; and the photodiode faces the station within its
fov_half_angle_rad. Noise, drops and occluders aside: the same light levels as the world's
(docs/architecture.md), for a still sensor. `shares` gives the figures docs/architecture.md quotes.
"""
from __future__ import annotations

import math

import numpy as np

from . import frontend, optics
from .config import WorldConfig


def station_sees(config: WorldConfig, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(P, N) whether station k (slot order) sees a still sensor at room point p facing n ((P, 3) each)."""
    laser, bl, fe = config.laser, config.blinker, config.front_end
    gain = fe.transimpedance_ohm * fe.responsivity_a_w * fe.area_m2
    v_hi = fe.threshold_v + fe.hysteresis_v / 2
    sigma_amp = frontend.amplifier_sigma(fe.bandwidth_hz)
    out = np.zeros((len(points), len(config.base_stations)), bool)
    for k, bs in enumerate(config.base_stations):
        R, t = bs.rotation, np.array(bs.position_m)
        q0, n = (points - t) @ R, normals @ R
        ok = np.ones(len(points), bool)
        for axis, rotor in enumerate((bs.azimuth_rotor, bs.elevation_rotor)):
            q = q0 - np.array(rotor.axis_offset_m)
            r = np.linalg.norm(q, axis=-1)
            angle = optics.plane_angle(q, axis, rotor.fan_tilt_rad)
            cos_inc = -np.sum(n * q, -1) / r
            speed = abs(math.cos(rotor.fan_tilt_rad)) * np.abs(np.sum(optics.central_ray(angle, axis) * q, -1)) \
                * 2 * math.pi * bs.rotor_rate_hz                                    # m/s across the beam
            w = optics.beam_radius(r, laser.waist_radius_m, laser.waist_distance_m, laser.divergence_rad)
            sigma_light = w / (2 * np.maximum(speed, 1e-30))
            amp = (gain * optics.peak_irradiance(r, laser.power_w, laser.fan_half_angle_rad, w)
                   * np.maximum(cos_inc, 0) * sigma_light / np.hypot(sigma_light, sigma_amp))
            ok &= ((angle < math.pi) & (optics.fan_elevation(angle, q, axis) <= laser.fan_half_angle_rad)
                   & (cos_inc >= math.cos(fe.fov_half_angle_rad)) & (amp > v_hi))
        d = q0 - np.array(bl.position_m)
        r = np.linalg.norm(d, axis=-1)
        cos_led = d[:, 1] / r
        m_exp = -math.log(2) / math.log(math.cos(bl.half_angle_rad))
        pattern = np.where(cos_led > 0, np.maximum(cos_led, 0) ** m_exp, 0.0)
        cos_inc = -np.sum(n * d, -1) / r
        ok &= gain * bl.radiant_intensity_w_sr * pattern / r ** 2 * np.maximum(cos_inc, 0) > v_hi
        out[:, k] = ok
    return out


def room_grid(size_m=(5.0, 5.0, 2.0), step_m: float = 0.25, floor_m: float = 0.0) -> np.ndarray:
    """Points (P, 3) of a box centred on the floor's centre (x, y in +-size/2, z from floor_m up), cell centres."""
    axes = [np.arange(step_m / 2, s, step_m) - (s / 2 if i < 2 else -floor_m) for i, s in enumerate(size_m)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def shares(config: WorldConfig, size_m=(5.0, 5.0, 2.0), step_m: float = 0.1, floor_m: float = 0.0) -> list[float]:
    """Share of a room box (`room_grid`) of up-facing sensors seen by >= 1, >= 2, ... stations."""
    points = room_grid(size_m, step_m, floor_m)
    seen = station_sees(config, points, np.broadcast_to([0.0, 0.0, 1.0], points.shape)).sum(1)
    return [float(np.mean(seen >= k)) for k in range(1, len(config.base_stations) + 1)]
