/* The pose solve's inner loop in C: host/solvers/scalar.py's normal_equations (ideal and calibrated
 * plane models, gib terms included), its 6x6 Cholesky and Gauss-Newton refinement.
 *
 * Contract: the same bits as the Python, which stays the reference. Every function performs the
 * Python's operations in its order (left to right, no reassociation), on IEEE doubles (Python's
 * floats) with the same libm (math.sin, cos, atan2, asin; sqrt is correctly rounded either way);
 * Python's float % is fmod with its sign fix (py_mod). Built with -O2 -ffp-contract=off and no
 * -ffast-math, so nothing is fused or reordered. The maths it shares with the EKF (the wrap, the
 * rotation of a vector, the plane angle's gradient) is scalar_math.h's, which calls sin and cos one
 * by one; gib's pair goes through the same pointers.
 *
 * Where the Python would raise (ZeroDivisionError, a math domain error) or leave its own float
 * arithmetic (a Cholesky that fails sends scalar.solve to numpy's LU), the C returns SOLVER_DEFER
 * before writing its output, and the caller runs the Python from the start: results and exceptions
 * are then the Python's own. It defers too whenever a NaN reaches its results (only non-finite inputs
 * or overflow make one): which NaN an operation on two NaNs passes on is left open by IEEE 754 and
 * varies with the order a compiler puts the operands in (math.atan2 also makes its own), so NaN
 * bits cannot be copied; the comparisons, written as the Python's, would decide alike.
 *
 * Units: m and rad; layouts in solver.h.
 */
#include <math.h>
#include <string.h>

#include "scalar_math.h"
#include "solver.h"

/* Whether any of v[0..n) is a NaN. */
static int any_nan(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (isnan(v[i]))
            return 1;
    return 0;
}

/* scalar.step: the pose (R, p) moved by delta = (dp, dtheta) into (Rn, pn). */
static int step(const double R[9], const double p[3], const double delta[6], double Rn[9], double pn[3])
{
    double m[9];
    if (rotation_from_vector(delta[3], delta[4], delta[5], m))
        return SOLVER_DEFER;
    matmul3(m, R, Rn);
    pn[0] = p[0] + delta[0];
    pn[1] = p[1] + delta[1];
    pn[2] = p[2] + delta[2];
    return SOLVER_OK;
}

/* scalar.dot6 */
static double dot6(const double a[6], const double b[6])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}

/* scalar.gib on g = (angle, gradient), the terms (gib_sin, gib_cos) = gsc. */
static int gib(double g[4], const double gsc[2])
{
    double gs = gsc[0], gc = gsc[1];
    if (isinf(g[0]))
        return SOLVER_DEFER;            /* math.sin(inf) raises */
    double s = scalar_sin(g[0]), c = scalar_cos(g[0]);
    double f = 1.0 + gs * c - gc * s;
    g[0] = g[0] + gs * s + gc * c;
    g[1] = g[1] * f;
    g[2] = g[2] * f;
    g[3] = g[3] * f;
    return SOLVER_OK;
}

/* scalar.normal_equations' ideal branch: sums in its order; h20 stays exactly zero. */
static int normal_equations_ideal(const double *R, const double *p, const double *obs, int n, double *out)
{
    double h00 = 0.0, h10 = 0.0, h11 = 0.0, h21 = 0.0, h22 = 0.0, h30 = 0.0, h31 = 0.0, h32 = 0.0, h33 = 0.0;
    double h40 = 0.0, h41 = 0.0, h42 = 0.0, h43 = 0.0, h44 = 0.0;
    double h50 = 0.0, h51 = 0.0, h52 = 0.0, h53 = 0.0, h54 = 0.0, h55 = 0.0;
    double g0 = 0.0, g1 = 0.0, g2 = 0.0, g3 = 0.0, g4 = 0.0, g5 = 0.0, c = 0.0;
    int k = 0;
    for (int s = 0; s < n; s++) {
        const double *o = obs + SOLVER_OBS_STRIDE * s;
        double sx = o[0], sy = o[1], sz = o[2];
        int seen = (int)o[SOLVER_OBS_SEEN];
        double ux = R[0] * sx + R[1] * sy + R[2] * sz;
        double uy = R[3] * sx + R[4] * sy + R[5] * sz;
        double uz = R[6] * sx + R[7] * sy + R[8] * sz;
        double X = ux + p[0], Y = uy + p[1], Z = uz + p[2];
        if (seen & 1) {
            double d = wrap(o[3] - atan2(Y, X));
            double rho2 = X * X + Y * Y;
            if (rho2 == 0.0)
                return SOLVER_DEFER;
            double i = 1.0 / rho2;
            double j0 = -Y * i, j1 = X * i;
            double j3 = -uz * j1, j4 = uz * j0, j5 = (ux * X + uy * Y) * i;
            h00 += j0 * j0;
            h10 += j1 * j0;
            h11 += j1 * j1;
            h30 += j3 * j0;
            h31 += j3 * j1;
            h33 += j3 * j3;
            h40 += j4 * j0;
            h41 += j4 * j1;
            h43 += j4 * j3;
            h44 += j4 * j4;
            h50 += j5 * j0;
            h51 += j5 * j1;
            h53 += j5 * j3;
            h54 += j5 * j4;
            h55 += j5 * j5;
            g0 += j0 * d;
            g1 += j1 * d;
            g3 += j3 * d;
            g4 += j4 * d;
            g5 += j5 * d;
            c += d * d;
            k++;
        }
        if (seen & 2) {
            double d = wrap(o[4] - atan2(Y, Z));
            double rho2 = Y * Y + Z * Z;
            if (rho2 == 0.0)
                return SOLVER_DEFER;
            double i = 1.0 / rho2;
            double j1 = Z * i, j2 = -Y * i;
            double j3 = -(uy * Y + uz * Z) * i, j4 = -ux * j2, j5 = ux * j1;
            h11 += j1 * j1;
            h21 += j2 * j1;
            h22 += j2 * j2;
            h31 += j3 * j1;
            h32 += j3 * j2;
            h33 += j3 * j3;
            h41 += j4 * j1;
            h42 += j4 * j2;
            h43 += j4 * j3;
            h44 += j4 * j4;
            h51 += j5 * j1;
            h52 += j5 * j2;
            h53 += j5 * j3;
            h54 += j5 * j4;
            h55 += j5 * j5;
            g1 += j1 * d;
            g2 += j2 * d;
            g3 += j3 * d;
            g4 += j4 * d;
            g5 += j5 * d;
            c += d * d;
            k++;
        }
    }
    double *H = out + SOLVER_NE_H, *g = out + SOLVER_NE_G;
    H[0] = h00, H[1] = h10, H[2] = h11, H[3] = 0.0, H[4] = h21, H[5] = h22;
    H[6] = h30, H[7] = h31, H[8] = h32, H[9] = h33;
    H[10] = h40, H[11] = h41, H[12] = h42, H[13] = h43, H[14] = h44;
    H[15] = h50, H[16] = h51, H[17] = h52, H[18] = h53, H[19] = h54, H[20] = h55;
    g[0] = g0, g[1] = g1, g[2] = g2, g[3] = g3, g[4] = g4, g[5] = g5;
    out[SOLVER_NE_C] = c;
    out[SOLVER_NE_K] = k;
    return SOLVER_OK;
}

/* One residual row (j0..j5, r) into the 28 lower-triangle sums of [J r]^T [J r] (acc: H 21, g 6, c). */
static void accumulate(double *acc, const double j[6], double d)
{
    int m = 0;
    for (int a = 0; a < 6; a++)
        for (int b = 0; b <= a; b++)
            acc[m++] += j[a] * j[b];
    for (int a = 0; a < 6; a++)
        acc[21 + a] += d * j[a];
    acc[27] += d * d;
}

/* scalar._normal_equations_calibrated: each residual row summed in as it is made; the Python
 * makes all rows first, which changes nothing: every sum still runs over the rows in order. */
static int normal_equations_calibrated(const double *R, const double *p, const double *obs, int n,
                                       const double *model, double *out)
{
    const double *o0 = model + SOLVER_M_O0, *o1 = model + SOLVER_M_O1;
    double t0 = model[SOLVER_M_T0], t1 = model[SOLVER_M_T1];
    double ph0 = model[SOLVER_M_PH0], ph1 = model[SOLVER_M_PH1];
    int has_g0 = model[SOLVER_M_HAS_G0] != 0.0, has_g1 = model[SOLVER_M_HAS_G1] != 0.0;
    double acc[28] = {0.0};
    int k = 0;
    for (int s = 0; s < n; s++) {
        const double *o = obs + SOLVER_OBS_STRIDE * s;
        double sx = o[0], sy = o[1], sz = o[2];
        int seen = (int)o[SOLVER_OBS_SEEN];
        double ux = R[0] * sx + R[1] * sy + R[2] * sz;
        double uy = R[3] * sx + R[4] * sy + R[5] * sz;
        double uz = R[6] * sx + R[7] * sy + R[8] * sz;
        double X = ux + p[0], Y = uy + p[1], Z = uz + p[2];
        double g[4], j[6];
        if (seen & 1) {
            if (angle_gradient(X - o0[0], Y - o0[1], Z - o0[2], t0, g))
                return SOLVER_DEFER;
            if (has_g0 && gib(g, model + SOLVER_M_G0))
                return SOLVER_DEFER;
            j[0] = g[1], j[1] = g[2], j[2] = g[3];
            j[3] = uy * j[2] - uz * j[1];
            j[4] = uz * j[0] - ux * j[2];
            j[5] = ux * j[1] - uy * j[0];
            accumulate(acc, j, wrap(o[3] - g[0] - ph0));
            k++;
        }
        if (seen & 2) {
            /* the elevation rotor's frame swaps x and z: the gradient comes back (d/dZ, d/dY, d/dX) */
            if (angle_gradient(Z - o1[2], Y - o1[1], X - o1[0], t1, g))
                return SOLVER_DEFER;
            if (has_g1 && gib(g, model + SOLVER_M_G1))
                return SOLVER_DEFER;
            j[0] = g[3], j[1] = g[2], j[2] = g[1];
            j[3] = uy * j[2] - uz * j[1];
            j[4] = uz * j[0] - ux * j[2];
            j[5] = ux * j[1] - uy * j[0];
            accumulate(acc, j, wrap(o[4] - g[0] - ph1));
            k++;
        }
    }
    memcpy(out, acc, sizeof acc);
    out[SOLVER_NE_K] = k;
    return SOLVER_OK;
}

static int normal_equations(const double *R, const double *p, const double *obs, int n, const double *model,
                            double *out)
{
    if (model[SOLVER_M_IDEAL] != 0.0)
        return normal_equations_ideal(R, p, obs, n, out);
    return normal_equations_calibrated(R, p, obs, n, model, out);
}

/* scalar.cholesky: the lower factor L of packed H, row by row; 0 when H is not positive definite. */
static int cholesky(const double *h, double *l)
{
    double d, i0, i1, i2, i3, i4;
    if (!(h[0] > 0.0))
        return 0;
    l[0] = sqrt(h[0]);
    i0 = 1.0 / l[0];
    l[1] = h[1] * i0, l[3] = h[3] * i0, l[6] = h[6] * i0, l[10] = h[10] * i0, l[15] = h[15] * i0;
    d = h[2] - l[1] * l[1];
    if (!(d > 0.0))
        return 0;
    l[2] = sqrt(d);
    i1 = 1.0 / l[2];
    l[4] = (h[4] - l[3] * l[1]) * i1, l[7] = (h[7] - l[6] * l[1]) * i1;
    l[11] = (h[11] - l[10] * l[1]) * i1, l[16] = (h[16] - l[15] * l[1]) * i1;
    d = h[5] - l[3] * l[3] - l[4] * l[4];
    if (!(d > 0.0))
        return 0;
    l[5] = sqrt(d);
    i2 = 1.0 / l[5];
    l[8] = (h[8] - l[6] * l[3] - l[7] * l[4]) * i2;
    l[12] = (h[12] - l[10] * l[3] - l[11] * l[4]) * i2;
    l[17] = (h[17] - l[15] * l[3] - l[16] * l[4]) * i2;
    d = h[9] - l[6] * l[6] - l[7] * l[7] - l[8] * l[8];
    if (!(d > 0.0))
        return 0;
    l[9] = sqrt(d);
    i3 = 1.0 / l[9];
    l[13] = (h[13] - l[10] * l[6] - l[11] * l[7] - l[12] * l[8]) * i3;
    l[18] = (h[18] - l[15] * l[6] - l[16] * l[7] - l[17] * l[8]) * i3;
    d = h[14] - l[10] * l[10] - l[11] * l[11] - l[12] * l[12] - l[13] * l[13];
    if (!(d > 0.0))
        return 0;
    l[14] = sqrt(d);
    i4 = 1.0 / l[14];
    l[19] = (h[19] - l[15] * l[10] - l[16] * l[11] - l[17] * l[12] - l[18] * l[13]) * i4;
    d = h[20] - l[15] * l[15] - l[16] * l[16] - l[17] * l[17] - l[18] * l[18] - l[19] * l[19];
    if (!(d > 0.0))
        return 0;
    l[20] = sqrt(d);
    return 1;
}

/* scalar.cholesky_solve: x with L L^T x = b. */
static void cholesky_solve(const double *l, const double *b, double *x)
{
    double l00 = l[0], l10 = l[1], l11 = l[2], l20 = l[3], l21 = l[4], l22 = l[5];
    double l30 = l[6], l31 = l[7], l32 = l[8], l33 = l[9], l40 = l[10], l41 = l[11], l42 = l[12];
    double l43 = l[13], l44 = l[14], l50 = l[15], l51 = l[16], l52 = l[17], l53 = l[18], l54 = l[19];
    double l55 = l[20];
    double y0 = b[0] / l00;
    double y1 = (b[1] - l10 * y0) / l11;
    double y2 = (b[2] - l20 * y0 - l21 * y1) / l22;
    double y3 = (b[3] - l30 * y0 - l31 * y1 - l32 * y2) / l33;
    double y4 = (b[4] - l40 * y0 - l41 * y1 - l42 * y2 - l43 * y3) / l44;
    double y5 = (b[5] - l50 * y0 - l51 * y1 - l52 * y2 - l53 * y3 - l54 * y4) / l55;
    double x5 = y5 / l55;
    double x4 = (y4 - l54 * x5) / l44;
    double x3 = (y3 - l43 * x4 - l53 * x5) / l33;
    double x2 = (y2 - l32 * x3 - l42 * x4 - l52 * x5) / l22;
    double x1 = (y1 - l21 * x2 - l31 * x3 - l41 * x4 - l51 * x5) / l11;
    double x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3 - l40 * x4 - l50 * x5) / l00;
    x[0] = x0, x[1] = x1, x[2] = x2, x[3] = x3, x[4] = x4, x[5] = x5;
}

/* scalar.normal_equations at pose (R, p). */
int solver_normal_equations(const double *pose, const double *obs, int n, const double *model, double *out)
{
    double tmp[SOLVER_NE_SIZE];
    if (normal_equations(pose, pose + 9, obs, n, model, tmp) || any_nan(tmp, SOLVER_NE_SIZE))
        return SOLVER_DEFER;
    memcpy(out, tmp, sizeof tmp);
    return SOLVER_OK;
}

/* scalar.gauss_newton from pose; start: normal_equations at it (SOLVER_NE_SIZE), or NULL. */
int solver_gauss_newton(const double *pose, const double *obs, int n, const double *model, double sigma,
                        int max_iterations, const double *start, double *out)
{
    double R[9], p[3], ne[SOLVER_NE_SIZE], ne_new[SOLVER_NE_SIZE], H_last[21];
    double R_new[9], p_new[3], l[21], delta[6];
    int moved = 0, have_last = 0, halvings = 0;
    memcpy(R, pose, sizeof R);
    memcpy(p, pose + 9, sizeof p);
    if (start != NULL)
        memcpy(ne, start, sizeof ne);
    else if (normal_equations(R, p, obs, n, model, ne))
        return SOLVER_DEFER;
    if (any_nan(ne, SOLVER_NE_SIZE) || any_nan(pose, SOLVER_POSE_SIZE))
        return SOLVER_DEFER;
    double k = ne[SOLVER_NE_K];
    if (!(k >= 6.0))
        return SOLVER_DEFER;            /* the Python raises: too few angles */
    double floor = sigma * sigma;
    double dof = k - 6.0 > 1.0 ? k - 6.0 : 1.0;
    for (int it = 0; it < max_iterations; it++) {
        double *H = ne + SOLVER_NE_H, *g = ne + SOLVER_NE_G, c = ne[SOLVER_NE_C];
        if (!cholesky(H, l))
            return SOLVER_DEFER;        /* scalar.solve goes to numpy's LU */
        cholesky_solve(l, g, delta);
        memcpy(H_last, H, sizeof H_last);
        have_last = 1;
        double decrease = dot6(g, delta);
        double var = c / dof;
        double noise = var > floor ? var : floor;     /* Python's max(floor, var): the first unless greater */
        if (!(decrease > 1e-2 * noise)) {
            if (decrease > 0.0) {
                /* the last small step, taken without another linearisation */
                if (step(R, p, delta, R_new, p_new))
                    return SOLVER_DEFER;
                memcpy(R, R_new, sizeof R);
                memcpy(p, p_new, sizeof p);
                moved = 1;
            }
            break;
        }
        double c_new;
        for (;;) {
            if (step(R, p, delta, R_new, p_new) || normal_equations(R_new, p_new, obs, n, model, ne_new)
                || any_nan(ne_new, SOLVER_NE_SIZE))
                return SOLVER_DEFER;
            c_new = ne_new[SOLVER_NE_C];
            if (c_new <= c || halvings >= 5)
                break;
            halvings++;
            for (int m = 0; m < 6; m++)
                delta[m] = 0.5 * delta[m];
        }
        if (c_new > c)
            break;                      /* no step along the direction lowers the cost */
        memcpy(R, R_new, sizeof R);
        memcpy(p, p_new, sizeof p);
        memcpy(ne, ne_new, sizeof ne);
        moved = 1;
    }
    if (!have_last)
        return SOLVER_DEFER;            /* the Python raises: no linearisation */
    memcpy(out + SOLVER_GN_R, R, sizeof R);
    memcpy(out + SOLVER_GN_P, p, sizeof p);
    out[SOLVER_GN_RMS] = sqrt(ne[SOLVER_NE_C] / k);
    memcpy(out + SOLVER_GN_H, H_last, sizeof H_last);
    out[SOLVER_GN_MOVED] = moved;
    return any_nan(out, SOLVER_GN_SIZE) ? SOLVER_DEFER : SOLVER_OK;
}
