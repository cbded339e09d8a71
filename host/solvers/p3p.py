"""Closed-form P3P: every real pose from three bearings and three object points.

Lambda Twist (Persson & Nordberg, ECCV 2018): the three law-of-cosines equations in the ranges
λ are quadrics; a degenerate member of their pencil (one root of a cubic) splits into two planes
through the origin, each plane turns the problem into one quadratic, and the pose follows from
the ranges. Up to four real solutions. Two changes for long range, where the bearings of a 10 cm
constellation at 5 m are nearly parallel: the squared sines enter as |y_i × y_j|² (no 1 − c²
cancellation), and the ranges get a few Newton steps on the original equations.

Two forms: ``p3p`` for one problem (plain floats: no small-array overhead; ``p3p_floats_near``
also gives the poses of near-double complex roots) and ``p3p_batch`` vectorised over M problems. Both return object→base rotations R and positions t with λ_i y_i =
R x_i + t.
"""
from __future__ import annotations

import math

import numpy as np


_THIRD = 2.0 * math.pi / 3.0


def _cubic_root(b: float, c: float, d: float) -> float:
    """One real root of g³ + b g² + c g + d, the outermost (steepest) one, Newton-polished."""
    # Depressed cubic t³ + p t + q with g = t − b/3.
    p = c - b * b / 3.0
    q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d
    disc = q * q / 4.0 + p * p * p / 27.0
    if disc >= 0.0:
        s = math.sqrt(disc)
        u = -q / 2.0 + (s if q <= 0 else -s)   # avoid cancellation
        u = math.copysign(abs(u) ** (1.0 / 3.0), u)
        t = u - p / (3.0 * u) if u != 0.0 else 0.0
    else:
        m = 2.0 * math.sqrt(-p / 3.0)
        arg = 3.0 * q / (p * m)
        theta = math.acos(max(-1.0, min(1.0, arg))) / 3.0
        # The largest-magnitude of the three roots is the steepest one.
        t0, t1, t2 = m * math.cos(theta), m * math.cos(theta - _THIRD), m * math.cos(theta - 2.0 * _THIRD)
        t = t0
        if abs(t1) > abs(t):
            t = t1
        if abs(t2) > abs(t):
            t = t2
    g = t - b / 3.0
    for _ in range(3):
        f = ((g + b) * g + c) * g + d
        fp = (3.0 * g + 2.0 * b) * g + c
        if fp == 0.0:
            break
        g -= f / fp
    return g


def _quadratic(b: float, c: float):
    """Real roots of x² + b x + c, or () when complex; computed without cancellation."""
    disc = b * b - 4.0 * c
    if disc < 0.0:
        return ()
    s = math.sqrt(disc)
    r1 = 0.5 * (-b - s) if b > 0 else 0.5 * (-b + s)
    return (r1, c / r1) if r1 != 0.0 else (0.0, -b)


def _refine_ranges(l1, l2, l3, a12, a13, a23, b12, b13, b23):
    # Newton on λi² + λj² + bij λi λj = aij; stops when a step would not reduce the residual.
    r1 = l1 * l1 + l2 * l2 + b12 * l1 * l2 - a12
    r2 = l1 * l1 + l3 * l3 + b13 * l1 * l3 - a13
    r3 = l2 * l2 + l3 * l3 + b23 * l2 * l3 - a23
    e = abs(r1) + abs(r2) + abs(r3)
    tol = 1e-15 * (a12 + a13 + a23)
    for _ in range(4):
        if e < tol:
            break
        v0, v1 = 2 * l1 + b12 * l2, 2 * l2 + b12 * l1
        v3, v5 = 2 * l1 + b13 * l3, 2 * l3 + b13 * l1
        v7, v8 = 2 * l2 + b23 * l3, 2 * l3 + b23 * l2
        det = -v0 * v5 * v7 - v1 * v3 * v8
        if det == 0.0:
            break
        d1 = (-v5 * v7 * r1 - v1 * v8 * r2 + v1 * v5 * r3) / det
        d2 = (-v3 * v8 * r1 + v0 * v8 * r2 - v0 * v5 * r3) / det
        d3 = (v3 * v7 * r1 - v0 * v7 * r2 - v1 * v3 * r3) / det
        n1, n2, n3 = l1 - d1, l2 - d2, l3 - d3
        s1 = n1 * n1 + n2 * n2 + b12 * n1 * n2 - a12
        s2 = n1 * n1 + n3 * n3 + b13 * n1 * n3 - a13
        s3 = n2 * n2 + n3 * n3 + b23 * n2 * n3 - a23
        e_new = abs(s1) + abs(s2) + abs(s3)
        if e_new > e:
            break
        # The residuals at the accepted point are the next iteration's: no need to recompute.
        l1, l2, l3, r1, r2, r3, e = n1, n2, n3, s1, s2, s3, e_new
    return l1, l2, l3


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def p3p(bearings, points) -> list[tuple[np.ndarray, np.ndarray]]:
    """All real poses (R (3,3), t (3,)) with λ_i y_i = R x_i + t, λ_i > 0, for unit bearings (3, 3)
    and object points (3, 3); up to four, unordered, possibly empty for degenerate input."""
    y1, y2, y3 = np.asarray(bearings, float).tolist()
    x1, x2, x3 = np.asarray(points, float).tolist()
    return [(np.array(R).reshape(3, 3), np.array(t)) for R, t in p3p_floats(y1, y2, y3, x1, x2, x3)]


def p3p_floats(y1, y2, y3, x1, x2, x3, x_inv=None) -> list[tuple[tuple, tuple]]:
    """p3p on 3-sequences of floats: [(R as a row-major 9-tuple, t 3-tuple)]. ``x_inv``, if given,
    is object_frame(x1, x2, x3), which depends on the constellation only."""
    return p3p_floats_near(y1, y2, y3, x1, x2, x3, x_inv, tolerance=-1.0)[0]


def p3p_floats_near(y1, y2, y3, x1, x2, x3, x_inv=None, tolerance: float = math.inf):
    """p3p_floats and, second, the poses at the real part of each complex-conjugate pair of roots:
    (real solutions, near solutions). Noise turns two real solutions near a double root (a
    near-frontal triangle far away) into such a pair; its real part is then the nearest real
    pose to both, not an exact fit, for the caller to refine on the angles. Only pairs whose
    real part misfits the triangle's sides by at most ``tolerance`` (rad) times the range are
    kept: most complex pairs are far from any real solution."""
    c12, c13, c23 = _dot(y1, y2), _dot(y1, y3), _dot(y2, y3)
    b12, b13, b23 = -2.0 * c12, -2.0 * c13, -2.0 * c23
    k12, k13, k23 = _cross(y1, y2), _cross(y1, y3), _cross(y2, y3)
    s12, s13, s23 = _dot(k12, k12), _dot(k13, k13), _dot(k23, k23)
    d12 = (x1[0] - x2[0], x1[1] - x2[1], x1[2] - x2[2])
    d13 = (x1[0] - x3[0], x1[1] - x3[1], x1[2] - x3[2])
    d23 = (x2[0] - x3[0], x2[1] - x3[1], x2[2] - x3[2])
    a12, a13, a23 = _dot(d12, d12), _dot(d13, d13), _dot(d23, d23)
    if min(a12, a13, a23) == 0.0:
        return [], []

    # det(D1 − g D2) = 0, D1 = M12 a23 − M23 a12, D2 = M13 a23 − M23 a13 (the paper's eq. 7).
    blob = c12 * c23 * c13 - 1.0
    p3 = a13 * (a23 * s13 - a13 * s23)
    p2 = 2.0 * blob * a23 * a13 + a13 * (2.0 * a12 + a13) * s23 + a23 * (a23 - a12) * s13
    p1 = a23 * (a13 - a23) * s12 - a12 * a12 * s23 - 2.0 * a12 * (blob * a23 + a13 * s23)
    p0 = a12 * (a12 * s23 - a23 * s12)
    if p3 == 0.0:
        return [], []
    g = _cubic_root(p2 / p3, p1 / p3, p0 / p3)

    # The degenerate conic A = D1 − g D2 (symmetric, one eigenvalue 0).
    A00 = a23 * (1.0 - g)
    A01 = a23 * b12 * 0.5
    A02 = -a23 * b13 * g * 0.5
    A11 = a23 - a12 + a13 * g
    A12 = b23 * (a13 * g - a12) * 0.5
    A22 = g * (a13 - a23) - a12
    roots = _quadratic(-(A00 + A11 + A22),
                       A00 * A11 + A00 * A22 + A11 * A22 - A01 * A01 - A02 * A02 - A12 * A12)
    if not roots:
        return [], []
    e1, e2 = sorted(roots, key=abs, reverse=True)
    if e1 == 0.0:
        return [], []
    vecs = []
    for e in (e1, e2):
        det = (A00 - e) * (A11 - e) - A01 * A01
        if det == 0.0:
            return [], []
        u0 = (A02 * (e - A11) + A01 * A12) / det
        u1 = (A12 * (e - A00) + A01 * A02) / det
        n = 1.0 / math.sqrt(u0 * u0 + u1 * u1 + 1.0)
        vecs.append((u0 * n, u1 * n, n))
    v1, v2 = vecs
    v = math.sqrt(max(0.0, -e2 / e1))

    lambdas, near_lambdas = [], []
    for s in (v, -v):
        # (v1 − s v2) · λ = 0, so λ1 = w0 λ2 + w1 λ3.
        den = s * v2[0] - v1[0]
        if den == 0.0:
            continue
        w0 = (v1[1] - s * v2[1]) / den
        w1 = (v1[2] - s * v2[2]) / den
        qa = (a13 - a12) * w1 * w1 - a12 * b13 * w1 - a12
        if qa == 0.0:
            continue
        qb = (a13 * b12 * w1 - a12 * b13 * w0 - 2.0 * w0 * w1 * (a12 - a13)) / qa
        qc = ((a13 - a12) * w0 * w0 + a13 * b12 * w0 + a13) / qa
        taus = _quadratic(qb, qc)
        near = not taus
        for tau in taus or ((-0.5 * qb,) if tolerance >= 0.0 else ()):
            if tau <= 0.0:
                continue
            d = a23 / (tau * (b23 + tau) + 1.0)
            if d <= 0.0:
                continue
            l2 = math.sqrt(d)
            l3 = tau * l2
            l1 = w0 * l2 + w1 * l3
            if l1 < 0.0:
                continue
            if near:
                # No real root to polish towards; the pose is refined on the angles instead. A
                # side misfit of δ needs the bearings moved by about δ / range.
                misfit = max(abs(l1 * l1 + l2 * l2 + b12 * l1 * l2 - a12) / math.sqrt(a12),
                             abs(l1 * l1 + l3 * l3 + b13 * l1 * l3 - a13) / math.sqrt(a13))
                if misfit <= 2.0 * tolerance * l2:      # |r| / √a ≈ 2 δ; r23 = 0 by construction
                    near_lambdas.append((l1, l2, l3))
            else:
                lambdas.append(_refine_ranges(l1, l2, l3, a12, a13, a23, b12, b13, b23))

    out_near = [_rigid_pose(l1, l2, l3, y1, y2, y3, x1, x2, x3) for l1, l2, l3 in near_lambdas]
    if not lambdas:
        return [], out_near
    # R maps the object triangle's frame (d12, d13, d12 × d13) onto the base one (e12, e13, e12 × e13).
    X_inv = object_frame(x1, x2, x3) if x_inv is None else x_inv
    if X_inv is None:
        return [], out_near
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = X_inv
    x10, x11, x12 = x1
    out = []
    for l1, l2, l3 in lambdas:
        r10, r11, r12 = l1 * y1[0], l1 * y1[1], l1 * y1[2]
        e0, e1, e2 = r10 - l2 * y2[0], r11 - l2 * y2[1], r12 - l2 * y2[2]
        f0, f1, f2 = r10 - l3 * y3[0], r11 - l3 * y3[1], r12 - l3 * y3[2]
        c0, c1, c2 = e1 * f2 - e2 * f1, e2 * f0 - e0 * f2, e0 * f1 - e1 * f0
        R = (e0 * i00 + f0 * i10 + c0 * i20, e0 * i01 + f0 * i11 + c0 * i21, e0 * i02 + f0 * i12 + c0 * i22,
             e1 * i00 + f1 * i10 + c1 * i20, e1 * i01 + f1 * i11 + c1 * i21, e1 * i02 + f1 * i12 + c1 * i22,
             e2 * i00 + f2 * i10 + c2 * i20, e2 * i01 + f2 * i11 + c2 * i21, e2 * i02 + f2 * i12 + c2 * i22)
        t = (r10 - (R[0] * x10 + R[1] * x11 + R[2] * x12),
             r11 - (R[3] * x10 + R[4] * x11 + R[5] * x12),
             r12 - (R[6] * x10 + R[7] * x11 + R[8] * x12))
        out.append((R, t))
    return out, out_near


def _unit_frame(a0, a1, a2, b0, b1, b2):
    """Rows of the right-handed orthonormal frame with a first and a × b third."""
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    na = 1.0 / math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    nc = 1.0 / math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    a0, a1, a2, c0, c1, c2 = a0 * na, a1 * na, a2 * na, c0 * nc, c1 * nc, c2 * nc
    return (a0, a1, a2), (c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0), (c0, c1, c2)


def _rigid_pose(l1, l2, l3, y1, y2, y3, x1, x2, x3):
    """The rigid pose (R 9-tuple, t) taking x_i near λ_i y_i when the ranges fit only nearly: the
    triangles' orthonormal frames matched, centroids onto each other."""
    q1 = (l1 * y1[0], l1 * y1[1], l1 * y1[2])
    q2 = (l2 * y2[0], l2 * y2[1], l2 * y2[2])
    q3 = (l3 * y3[0], l3 * y3[1], l3 * y3[2])
    B = _unit_frame(q1[0] - q2[0], q1[1] - q2[1], q1[2] - q2[2], q1[0] - q3[0], q1[1] - q3[1], q1[2] - q3[2])
    O = _unit_frame(x1[0] - x2[0], x1[1] - x2[1], x1[2] - x2[2], x1[0] - x3[0], x1[1] - x3[1], x1[2] - x3[2])
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = B
    (o0, o1, o2), (o3, o4, o5), (o6, o7, o8) = O
    R = (b0 * o0 + b3 * o3 + b6 * o6, b0 * o1 + b3 * o4 + b6 * o7, b0 * o2 + b3 * o5 + b6 * o8,
         b1 * o0 + b4 * o3 + b7 * o6, b1 * o1 + b4 * o4 + b7 * o7, b1 * o2 + b4 * o5 + b7 * o8,
         b2 * o0 + b5 * o3 + b8 * o6, b2 * o1 + b5 * o4 + b8 * o7, b2 * o2 + b5 * o5 + b8 * o8)
    cq = [(q1[i] + q2[i] + q3[i]) / 3.0 for i in range(3)]
    cx = [(x1[i] + x2[i] + x3[i]) / 3.0 for i in range(3)]
    t = (cq[0] - (R[0] * cx[0] + R[1] * cx[1] + R[2] * cx[2]),
         cq[1] - (R[3] * cx[0] + R[4] * cx[1] + R[5] * cx[2]),
         cq[2] - (R[6] * cx[0] + R[7] * cx[1] + R[8] * cx[2]))
    return R, t


def object_frame(x1, x2, x3):
    """The inverse of the object triangle's frame (d12, d13, d12 × d13) as rows, None if degenerate."""
    d12 = (x1[0] - x2[0], x1[1] - x2[1], x1[2] - x2[2])
    d13 = (x1[0] - x3[0], x1[1] - x3[1], x1[2] - x3[2])
    return _inverse3(d12, d13, _cross(d12, d13))


def _inverse3(c0, c1, c2):
    """Inverse of the matrix with columns c0, c1, c2, as rows of floats; None when singular."""
    r0, r1, r2 = _cross(c1, c2), _cross(c2, c0), _cross(c0, c1)
    det = _dot(c0, r0)
    if det == 0.0:
        return None
    return [[v / det for v in r0], [v / det for v in r1], [v / det for v in r2]]


def _cubic_root_batch(b, c, d):
    p = c - b * b / 3.0
    q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d
    disc = q * q / 4.0 + p * p * p / 27.0
    one = disc >= 0.0
    s = np.sqrt(np.where(one, disc, 0.0))
    u = -q / 2.0 + np.where(q <= 0, s, -s)
    u = np.cbrt(u)
    t_one = np.where(u != 0.0, u - p / (3.0 * np.where(u != 0.0, u, 1.0)), 0.0)
    m = 2.0 * np.sqrt(np.where(one, 0.0, -p / 3.0))
    arg = np.clip(3.0 * q / np.where(one, 1.0, p * m), -1.0, 1.0)
    theta = np.arccos(arg) / 3.0
    roots = m[..., None] * np.cos(theta[..., None] - 2.0 * np.pi / 3.0 * np.arange(3))
    t_three = np.take_along_axis(roots, np.argmax(np.abs(roots), axis=-1)[..., None], -1)[..., 0]
    g = np.where(one, t_one, t_three) - b / 3.0
    for _ in range(3):
        f = ((g + b) * g + c) * g + d
        fp = (3.0 * g + 2.0 * b) * g + c
        g = g - np.where(fp != 0.0, f / np.where(fp != 0.0, fp, 1.0), 0.0)
    return g


def _quadratic_batch(b, c):
    disc = b * b - 4.0 * c
    real = disc >= 0.0
    s = np.sqrt(np.where(real, disc, 0.0))
    r1 = np.where(b > 0, 0.5 * (-b - s), 0.5 * (-b + s))
    nz = r1 != 0.0
    r2 = np.where(nz, c / np.where(nz, r1, 1.0), -b)
    return r1, r2, real


def p3p_batch(bearings, points):
    """Vectorised p3p: bearings (M, 3, 3) unit rows, points (M, 3, 3) or (3, 3) →
    rotations (M, 4, 3, 3), positions (M, 4, 3), valid (M, 4)."""
    R, t, valid = p3p_batch_components(bearings, points)
    return np.stack(R, axis=-1).reshape(R[0].shape + (3, 3)), np.stack(t, axis=-1), valid


def p3p_batch_components(bearings, points):
    """p3p_batch with its results as components: R as 9 arrays (M, 4) (row-major), t as 3 arrays
    (M, 4), and valid (M, 4)."""
    y = np.asarray(bearings, float)
    x = np.broadcast_to(np.asarray(points, float), y.shape)
    # Components as contiguous (M,) arrays: far faster than small-axis einsum and cross.
    Y = np.ascontiguousarray(np.moveaxis(y, (1, 2), (0, 1)))           # (3 bearings, 3 comps, M)
    Xp = np.ascontiguousarray(np.moveaxis(x, (1, 2), (0, 1)))
    y1, y2, y3 = Y
    dot = lambda u, v: u[0] * v[0] + u[1] * v[1] + u[2] * v[2]          # noqa: E731
    cross = lambda u, v: (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],  # noqa: E731
                          u[0] * v[1] - u[1] * v[0])
    c12, c13, c23 = dot(y1, y2), dot(y1, y3), dot(y2, y3)
    b12, b13, b23 = -2.0 * c12, -2.0 * c13, -2.0 * c23
    k12, k13, k23 = cross(y1, y2), cross(y1, y3), cross(y2, y3)
    s12, s13, s23 = dot(k12, k12), dot(k13, k13), dot(k23, k23)
    d12, d13, d23 = Xp[0] - Xp[1], Xp[0] - Xp[2], Xp[1] - Xp[2]
    a12, a13, a23 = dot(d12, d12), dot(d13, d13), dot(d23, d23)

    with np.errstate(all="ignore"):
        blob = c12 * c23 * c13 - 1.0
        p3 = a13 * (a23 * s13 - a13 * s23)
        p2 = 2.0 * blob * a23 * a13 + a13 * (2.0 * a12 + a13) * s23 + a23 * (a23 - a12) * s13
        p1 = a23 * (a13 - a23) * s12 - a12 * a12 * s23 - 2.0 * a12 * (blob * a23 + a13 * s23)
        p0 = a12 * (a12 * s23 - a23 * s12)
        g = _cubic_root_batch(p2 / p3, p1 / p3, p0 / p3)

        A00 = a23 * (1.0 - g)
        A01 = a23 * b12 * 0.5
        A02 = -a23 * b13 * g * 0.5
        A11 = a23 - a12 + a13 * g
        A12 = b23 * (a13 * g - a12) * 0.5
        A22 = g * (a13 - a23) - a12
        r1, r2, ok = _quadratic_batch(-(A00 + A11 + A22),
                                      A00 * A11 + A00 * A22 + A11 * A22 - A01 ** 2 - A02 ** 2 - A12 ** 2)
        swap = np.abs(r1) < np.abs(r2)
        e1, e2 = np.where(swap, r2, r1), np.where(swap, r1, r2)
        vecs = []
        for e in (e1, e2):
            det = (A00 - e) * (A11 - e) - A01 * A01
            u0 = (A02 * (e - A11) + A01 * A12) / det
            u1 = (A12 * (e - A00) + A01 * A02) / det
            n = 1.0 / np.sqrt(u0 * u0 + u1 * u1 + 1.0)
            vecs.append((u0 * n, u1 * n, n))
        v1, v2 = vecs
        v = np.sqrt(np.maximum(0.0, -e2 / e1))

        lam, valid = [], []
        for s in (v, -v):
            den = s * v2[0] - v1[0]
            w0 = (v1[1] - s * v2[1]) / den
            w1 = (v1[2] - s * v2[2]) / den
            qa = (a13 - a12) * w1 * w1 - a12 * b13 * w1 - a12
            qb = (a13 * b12 * w1 - a12 * b13 * w0 - 2.0 * w0 * w1 * (a12 - a13)) / qa
            qc = ((a13 - a12) * w0 * w0 + a13 * b12 * w0 + a13) / qa
            t1, t2, real = _quadratic_batch(qb, qc)
            for tau in (t1, t2):
                d = a23 / (tau * (b23 + tau) + 1.0)
                l2 = np.sqrt(np.abs(d))
                l3 = tau * l2
                l1 = w0 * l2 + w1 * l3
                good = ok & real & (tau > 0) & (d > 0) & (l1 >= 0)
                good &= np.isfinite(l1) & np.isfinite(l2) & np.isfinite(l3)
                lam.append([np.where(good, l, 1.0) for l in (l1, l2, l3)])
                valid.append(good)
        # Newton on the range equations, as in the scalar form (accept only improving steps).
        for k, (l1, l2, l3) in enumerate(lam):
            for _ in range(2):
                r1 = l1 * l1 + l2 * l2 + b12 * l1 * l2 - a12
                r2 = l1 * l1 + l3 * l3 + b13 * l1 * l3 - a13
                r3 = l2 * l2 + l3 * l3 + b23 * l2 * l3 - a23
                v0, v1_, v3 = 2 * l1 + b12 * l2, 2 * l2 + b12 * l1, 2 * l1 + b13 * l3
                v5, v7, v8 = 2 * l3 + b13 * l1, 2 * l2 + b23 * l3, 2 * l3 + b23 * l2
                det = -v0 * v5 * v7 - v1_ * v3 * v8
                n1 = l1 - (-v5 * v7 * r1 - v1_ * v8 * r2 + v1_ * v5 * r3) / det
                n2 = l2 - (-v3 * v8 * r1 + v0 * v8 * r2 - v0 * v5 * r3) / det
                n3 = l3 - (v3 * v7 * r1 - v0 * v7 * r2 - v1_ * v3 * r3) / det
                e_old = np.abs(r1) + np.abs(r2) + np.abs(r3)
                e_new = (np.abs(n1 * n1 + n2 * n2 + b12 * n1 * n2 - a12)
                         + np.abs(n1 * n1 + n3 * n3 + b13 * n1 * n3 - a13)
                         + np.abs(n2 * n2 + n3 * n3 + b23 * n2 * n3 - a23))
                better = e_new <= e_old      # False for NaN too
                l1, l2, l3 = (np.where(better, n, o) for n, o in ((n1, l1), (n2, l2), (n3, l3)))
            lam[k] = (l1, l2, l3)

        # R maps the object triangle's frame (d12, d13, d12 × d13) onto the base one.
        e3x = cross(d12, d13)
        Xm = np.stack([np.stack(d12, -1), np.stack(d13, -1), np.stack(e3x, -1)], axis=-1)  # (M,3,3) columns
        X_inv = np.linalg.inv(np.where(np.isfinite(Xm), Xm, 0.0) + np.eye(3) * 1e-300)
        Xi = [[np.ascontiguousarray(X_inv[:, a, j]) for j in range(3)] for a in range(3)]
        x1 = Xp[0]
        Rs, ts = [], []
        for l1, l2, l3 in lam:
            r1 = [l1 * c for c in y1]
            e12 = [r1[i] - l2 * y2[i] for i in range(3)]
            e13 = [r1[i] - l3 * y3[i] for i in range(3)]
            e3 = cross(e12, e13)
            Rk = [e12[i] * Xi[0][j] + e13[i] * Xi[1][j] + e3[i] * Xi[2][j] for i in range(3) for j in range(3)]
            Rs.append(Rk)
            ts.append([r1[i] - (Rk[3 * i] * x1[0] + Rk[3 * i + 1] * x1[1] + Rk[3 * i + 2] * x1[2])
                       for i in range(3)])
        # Components over (M, 4 candidates).
        R = [np.stack([Rk[c] for Rk in Rs], axis=1) for c in range(9)]
        t = [np.stack([tk[c] for tk in ts], axis=1) for c in range(3)]
        valid = np.stack(valid, axis=1)
    for c in R + t:
        valid &= np.isfinite(c)
    return R, t, valid

