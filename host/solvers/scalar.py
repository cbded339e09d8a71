"""The per-pose maths of one problem in plain floats: rotations, the plane model's angles and
Jacobian rows, the Gauss–Newton normal equations and a 6×6 Cholesky.

For a handful of sensors numpy's per-call overhead (about a microsecond per operation on
3-vectors and 6×6 matrices) costs more than the arithmetic itself, so the single-pose paths
(solve_pose, the tracker's per-sensor prediction) run on floats. Rotations are row-major 9-tuples, vectors
3-tuples; the definitions are those of host.geometry and host.measurement.

normal_equations and gauss_newton run in C (host/native/solver.c) when host.native is built and not
switched off (DUALSWEEP_PURE_PYTHON=1), with the same bits: the C performs these functions' operations
in their order. Where the Python would raise or go to numpy the C defers, and the Python
(normal_equations_python, gauss_newton_python: the reference) runs from the start, so results and
exceptions are the Python's in every case. Inputs reach the C as doubles: ints give the same results
while they are exact in a double (|x| < 2⁵³). Observations carries a solve's angles packed for the C
once, with the switch read once, so its many calls skip both.
"""
from __future__ import annotations

import math

import numpy as np

from host import native
from host.measurement import Calibration

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def rotation_from_vector(x: float, y: float, z: float) -> tuple:
    """exp([v]×) of a rotation vector (axis times angle, rad) as a row-major 9-tuple."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    bxy, bxz, byz = b * x * y, b * x * z, b * y * z
    return (1.0 - b * (y * y + z * z), bxy - a * z, bxz + a * y,
            bxy + a * z, 1.0 - b * (x * x + z * z), byz - a * x,
            bxz - a * y, byz + a * x, 1.0 - b * (x * x + y * y))


def matmul3(A, B) -> tuple:
    """A B for row-major 9-tuples."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def rotation_angle(A, B) -> float:
    """Angle of the rotation taking A to B (geometry.rotation_angle): acos((tr(AᵀB) − 1) / 2)."""
    # tr(AᵀB) summed left to right from 0.0, written out: what Python 3.11's sum() does, without
    # its generator (this runs for every pair of P3P solutions), and the same on later Pythons.
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    c = (0.0 + a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3 + a4 * b4 + a5 * b5 + a6 * b6 + a7 * b7 + a8 * b8
         - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def rotation_vector(R) -> tuple:
    """Rotation vector (axis times angle, |v| <= π) of a rotation given as a row-major 9-tuple."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    wx, wy, wz = r7 - r5, r2 - r6, r3 - r1
    s = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz)
    c = 0.5 * (r0 + r4 + r8 - 1.0)
    angle = math.atan2(s, c)
    if s < 1e-8 and c > 0:
        f = 0.5 * (1.0 + angle * angle / 6.0)
        return wx * f, wy * f, wz * f
    if angle > _PI - 1e-6:
        diag = (r0, r4, r8)
        k = max(range(3), key=diag.__getitem__)
        col = [R[k], R[3 + k], R[6 + k]]
        col[k] += 1.0
        n = math.sqrt(2.0 * (1.0 + diag[k]))
        return col[0] / n * angle, col[1] / n * angle, col[2] / n * angle
    f = angle / (2.0 * s)
    return wx * f, wy * f, wz * f


def bearing(az: float, el: float) -> tuple:
    """Unit bearing of ideal plane angles (geometry.bearings) for one sensor."""
    sa, se = math.sin(az), math.sin(el)
    dx, dy, dz = math.cos(az) * se, sa * se, sa * math.cos(el)
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


class PlaneModel:
    """A Calibration's constants for the float paths: per rotor the axis point, the signed tangent
    of the tilt (measurement.predict_angles' t), the phase and the gib terms (g0, g1: (gib_sin,
    gib_cos) of each rotor, or None when both are zero)."""

    __slots__ = ("ideal", "o0", "o1", "t0", "t1", "ph0", "ph1", "cs0", "cs1", "g0", "g1", "cal", "packed")

    def __init__(self, cal: Calibration):
        self.cal = cal
        self.ideal = cal.is_ideal
        self.o0, self.o1 = cal.offset_r1, cal.offset_r2
        self.t0, self.t1 = math.tan(cal.tilt[0]), -math.tan(cal.tilt[1])   # a_2 = −x
        self.ph0, self.ph1 = cal.phase
        self.cs0 = math.cos(cal.tilt[0]), math.sin(cal.tilt[0])
        self.cs1 = math.cos(cal.tilt[1]), math.sin(cal.tilt[1])
        self.g0, self.g1 = ((cal.gib_sin[k], cal.gib_cos[k]) if cal.gib_sin[k] or cal.gib_cos[k] else None
                            for k in (0, 1))
        self.packed = None      # solver.h's model array, made when the C first needs it


def gib(angle: float, gx: float, gy: float, gz: float, g):
    """A plane angle and its gradient with the once-per-revolution terms g = (gib_sin, gib_cos)
    added: φ + gs sin φ + gc cos φ, the gradient times 1 + gs cos φ − gc sin φ."""
    gs, gc = g
    s, c = math.sin(angle), math.cos(angle)
    f = 1.0 + gs * c - gc * s
    return angle + gs * s + gc * c, gx * f, gy * f, gz * f


def fan_line(az: float, el: float, model: PlaneModel):
    """The line on which a sensor seen at (az, el) lies, where its two calibrated fan planes meet:
    (its point nearest the origin, its unit direction towards y > 0)."""
    c0, s0 = model.cs0
    c1, s1 = model.cs1
    if model.g0 is None and model.g1 is None:
        pa, pe = az - model.ph0, el - model.ph1
    else:
        pa, pe = float(model.cal.plane_angle(0, az)), float(model.cal.plane_angle(1, el))
    n1 = (-c0 * math.sin(pa), c0 * math.cos(pa), s0)          # measurement.plane, azimuth
    n2 = (-s1, c1 * math.cos(pe), -c1 * math.sin(pe))         # and elevation
    d1 = n1[0] * model.o0[0] + n1[1] * model.o0[1] + n1[2] * model.o0[2]
    d2 = n2[0] * model.o1[0] + n2[1] * model.o1[1] + n2[2] * model.o1[2]
    u = (n1[1] * n2[2] - n1[2] * n2[1], n1[2] * n2[0] - n1[0] * n2[2], n1[0] * n2[1] - n1[1] * n2[0])
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    # x0 = (d1 (n2 × u) + d2 (u × n1)) / |u|²: on both planes and perpendicular to u.
    a = (n2[1] * u[2] - n2[2] * u[1], n2[2] * u[0] - n2[0] * u[2], n2[0] * u[1] - n2[1] * u[0])
    b = (u[1] * n1[2] - u[2] * n1[1], u[2] * n1[0] - u[0] * n1[2], u[0] * n1[1] - u[1] * n1[0])
    x0 = tuple((d1 * a[i] + d2 * b[i]) / uu for i in range(3))
    n = math.copysign(1.0 / math.sqrt(uu), u[1])
    return x0, (u[0] * n, u[1] * n, u[2] * n)


def line_bearing(line, rng: float) -> tuple:
    """Unit bearing from the origin of the point of a fan_line at distance rng from the origin."""
    (x, y, z), (ux, uy, uz) = line
    s = math.sqrt(max(rng * rng - x * x - y * y - z * z, 0.0))
    px, py, pz = x + s * ux, y + s * uy, z + s * uz
    n = math.sqrt(px * px + py * py + pz * pz)
    return px / n, py / n, pz / n


_MODELS: dict[int, tuple[Calibration, PlaneModel]] = {}


def plane_model(cal: Calibration) -> PlaneModel:
    """The PlaneModel of a Calibration, kept by identity (hashing a Calibration costs more than
    building its model; the cache holds the Calibration, so its id stays its own)."""
    hit = _MODELS.get(id(cal))
    if hit is not None and hit[0] is cal:
        return hit[1]
    if len(_MODELS) >= 64:
        _MODELS.clear()
    model = PlaneModel(cal)
    _MODELS[id(cal)] = (cal, model)
    return model


def wrap(d: float) -> float:
    """An angle difference wrapped into [-π, π) (measurement.wrap for one float)."""
    # Angles live in (0, π) inside the scan volume: wrapping is rarely needed.
    if -_PI <= d < _PI:
        return d
    return (d + _PI) % _TWO_PI - _PI


def angle_gradient(a, b, c, t):
    """Angle and gradient (d/da, d/db, d/dc) of atan2(b, a) + asin(c t / hypot(a, b)), the angle
    of a point (a, b, c) relative to a rotor axis (measurement.predict_angles without the phase)."""
    rho2 = a * a + b * b
    i = 1.0 / rho2
    if t == 0.0:
        return math.atan2(b, a), -b * i, a * i, 0.0
    rho = math.sqrt(rho2)
    w = c * t / rho
    k = 1.0 / math.sqrt(1.0 - w * w)
    wk = w * k
    return (math.atan2(b, a) + math.asin(w), -b * i - wk * a * i, a * i - wk * b * i, t * k / rho)


def residuals(R, p, obs, model: PlaneModel) -> list:
    """Residual (measured − predicted, wrapped) of every seen angle at pose (R, p), azimuth then
    elevation per sensor. obs: [(sx, sy, sz, azimuth or None, elevation or None)]."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    px, py, pz = p
    atan2 = math.atan2
    out = []
    if model.ideal:
        for sx, sy, sz, a, e in obs:
            X = r00 * sx + r01 * sy + r02 * sz + px
            Y = r10 * sx + r11 * sy + r12 * sz + py
            Z = r20 * sx + r21 * sy + r22 * sz + pz
            if a is not None:
                out.append(wrap(a - atan2(Y, X)))
            if e is not None:
                out.append(wrap(e - atan2(Y, Z)))
        return out
    (o0x, o0y, o0z), (o1x, o1y, o1z) = model.o0, model.o1
    for sx, sy, sz, a, e in obs:
        X = r00 * sx + r01 * sy + r02 * sz + px
        Y = r10 * sx + r11 * sy + r12 * sz + py
        Z = r20 * sx + r21 * sy + r22 * sz + pz
        if a is not None:
            ang = angle_gradient(X - o0x, Y - o0y, Z - o0z, model.t0)[0]
            if model.g0 is not None:
                ang = gib(ang, 0.0, 0.0, 0.0, model.g0)[0]
            out.append(wrap(a - ang - model.ph0))
        if e is not None:
            ang = angle_gradient(Z - o1z, Y - o1y, X - o1x, model.t1)[0]
            if model.g1 is not None:
                ang = gib(ang, 0.0, 0.0, 0.0, model.g1)[0]
            out.append(wrap(e - ang - model.ph1))
    return out


def cost(R, p, obs, model: PlaneModel) -> float:
    """Sum of squared angle residuals at pose (R, p)."""
    if model.ideal:
        # As the residuals, but every difference wrapped (P3P candidates are ordered by this, and
        # exact fits tie at rounding level: the same arithmetic keeps the same order).
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
        px, py, pz = p
        atan2 = math.atan2
        c = 0.0
        for sx, sy, sz, a, e in obs:
            X = r00 * sx + r01 * sy + r02 * sz + px
            Y = r10 * sx + r11 * sy + r12 * sz + py
            Z = r20 * sx + r21 * sy + r22 * sz + pz
            if a is not None:
                d = (a - atan2(Y, X) + _PI) % _TWO_PI - _PI
                c += d * d
            if e is not None:
                d = (e - atan2(Y, Z) + _PI) % _TWO_PI - _PI
                c += d * d
        return c
    return sum(d * d for d in residuals(R, p, obs, model))


_TRIL = np.tril_indices(6)


def normal_equations(R, p, obs, model: PlaneModel):
    """The Gauss–Newton normal equations at pose (R, p): (JᵀJ packed as its lower triangle row
    by row, 21 numbers; Jᵀr (6); rᵀr; the number of residuals), J over (p, δθ); in C when built,
    with normal_equations_python's bits."""
    lib, packed = _native_for(obs)
    if lib is not None:
        out = _native_normal_equations(lib, R, p, obs, model, packed)
        if out is not None:
            return out
    return normal_equations_python(R, p, obs, model)


def normal_equations_python(R, p, obs, model: PlaneModel):
    """normal_equations in Python, the reference the C copies: (JᵀJ packed, 21; Jᵀr, 6; rᵀr; count).

    Accumulated row by row in floats, no J is built: with q = R s + p and u = R s a row is
    (g, u × g), g = d angle / d q."""
    if not model.ideal:
        return _normal_equations_calibrated(R, p, obs, model)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    px, py, pz = p
    atan2 = math.atan2
    h00 = h10 = h11 = h21 = h22 = h30 = h31 = h32 = h33 = 0.0
    h40 = h41 = h42 = h43 = h44 = h50 = h51 = h52 = h53 = h54 = h55 = 0.0
    g0 = g1 = g2 = g3 = g4 = g5 = c = 0.0
    k = 0
    for sx, sy, sz, a, e in obs:
        ux = r00 * sx + r01 * sy + r02 * sz
        uy = r10 * sx + r11 * sy + r12 * sz
        uz = r20 * sx + r21 * sy + r22 * sz
        X, Y, Z = ux + px, uy + py, uz + pz
        if a is not None:
            # d az = (z × q)·dq / ρ²: the row (−Y, X, 0, −uz X, −uz Y, ux X + uy Y) / ρ².
            d = a - atan2(Y, X)
            if not -_PI <= d < _PI:
                d = wrap(d)
            i = 1.0 / (X * X + Y * Y)
            j0, j1 = -Y * i, X * i
            j3, j4, j5 = -uz * j1, uz * j0, (ux * X + uy * Y) * i
            h00 += j0 * j0
            h10 += j1 * j0
            h11 += j1 * j1
            h30 += j3 * j0
            h31 += j3 * j1
            h33 += j3 * j3
            h40 += j4 * j0
            h41 += j4 * j1
            h43 += j4 * j3
            h44 += j4 * j4
            h50 += j5 * j0
            h51 += j5 * j1
            h53 += j5 * j3
            h54 += j5 * j4
            h55 += j5 * j5
            g0 += j0 * d
            g1 += j1 * d
            g3 += j3 * d
            g4 += j4 * d
            g5 += j5 * d
            c += d * d
            k += 1
        if e is not None:
            # d el = −(x × q)·dq / ρ²: the row (0, Z, −Y, −(uy Y + uz Z), ux Y, ux Z) / ρ².
            d = e - atan2(Y, Z)
            if not -_PI <= d < _PI:
                d = wrap(d)
            i = 1.0 / (Y * Y + Z * Z)
            j1, j2 = Z * i, -Y * i
            j3, j4, j5 = -(uy * Y + uz * Z) * i, -ux * j2, ux * j1
            h11 += j1 * j1
            h21 += j2 * j1
            h22 += j2 * j2
            h31 += j3 * j1
            h32 += j3 * j2
            h33 += j3 * j3
            h41 += j4 * j1
            h42 += j4 * j2
            h43 += j4 * j3
            h44 += j4 * j4
            h51 += j5 * j1
            h52 += j5 * j2
            h53 += j5 * j3
            h54 += j5 * j4
            h55 += j5 * j5
            g1 += j1 * d
            g2 += j2 * d
            g3 += j3 * d
            g4 += j4 * d
            g5 += j5 * d
            c += d * d
            k += 1
    # h20 is zero: no ideal row has both an x and a z component.
    return ((h00, h10, h11, 0.0, h21, h22, h30, h31, h32, h33, h40, h41, h42, h43, h44,
             h50, h51, h52, h53, h54, h55), (g0, g1, g2, g3, g4, g5), c, k)


def _normal_equations_calibrated(R, p, obs, model: PlaneModel):
    # With offsets and tilt every row has all six entries. The 28 lower-triangle sums of the 7×7
    # [J r]ᵀ[J r] are accumulated row by row in floats, each over the residual rows in order (as
    # the ideal branch): a BLAS product's summation order depends on the CPU's kernel, so its last
    # bits would not be the same on every machine, and host/native/solver.c could not match them.
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    px, py, pz = p
    (o0x, o0y, o0z), (o1x, o1y, o1z) = model.o0, model.o1
    t0, t1, ph0, ph1 = model.t0, model.t1, model.ph0, model.ph1
    rows = []
    for sx, sy, sz, a, e in obs:
        ux = r00 * sx + r01 * sy + r02 * sz
        uy = r10 * sx + r11 * sy + r12 * sz
        uz = r20 * sx + r21 * sy + r22 * sz
        X, Y, Z = ux + px, uy + py, uz + pz
        if a is not None:
            ang, j0, j1, j2 = angle_gradient(X - o0x, Y - o0y, Z - o0z, t0)
            if model.g0 is not None:
                ang, j0, j1, j2 = gib(ang, j0, j1, j2, model.g0)
            rows.append((j0, j1, j2, uy * j2 - uz * j1, uz * j0 - ux * j2, ux * j1 - uy * j0,
                         wrap(a - ang - ph0)))
        if e is not None:
            ang, j2, j1, j0 = angle_gradient(Z - o1z, Y - o1y, X - o1x, t1)
            if model.g1 is not None:
                ang, j2, j1, j0 = gib(ang, j2, j1, j0, model.g1)
            rows.append((j0, j1, j2, uy * j2 - uz * j1, uz * j0 - ux * j2, ux * j1 - uy * j0,
                         wrap(e - ang - ph1)))
    h00 = h10 = h11 = h20 = h21 = h22 = h30 = h31 = h32 = h33 = 0.0
    h40 = h41 = h42 = h43 = h44 = h50 = h51 = h52 = h53 = h54 = h55 = 0.0
    b0 = b1 = b2 = b3 = b4 = b5 = c = 0.0
    for j0, j1, j2, j3, j4, j5, d in rows:
        h00 += j0 * j0
        h10 += j1 * j0
        h11 += j1 * j1
        h20 += j2 * j0
        h21 += j2 * j1
        h22 += j2 * j2
        h30 += j3 * j0
        h31 += j3 * j1
        h32 += j3 * j2
        h33 += j3 * j3
        h40 += j4 * j0
        h41 += j4 * j1
        h42 += j4 * j2
        h43 += j4 * j3
        h44 += j4 * j4
        h50 += j5 * j0
        h51 += j5 * j1
        h52 += j5 * j2
        h53 += j5 * j3
        h54 += j5 * j4
        h55 += j5 * j5
        b0 += d * j0
        b1 += d * j1
        b2 += d * j2
        b3 += d * j3
        b4 += d * j4
        b5 += d * j5
        c += d * d
    return ((h00, h10, h11, h20, h21, h22, h30, h31, h32, h33, h40, h41, h42, h43, h44,
             h50, h51, h52, h53, h54, h55), (b0, b1, b2, b3, b4, b5), c, len(rows))


def unpack(H) -> np.ndarray:
    """The symmetric 6×6 of a packed lower triangle."""
    M = np.zeros((6, 6))
    M[_TRIL] = H
    return M + np.tril(M, -1).T


def quadratic_form(H, d) -> float:
    """dᵀ H d for packed H."""
    d0, d1, d2, d3, d4, d5 = d
    h00, h10, h11, h20, h21, h22, h30, h31, h32, h33, h40, h41, h42, h43, h44, \
        h50, h51, h52, h53, h54, h55 = H
    diag = h00 * d0 * d0 + h11 * d1 * d1 + h22 * d2 * d2 + h33 * d3 * d3 + h44 * d4 * d4 + h55 * d5 * d5
    off = (d1 * h10 * d0 + d2 * (h20 * d0 + h21 * d1) + d3 * (h30 * d0 + h31 * d1 + h32 * d2)
           + d4 * (h40 * d0 + h41 * d1 + h42 * d2 + h43 * d3)
           + d5 * (h50 * d0 + h51 * d1 + h52 * d2 + h53 * d3 + h54 * d4))
    return diag + 2.0 * off


def cholesky(H):
    """Lower Cholesky factor, packed like H (lower triangle row by row), of a symmetric 6×6, or
    None when it is not positive definite. Written out: a loop costs 4× more in Python."""
    h00, h10, h11, h20, h21, h22, h30, h31, h32, h33, h40, h41, h42, h43, h44, \
        h50, h51, h52, h53, h54, h55 = H
    sqrt = math.sqrt
    if not h00 > 0.0:
        return None
    l00 = sqrt(h00)
    i0 = 1.0 / l00
    l10, l20, l30, l40, l50 = h10 * i0, h20 * i0, h30 * i0, h40 * i0, h50 * i0
    d = h11 - l10 * l10
    if not d > 0.0:
        return None
    l11 = sqrt(d)
    i1 = 1.0 / l11
    l21, l31 = (h21 - l20 * l10) * i1, (h31 - l30 * l10) * i1
    l41, l51 = (h41 - l40 * l10) * i1, (h51 - l50 * l10) * i1
    d = h22 - l20 * l20 - l21 * l21
    if not d > 0.0:
        return None
    l22 = sqrt(d)
    i2 = 1.0 / l22
    l32 = (h32 - l30 * l20 - l31 * l21) * i2
    l42 = (h42 - l40 * l20 - l41 * l21) * i2
    l52 = (h52 - l50 * l20 - l51 * l21) * i2
    d = h33 - l30 * l30 - l31 * l31 - l32 * l32
    if not d > 0.0:
        return None
    l33 = sqrt(d)
    i3 = 1.0 / l33
    l43 = (h43 - l40 * l30 - l41 * l31 - l42 * l32) * i3
    l53 = (h53 - l50 * l30 - l51 * l31 - l52 * l32) * i3
    d = h44 - l40 * l40 - l41 * l41 - l42 * l42 - l43 * l43
    if not d > 0.0:
        return None
    l44 = sqrt(d)
    i4 = 1.0 / l44
    l54 = (h54 - l50 * l40 - l51 * l41 - l52 * l42 - l53 * l43) * i4
    d = h55 - l50 * l50 - l51 * l51 - l52 * l52 - l53 * l53 - l54 * l54
    if not d > 0.0:
        return None
    l55 = sqrt(d)
    return (l00, l10, l11, l20, l21, l22, l30, l31, l32, l33, l40, l41, l42, l43, l44,
            l50, l51, l52, l53, l54, l55)


def cholesky_solve(L, b) -> tuple:
    """x with L Lᵀ x = b, L as cholesky returns it (21 entries, row by row)."""
    l00, l10, l11, l20, l21, l22, l30, l31, l32, l33, l40, l41, l42, l43, l44, \
        l50, l51, l52, l53, l54, l55 = L
    b0, b1, b2, b3, b4, b5 = b
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    y3 = (b3 - l30 * y0 - l31 * y1 - l32 * y2) / l33
    y4 = (b4 - l40 * y0 - l41 * y1 - l42 * y2 - l43 * y3) / l44
    y5 = (b5 - l50 * y0 - l51 * y1 - l52 * y2 - l53 * y3 - l54 * y4) / l55
    x5 = y5 / l55
    x4 = (y4 - l54 * x5) / l44
    x3 = (y3 - l43 * x4 - l53 * x5) / l33
    x2 = (y2 - l32 * x3 - l42 * x4 - l52 * x5) / l22
    x1 = (y1 - l21 * x2 - l31 * x3 - l41 * x4 - l51 * x5) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3 - l40 * x4 - l50 * x5) / l00
    return x0, x1, x2, x3, x4, x5


def solve(H, g):
    """(JᵀJ)⁻¹ g by Cholesky; numpy's LU where that fails (nearly singular), None if singular.
    Python only: a call into the C costs more than this 6×6 solve (gauss_newton's own runs in C)."""
    L = cholesky(H)
    if L is not None:
        return cholesky_solve(L, g)
    try:
        return tuple(np.linalg.solve(unpack(H), np.array(g)).tolist())
    except np.linalg.LinAlgError:
        return None


def dot6(a, b) -> float:
    """a · b for 6-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


def step(R, p, delta):
    """The pose moved by delta = (dp, δθ): (exp([δθ]×) R, p + dp)."""
    return (matmul3(rotation_from_vector(delta[3], delta[4], delta[5]), R),
            (p[0] + delta[0], p[1] + delta[1], p[2] + delta[2]))


def gauss_newton(R, p, obs, model: PlaneModel, sigma: float, max_iterations: int = 12, start=None):
    """Least-squares pose from a start near it: (R, p, rms, JᵀJ at the last linearisation), as
    gauss_newton_python (which says how); in C when built, with the same bits."""
    lib, packed = _native_for(obs)
    if lib is not None:
        out = _native_gauss_newton(lib, R, p, obs, model, sigma, max_iterations, start, packed)
        if out is not None:
            return out
    return gauss_newton_python(R, p, obs, model, sigma, max_iterations, start)


def gauss_newton_python(R, p, obs, model: PlaneModel, sigma: float, max_iterations: int = 12, start=None):
    """gauss_newton in Python, the reference the C copies: (R, p, rms, JᵀJ at the last linearisation).

    Each iteration linearises at the current pose; when the next step would lower the cost by
    less than 10⁻² of one noise variance (max of σ² and the fit's own residual variance), i.e.
    it is under 10 % of a standard deviation, that step is taken without another linearisation
    and the iteration stops. A step that raises the cost is halved, up to 5 times in all.
    ``start``: normal_equations at (R, p), if already computed."""
    H, g, c, k = normal_equations_python(R, p, obs, model) if start is None else start
    if k < 6:
        raise ValueError(f"refine needs at least 6 seen angles for 6 unknowns, got {k}")
    H_last = None
    halvings = 0
    floor = sigma * sigma
    for _ in range(max_iterations):
        delta = solve(H, g)
        if delta is None:
            break
        H_last = H
        decrease = dot6(g, delta)
        if not decrease > 1e-2 * max(floor, c / max(k - 6, 1)):
            if decrease > 0.0:
                # Take this last small step without paying for another linearisation.
                R, p = step(R, p, delta)
            break
        while True:
            R_new, p_new = step(R, p, delta)
            H_new, g_new, c_new, _ = normal_equations_python(R_new, p_new, obs, model)
            if c_new <= c or halvings >= 5:
                break
            halvings += 1
            delta = [0.5 * v for v in delta]
        if c_new > c:
            break   # no step along the Gauss–Newton direction lowers the cost: at the minimum
        R, p, H, g, c = R_new, p_new, H_new, g_new, c_new
    if H_last is None:
        raise ValueError("refine: the Jacobian is singular (degenerate geometry)")
    return R, p, math.sqrt(c / k), H_last


def covariance(H, sigma: float) -> np.ndarray:
    """σ² (JᵀJ)⁻¹ (6×6, made exactly symmetric) of packed JᵀJ; raises LinAlgError if singular."""
    h_inv = np.linalg.inv(unpack(H))
    return sigma * sigma * 0.5 * (h_inv + h_inv.T)


# The C's calls: each packs its inputs into solver.h's arrays and returns None where the Python must
# run instead (the C deferred, or an input the packing cannot take as doubles: the Python then
# raises its own error). Arrays are made per call (a few hundred ns): no buffer is shared between
# threads, as cffi lets go of the GIL during the call.
_PACK_ERRORS = (TypeError, ValueError, OverflowError, IndexError, AttributeError)
_INT_MAX = 2 ** 31 - 1


def _native_model(ffi, model: PlaneModel):
    """solver.h's model array of a PlaneModel, made once per model."""
    packed = model.packed
    if packed is None:
        g0, g1 = model.g0 or (0.0, 0.0), model.g1 or (0.0, 0.0)
        packed = model.packed = ffi.new("double[]", (
            1.0 if model.ideal else 0.0, *model.o0, *model.o1, model.t0, model.t1, model.ph0, model.ph1,
            0.0 if model.g0 is None else 1.0, *g0, 0.0 if model.g1 is None else 1.0, *g1))
    return packed


def _native_obs(ffi, obs):
    """solver.h's observation array: per sensor (sx, sy, sz, azimuth, elevation, seen bits)."""
    flat = []
    for sx, sy, sz, a, e in obs:
        if a is None:
            flat += (sx, sy, sz, 0.0, 0.0, 0.0) if e is None else (sx, sy, sz, 0.0, e, 2.0)
        else:
            flat += (sx, sy, sz, a, 0.0, 1.0) if e is None else (sx, sy, sz, a, e, 3.0)
    return ffi.new("double[]", flat) if flat else ffi.new("double[1]")


def _native_pose(ffi, R, p):
    """solver.h's pose array: R (9) then p (3)."""
    if len(R) != 9 or len(p) != 3:
        raise ValueError("a pose is a 9-tuple and a 3-tuple")
    return ffi.new("double[12]", (*R, *p))


class Observations(tuple):
    """One solve's seen angles, [(sx, sy, sz, azimuth or None, elevation or None)] as the functions
    here take them (m, object frame; rad; the items tuples), that read the switch and make the C's copy
    of the angles once, at the first call that needs them (``native``: the compiled module, or None:
    the Python runs; ``packed``: that copy). Immutable, so the copy cannot go stale; making one costs
    no more than the tuple (a solve that never calls the C pays nothing)."""

    native = None
    packed = None
    resolved = False


def _solver_library():
    """host.native's compiled module when it is in use and holds the solver (a build older than
    solver.c does not), else None."""
    lib = native.library()
    return lib if lib is not None and hasattr(lib.lib, "solver_gauss_newton") else None


def _native_for(obs):
    """(compiled module, packed observations) for a call, or (None, None): the Python runs."""
    carried = type(obs) is Observations
    if carried and obs.resolved:
        return obs.native, obs.packed
    lib, packed = _solver_library(), None
    if lib is not None:
        try:
            packed = _native_obs(lib.ffi, obs)
        except _PACK_ERRORS:
            lib = None
    if carried:
        obs.native, obs.packed, obs.resolved = lib, packed, True
    return lib, packed


def _native_normal_equations(native_module, R, p, obs, model, packed=None):
    ffi, lib = native_module.ffi, native_module.lib
    try:
        pose = _native_pose(ffi, R, p)
        if packed is None:
            packed = _native_obs(ffi, obs)
        m = _native_model(ffi, model)
    except _PACK_ERRORS:
        return None
    out = ffi.new("double[]", lib.SOLVER_NE_SIZE)
    if lib.solver_normal_equations(pose, packed, len(obs), m, out) != lib.SOLVER_OK:
        return None
    v = ffi.unpack(out, lib.SOLVER_NE_SIZE)
    return tuple(v[0:21]), tuple(v[21:27]), v[27], int(v[28])


def _native_gauss_newton(native_module, R, p, obs, model, sigma, max_iterations, start, packed=None):
    ffi, lib = native_module.ffi, native_module.lib
    if type(max_iterations) is not int or not 0 < max_iterations <= _INT_MAX or not isinstance(sigma, float):
        return None     # the Python's own arithmetic (an int σ squares exactly) or its own error
    try:
        pose = _native_pose(ffi, R, p)
        if packed is None:
            packed = _native_obs(ffi, obs)
        m = _native_model(ffi, model)
        if start is None:
            first = ffi.NULL
        else:
            H, g, c, k = start
            if len(H) != 21 or len(g) != 6 or type(k) is not int:
                return None
            first = ffi.new("double[]", (*H, *g, c, k))
    except _PACK_ERRORS:
        return None
    out = ffi.new("double[]", lib.SOLVER_GN_SIZE)
    if lib.solver_gauss_newton(pose, packed, len(obs), m, sigma, max_iterations, first, out) != lib.SOLVER_OK:
        return None
    v = ffi.unpack(out, lib.SOLVER_GN_SIZE)
    if v[34]:
        R, p = tuple(v[0:9]), tuple(v[9:12])
    return R, p, v[12], tuple(v[13:34])
