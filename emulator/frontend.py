"""Photodiode front end: band-limited light pulses through a comparator with threshold and hysteresis.

After the AC coupling (which removes ambient light and its DC, see docs/architecture.md) the
comparator input is the pulse itself, band-limited by the amplifier, plus Gaussian noise. It rises
when the input goes above v_hi = threshold + hysteresis/2 and falls below v_lo = threshold -
hysteresis/2. Noise moves each edge by noise / slope (the slope of the noise-free pulse there).
Times here are float picoseconds relative to a chunk origin.
"""
from __future__ import annotations

import numpy as np

Q_E = 1.602176634e-19
# 10-90 % rise time of a Gaussian-filtered step is 2.5631 sigma.
RISE_10_90_PER_SIGMA = 2.5631031310892007


def amplifier_sigma(bandwidth_hz: float) -> float:
    """Impulse-response sigma (s) of a Gaussian low-pass with -3 dB bandwidth B: sqrt(ln 2) / (2 pi B)."""
    return np.sqrt(np.log(2)) / (2 * np.pi * bandwidth_hz)


def noise_rms(noise_v: float, ambient_w_m2: float, area: float, responsivity: float, gain: float,
              bandwidth_hz: float) -> float:
    """Total rms noise (V): amplifier noise and the shot noise of the ambient photocurrent, in quadrature."""
    i_ambient = ambient_w_m2 * area * responsivity
    return float(np.sqrt(noise_v ** 2 + 2 * Q_E * i_ambient * bandwidth_hz * gain ** 2))


def norm_ppf(p: np.ndarray) -> np.ndarray:
    """Inverse standard normal CDF (Acklam's rational approximation, relative error < 1.2e-9)."""
    a = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
         1.383577518672690e+02, -3.066479806614716e+01, 2.506628277459239e+00)
    b = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
         6.680131188771972e+01, -1.328068155288572e+01)
    c = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
         -2.549732539343734e+00, 4.374664141464968e+00, 2.938163982698783e+00)
    d = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00)
    p = np.asarray(p, float)
    out = np.empty_like(p)
    lo, hi = p < 0.02425, p > 1 - 0.02425
    mid = ~(lo | hi)
    q = p[mid] - 0.5
    r = q * q
    out[mid] = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q / \
               (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1)
    for mask, sign in ((lo, 1.0), (hi, -1.0)):
        q = np.sqrt(-2 * np.log(np.where(sign > 0, p[mask], 1 - p[mask])))
        out[mask] = sign * (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) / \
                    ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1)
    return out


def gaussian_edges(tc, sigma, amp, v_hi, v_lo, noise, z):
    """Comparator edges of Gaussian pulses amp exp(-(t - tc)^2 / 2 sigma^2).

    z: (3, n) standard normals (noise at the peak, at the rising and at the falling edge).
    Returns (rise, fall, seen); the noise-free centre (rise + fall) / 2 is tc when v_hi == v_lo.
    """
    seen = amp + noise * z[0] > v_hi
    a = np.maximum(amp, v_hi * (1 + 1e-12))
    dr = sigma * np.sqrt(2 * np.log(a / v_hi))
    df = sigma * np.sqrt(2 * np.log(np.maximum(a / v_lo, 1.0)))
    if noise > 0:
        # slope at a level v of the Gaussian: v * d / sigma^2; the jitter cannot move an edge past the peak.
        jr = np.clip(noise * z[1] * sigma ** 2 / (v_hi * np.maximum(dr, 1e-30)), -0.5 * dr, 0.5 * dr)
        jf = np.clip(noise * z[2] * sigma ** 2 / (v_lo * np.maximum(df, 1e-30)), -0.5 * df, 0.5 * df)
    else:
        jr = jf = 0.0
    return tc - dr + jr, tc + df + jf, seen


def rect_edges(t0, width, sigma, amp, v_hi, v_lo, noise, z):
    """Comparator edges of a flood pulse: a rectangle [t0, t0 + width] smoothed by a Gaussian of sigma.

    Rising at t0 + sigma ppf(v_hi / amp), falling at t0 + width - sigma ppf(v_lo / amp): the pulse's
    centre stays at t0 + width / 2 whatever the amplitude (hysteresis aside).
    """
    seen = amp + noise * z[0] > v_hi
    a = np.maximum(amp, v_hi * (1 + 1e-9))
    zr, zf = norm_ppf(np.minimum(v_hi / a, 1 - 1e-15)), norm_ppf(np.minimum(v_lo / a, 1 - 1e-15))
    rise, fall = t0 + sigma * zr, t0 + width - sigma * zf
    if noise > 0:
        pdf = lambda x: np.exp(-0.5 * x * x) / np.sqrt(2 * np.pi)  # noqa: E731
        sr, sf = a * pdf(zr) / np.maximum(sigma, 1e-30), a * pdf(zf) / np.maximum(sigma, 1e-30)
        half = 0.25 * width
        rise = rise + np.clip(noise * z[1] / np.maximum(sr, 1e-30), -half, half)
        fall = fall + np.clip(noise * z[2] / np.maximum(sf, 1e-30), -half, half)
    return rise, fall, seen


def merge(rise: np.ndarray, fall: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Union of overlapping intervals, sorted: light from two sources above threshold is one pulse.
    Gaps under 1 ps close too, so rounded edges of one sensor never share a picosecond."""
    if len(rise) < 2:
        return rise, fall
    order = np.argsort(rise, kind="stable")
    rise, fall = rise[order], fall[order]
    reach = np.maximum.accumulate(fall)
    start = np.ones(len(rise), bool)
    start[1:] = rise[1:] > reach[:-1] + 1.0
    groups = np.flatnonzero(start)
    ends = np.append(groups[1:], len(rise)) - 1
    return rise[groups], reach[ends]
