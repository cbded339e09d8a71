/* The scalar maths of host/solvers/scalar.py that both the EKF (ekf.c) and the pose solve (solver.c) do
 * in C, with the Python's bits: the same operations in the same order, the same libm. sin and cos are
 * called through pointers so the compiler cannot merge a pair into one sincos call, whose last bits need
 * not be theirs. Where the Python would raise, a function returns SCALAR_DOMAIN (math domain error) or
 * SCALAR_ZERO_DIV (ZeroDivisionError) before writing its output; SCALAR_OK (0) else.
 *
 * Static functions in a header: each translation unit keeps its own copy, inlined where it pays.
 */
#ifndef DUALSWEEP_SCALAR_MATH_H
#define DUALSWEEP_SCALAR_MATH_H

#include <math.h>
#include <string.h>

#define SCALAR_OK 0
#define SCALAR_DOMAIN 1
#define SCALAR_ZERO_DIV 2

static const double SCALAR_PI = 3.141592653589793;
static const double SCALAR_TWO_PI = 6.283185307179586;

static double (*volatile scalar_sin)(double) = sin;
static double (*volatile scalar_cos)(double) = cos;

/* Python's float % (Objects/floatobject.c float_rem): fmod, then the sign of the divisor. */
static double py_mod(double x, double m)
{
    double r = fmod(x, m);
    if (r != 0.0) {                     /* NaN too, as Python's `if (mod)` */
        if ((m < 0) != (r < 0))
            r += m;
    } else {
        r = copysign(0.0, m);
    }
    return r;
}

/* scalar.wrap: into [-pi, pi). */
static double wrap(double d)
{
    if (-SCALAR_PI <= d && d < SCALAR_PI)
        return d;
    return py_mod(d + SCALAR_PI, SCALAR_TWO_PI) - SCALAR_PI;
}

/* scalar.rotation_from_vector: exp([v]x), row-major. */
static int rotation_from_vector(double x, double y, double z, double m[9])
{
    double t2 = x * x + y * y + z * z;
    double a, b;
    if (t2 < 1e-12) {
        a = 1.0 - t2 / 6.0;
        b = 0.5 - t2 / 24.0;
    } else {
        if (isinf(t2))
            return SCALAR_DOMAIN;       /* math.sin(inf) raises */
        double t = sqrt(t2);
        a = scalar_sin(t) / t;
        b = (1.0 - scalar_cos(t)) / t2;
    }
    double bxy = b * x * y, bxz = b * x * z, byz = b * y * z;
    m[0] = 1.0 - b * (y * y + z * z);
    m[1] = bxy - a * z;
    m[2] = bxz + a * y;
    m[3] = bxy + a * z;
    m[4] = 1.0 - b * (x * x + z * z);
    m[5] = byz - a * x;
    m[6] = bxz - a * y;
    m[7] = byz + a * x;
    m[8] = 1.0 - b * (x * x + y * y);
    return SCALAR_OK;
}

/* scalar.matmul3: out = A B (out may be either). */
static void matmul3(const double a[9], const double b[9], double out[9])
{
    double r[9];
    r[0] = a[0] * b[0] + a[1] * b[3] + a[2] * b[6];
    r[1] = a[0] * b[1] + a[1] * b[4] + a[2] * b[7];
    r[2] = a[0] * b[2] + a[1] * b[5] + a[2] * b[8];
    r[3] = a[3] * b[0] + a[4] * b[3] + a[5] * b[6];
    r[4] = a[3] * b[1] + a[4] * b[4] + a[5] * b[7];
    r[5] = a[3] * b[2] + a[4] * b[5] + a[5] * b[8];
    r[6] = a[6] * b[0] + a[7] * b[3] + a[8] * b[6];
    r[7] = a[6] * b[1] + a[7] * b[4] + a[8] * b[7];
    r[8] = a[6] * b[2] + a[7] * b[5] + a[8] * b[8];
    memcpy(out, r, sizeof r);
}

/* scalar.angle_gradient: angle and gradient of atan2(b, a) + asin(c t / hypot(a, b)) into g. */
static int angle_gradient(double a, double b, double c, double t, double g[4])
{
    double rho2 = a * a + b * b;
    if (rho2 == 0.0)
        return SCALAR_ZERO_DIV;         /* 1.0 / rho2 */
    double i = 1.0 / rho2;
    if (t == 0.0) {
        g[0] = atan2(b, a);
        g[1] = -b * i;
        g[2] = a * i;
        g[3] = 0.0;
        return SCALAR_OK;
    }
    double rho = sqrt(rho2);
    double w = c * t / rho;
    if (!(fabs(w) <= 1.0) && !isnan(w))
        return SCALAR_DOMAIN;           /* math.sqrt(1 - w * w) of a negative number */
    double root = sqrt(1.0 - w * w);
    if (root == 0.0)
        return SCALAR_ZERO_DIV;         /* 1.0 / 0.0 */
    double k = 1.0 / root;
    double wk = w * k;
    g[0] = atan2(b, a) + asin(w);
    g[1] = -b * i - wk * a * i;
    g[2] = a * i - wk * b * i;
    g[3] = t * k / rho;
    return SCALAR_OK;
}

#endif
