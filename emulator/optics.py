"""Fan-plane geometry and light levels: where a rotor's fan meets a point, and how bright it is there.

Rotor frames: R1 (axis 0) turns about z, its fan's central ray u = (cos a, sin a, 0); R2 (axis 1)
turns about x, u = (0, sin a, cos a), where a is the rotor angle (0 at the sync). A fan tilted by t
about its central ray has the unit normal
    R1: n(a) = (-cos t sin a,  cos t cos a,  sin t)
    R2: n(a) = (-sin t,  cos t cos a,  -cos t sin a)
and a point q (relative to the rotor's axis point) is lit when n(a) . q = 0 with u(a) . q > 0.
"""
from __future__ import annotations

import numpy as np

TWO_PI = 2 * np.pi


def _split(q: np.ndarray, axis: int):
    """(in-plane first, in-plane second, along the axis) coordinates of q for rotor `axis`."""
    if axis == 0:
        return q[..., 0], q[..., 1], q[..., 2]
    return q[..., 2], q[..., 1], q[..., 0]


def plane_angle(q: np.ndarray, axis: int, tilt: float) -> np.ndarray:
    """Rotor angle in [0, 2 pi) at which the fan's half-plane contains the fixed point q (..., 3)."""
    a1, a2, h = _split(q, axis)
    rho = np.hypot(a1, a2)
    x = np.clip(np.tan(tilt) * h / np.maximum(rho, 1e-12), -1.0, 1.0)
    shift = np.arcsin(x)
    angle = np.arctan2(a2, a1) + (shift if axis == 0 else -shift)
    return np.mod(angle, TWO_PI)


def plane_angles(q: np.ndarray, tilts: tuple[float, float]) -> np.ndarray:
    """plane_angle of both rotors at once: q (2, ..., 3), q[k] the points relative to rotor k's axis
    point, tilts (R1's, R2's). Each element has the bits plane_angle gives it alone (the same
    elementwise operations; -shift is an exact negation)."""
    a1, h = np.empty(q.shape[:-1]), np.empty(q.shape[:-1])
    a1[0], a1[1] = q[0, ..., 0], q[1, ..., 2]
    h[0], h[1] = q[0, ..., 2], q[1, ..., 0]
    a2 = q[..., 1]
    per_rotor = (2,) + (1,) * (q.ndim - 2)
    tan = np.array([np.tan(t) for t in tilts]).reshape(per_rotor)   # each as plane_angle's scalar tan
    rho = np.hypot(a1, a2)
    x = np.clip(tan * h / np.maximum(rho, 1e-12), -1.0, 1.0)
    shift = np.arcsin(x)
    np.multiply(shift[1], -1.0, out=shift[1])   # R2's: -shift (exact; R1's times 1 is itself)
    angle = np.arctan2(a2, a1)
    angle += shift
    return np.mod(angle, TWO_PI, out=angle)


def normal(angle: np.ndarray, axis: int, tilt: float) -> np.ndarray:
    """Unit normals (..., 3) of the fan plane at rotor angles `angle`."""
    c, s, ct, st = np.cos(angle), np.sin(angle), np.cos(tilt), np.sin(tilt)
    if axis == 0:
        return np.stack([-ct * s, ct * c, np.full_like(c, st)], -1)
    return np.stack([np.full_like(c, -st), ct * c, -ct * s], -1)


def central_ray(angle: np.ndarray, axis: int) -> np.ndarray:
    """Unit central rays (..., 3) of the fan at rotor angles `angle`."""
    c, s, z = np.cos(angle), np.sin(angle), np.zeros_like(angle)
    return np.stack([c, s, z], -1) if axis == 0 else np.stack([z, s, c], -1)


def signed_distance(angle: np.ndarray, q: np.ndarray, axis: int, tilt: float) -> np.ndarray:
    """Distance (m) of q from the fan plane at rotor angle `angle`; changes sign as the fan passes."""
    return np.sum(normal(angle, axis, tilt) * q, -1)


def sweep_speed(angle: np.ndarray, q: np.ndarray, axis: int, tilt: float) -> np.ndarray:
    """|d(n . q)/d angle| (m/rad): how fast the plane moves past a fixed q per radian of rotor turn."""
    c, s, ct = np.cos(angle), np.sin(angle), np.cos(tilt)
    if axis == 0:
        return np.abs(ct * (q[..., 0] * c + q[..., 1] * s))
    return np.abs(ct * (q[..., 1] * s + q[..., 2] * c))


def normals(angle: np.ndarray, tilts: tuple[float, float]) -> np.ndarray:
    """`normal` of both rotors at once: angle (2, ...), angle[k] rotor k's, tilts (R1's, R2's) -> (2, ..., 3)."""
    return np.stack([normal(angle[0], 0, tilts[0]), normal(angle[1], 1, tilts[1])])


def along_rays(angle: np.ndarray, q: np.ndarray) -> np.ndarray:
    """u(a) . q of both rotors at once (m): angle (2, ...) and q (2, ..., 3), index k rotor k's."""
    rays = np.stack([central_ray(angle[0], 0), central_ray(angle[1], 1)])
    return np.sum(rays * q, -1)


def fan_elevation(angle: np.ndarray, q: np.ndarray, axis: int) -> np.ndarray:
    """Angle (rad) of a point q on the fan plane out of its central ray (the fan spans +- half angle)."""
    return fan_elevation_of(np.sum(central_ray(angle, axis) * q, -1), q)


def fan_elevation_of(along: np.ndarray, q: np.ndarray) -> np.ndarray:
    """fan_elevation from q's component along the central ray, u(a) . q (either rotor's)."""
    across = np.sqrt(np.maximum(np.sum(q * q, -1) - along * along, 0.0))  # q is in the plane: the rest
    return np.arctan2(across, along)


def beam_radius(r: np.ndarray, waist_radius: float, waist_distance: float, divergence: float) -> np.ndarray:
    """1/e^2 radius (m) of the Gaussian profile across the fan at distance r: w0 sqrt(1 + ((r - r0)/zR)^2)."""
    return np.sqrt(waist_radius ** 2 + (divergence * (r - waist_distance)) ** 2)


def peak_irradiance(r: np.ndarray, power: float, fan_half_angle: float, w: np.ndarray) -> np.ndarray:
    """Peak irradiance (W/m^2) at the fan's centre plane: power spread evenly over the fan's arc
    (2 half-angle r) and as a Gaussian of 1/e^2 radius w across it (integral w sqrt(pi/2))."""
    return power / (2 * fan_half_angle * r) / (w * np.sqrt(np.pi / 2))


def segment_blocked(a: np.ndarray, b: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Whether each segment a->b (..., 3) passes through any of the spheres (K, 3), (K,)."""
    if len(radii) == 0:
        return np.zeros(a.shape[:-1], bool)
    d = b - a
    dd = np.maximum(np.sum(d * d, -1), 1e-30)[..., None]
    rel = centers - a[..., None, :]                                   # (..., K, 3)
    u = np.clip(np.sum(rel * d[..., None, :], -1) / dd, 0.0, 1.0)     # closest point parameter
    closest = a[..., None, :] + u[..., None] * d[..., None, :]
    dist2 = np.sum((closest - centers) ** 2, -1)
    return np.any(dist2 < radii ** 2, -1)
