/* The EKF algebra of one track hypothesis in C: the same arithmetic as host/ekf.py and the
 * per-hypothesis updates of host/filter.py (PoseTracker._update_one, _update_crossing_one), which
 * stay the reference.
 *
 * Contract: every function works on one hypothesis' state block (layout below, doubles, SI units:
 * m, m/s, rad, rad/s, s) and updates it in place. The scalar maths (rotations, the plane model's
 * angle and gradient, the gib terms, the wrap) is written in the same operation order as
 * host/solvers/scalar.py and uses the same libm, so the predicted angles and H rows are those of
 * the Python; the matrix products and the S solve cannot follow numpy's BLAS summation order, so
 * their results agree to rounding (the tests hold the two paths to 1e-9 m / 1e-9 rad on every
 * pose). Built with -O2 -ffp-contract=off and no -ffast-math: deterministic, no fused multiply-add.
 *
 * Errors are returned, never raised: EKF_DOMAIN where Python's math would raise ValueError (asin
 * of more than 1, sin of infinity), EKF_ZERO_DIV where it would raise ZeroDivisionError, EKF_SINGULAR
 * where numpy.linalg.solve would raise LinAlgError; the state is then left as the Python leaves it
 * (the error comes before any write, except predict's, which the Python also has done by then).
 */
#include <math.h>
#include <string.h>

#include "ekf.h"
#include "scalar_math.h"   /* its codes are EKF_DOMAIN and EKF_ZERO_DIV's */

#define P_AT(s, i, j) ((s)[EKF_P + 12 * (i) + (j)])

/* Hypothesis.measure for the sensors listed in seen: rows (13 each: H then nu) into rows. */
static int measure(const double *s, const double *points, const double *model, int axis,
                   const double *z, const double *dts, const int *seen, int k_seen, double *rows)
{
    const double *R = s + EKF_R;
    double px = s[EKF_POS], py = s[EKF_POS + 1], pz = s[EKF_POS + 2];
    double vx = s[EKF_VEL], vy = s[EKF_VEL + 1], vz = s[EKF_VEL + 2];
    double wx = s[EKF_OMEGA], wy = s[EKF_OMEGA + 1], wz = s[EKF_OMEGA + 2];
    double ox = model[EKF_M_O], oy = model[EKF_M_O + 1], oz = model[EKF_M_O + 2];
    double t = model[EKF_M_TAN], phase = model[EKF_M_PHASE];
    int has_gib = model[EKF_M_HAS_GIB] != 0.0, has_station = model[EKF_M_HAS_STATION] != 0.0;
    double gs = model[EKF_M_GIB], gc = model[EKF_M_GIB + 1];
    const double *K = model + EKF_M_ROT, *T = model + EKF_M_POS;
    for (int r = 0; r < k_seen; r++) {
        int i = seen[r];
        double sx = points[3 * i], sy = points[3 * i + 1], sz = points[3 * i + 2];
        double dt = dts[i];
        double m[9], g[4];
        int err = rotation_from_vector(wx * dt, wy * dt, wz * dt, m);
        if (err)
            return err;
        double ax = R[0] * sx + R[1] * sy + R[2] * sz;
        double ay = R[3] * sx + R[4] * sy + R[5] * sz;
        double az = R[6] * sx + R[7] * sy + R[8] * sz;
        double ux = m[0] * ax + m[1] * ay + m[2] * az;
        double uy = m[3] * ax + m[4] * ay + m[5] * az;
        double uz = m[6] * ax + m[7] * ay + m[8] * az;
        double X = ux + px + vx * dt, Y = uy + py + vy * dt, Z = uz + pz + vz * dt;
        if (has_station) {
            double dx = X - T[0], dy = Y - T[1], dz = Z - T[2];
            X = K[0] * dx + K[3] * dy + K[6] * dz;
            Y = K[1] * dx + K[4] * dy + K[7] * dz;
            Z = K[2] * dx + K[5] * dy + K[8] * dz;
        }
        double angle, gx, gy, gz;
        if (axis == 0) {
            err = angle_gradient(X - ox, Y - oy, Z - oz, t, g);
            angle = g[0], gx = g[1], gy = g[2], gz = g[3];
        } else {
            err = angle_gradient(Z - oz, Y - oy, X - ox, t, g);
            angle = g[0], gz = g[1], gy = g[2], gx = g[3];
        }
        if (err)
            return err;
        if (has_gib) {
            if (isinf(angle))
                return EKF_DOMAIN;
            double sn = sin(angle), cs = cos(angle);
            double f = 1.0 + gs * cs - gc * sn;
            angle = angle + gs * sn + gc * cs;
            gx = gx * f, gy = gy * f, gz = gz * f;
        }
        if (has_station) {
            double hx = K[0] * gx + K[1] * gy + K[2] * gz;
            double hy = K[3] * gx + K[4] * gy + K[5] * gz;
            double hz = K[6] * gx + K[7] * gy + K[8] * gz;
            gx = hx, gy = hy, gz = hz;
        }
        double cx = uy * gz - uz * gy, cy = uz * gx - ux * gz, cz = ux * gy - uy * gx;
        double *row = rows + 13 * r;
        row[0] = gx, row[1] = gy, row[2] = gz;
        row[3] = gx * dt, row[4] = gy * dt, row[5] = gz * dt;
        row[6] = cx, row[7] = cy, row[8] = cz;
        row[9] = cx * dt, row[10] = cy * dt, row[11] = cz * dt;
        row[12] = wrap(z[i] - angle - phase);
    }
    return EKF_OK;
}

/* ekf._q_values added at ekf._Q_INDEX: the constant-velocity model's process noise over dt. */
static void add_process_noise(double *s, double dt, double q_acc, double q_ang)
{
    double c3 = pow(dt, 3.0) / 3.0, c2 = pow(dt, 2.0) / 2.0, c1 = dt;
    double v[2][3] = {{q_acc * c3, q_acc * c2, q_acc * c1}, {q_ang * c3, q_ang * c2, q_ang * c1}};
    for (int blk = 0; blk < 2; blk++) {
        int k = 6 * blk;
        for (int c = 0; c < 3; c++) {
            P_AT(s, k + c, k + c) += v[blk][0];
            P_AT(s, k + c, k + 3 + c) += v[blk][1];
            P_AT(s, k + 3 + c, k + c) += v[blk][1];
            P_AT(s, k + 3 + c, k + 3 + c) += v[blk][2];
        }
    }
}

static int is_value_row(int i)
{
    return i < 3 || (i >= 6 && i < 9);
}

int ekf_predict(double *s, double t, double q_acc, double q_ang)
{
    double dt = t - s[EKF_T];
    if (dt <= 0.0)
        return EKF_OK;
    double m[9];
    double wx = s[EKF_OMEGA], wy = s[EKF_OMEGA + 1], wz = s[EKF_OMEGA + 2];
    int err = rotation_from_vector(wx * dt, wy * dt, wz * dt, m);
    if (err)
        return err;
    for (int c = 0; c < 3; c++)
        s[EKF_POS + c] = s[EKF_POS + c] + s[EKF_VEL + c] * dt;
    matmul3(m, s + EKF_R, s + EKF_R);
    /* F = I + dt E (E: rate to value): F P Fᵀ by rows, then by columns. */
    double *P = s + EKF_P;
    for (int i = 0; i < 12; i++)
        if (is_value_row(i))
            for (int j = 0; j < 12; j++)
                P[12 * i + j] = P[12 * i + j] + dt * P[12 * (i + 3) + j];
    for (int i = 0; i < 12; i++)
        for (int j = 0; j < 12; j++)
            if (is_value_row(j))
                P[12 * i + j] = P[12 * i + j] + dt * P[12 * i + j + 3];
    double *pxb = s + EKF_PXB;
    for (int i = 0; i < 12; i++)
        if (is_value_row(i))
            pxb[i] = pxb[i] + dt * pxb[i + 3];
    add_process_noise(s, dt, q_acc, q_ang);
    s[EKF_T] = t;
    return EKF_OK;
}

/* Hypothesis.inject: the error-state correction dx (12) into the nominal state. */
static int inject(double *s, const double *dx)
{
    double m[9];
    int err = rotation_from_vector(dx[6], dx[7], dx[8], m);
    if (err)
        return err;
    for (int c = 0; c < 3; c++) {
        s[EKF_POS + c] = s[EKF_POS + c] + dx[c];
        s[EKF_VEL + c] = s[EKF_VEL + c] + dx[3 + c];
        s[EKF_OMEGA + c] = s[EKF_OMEGA + c] + dx[9 + c];
    }
    matmul3(m, s + EKF_R, s + EKF_R);
    return EKF_OK;
}

/* Gauss elimination with partial pivoting (LAPACK dgesv's choice of pivot) of S (n x n, row-major,
 * overwritten) against B (n x m, overwritten with S⁻¹ B); the log of |det S| into *logdet. */
static int solve(double *S, int n, double *B, int m, double *logdet)
{
    double ld = 0.0;
    for (int c = 0; c < n; c++) {
        int piv = c;
        double big = fabs(S[n * c + c]);
        for (int r = c + 1; r < n; r++)
            if (fabs(S[n * r + c]) > big)
                big = fabs(S[n * r + c]), piv = r;
        if (big == 0.0 || isnan(big))
            return EKF_SINGULAR;
        if (piv != c) {
            for (int j = 0; j < n; j++) {
                double x = S[n * c + j];
                S[n * c + j] = S[n * piv + j], S[n * piv + j] = x;
            }
            for (int j = 0; j < m; j++) {
                double x = B[m * c + j];
                B[m * c + j] = B[m * piv + j], B[m * piv + j] = x;
            }
        }
        double d = S[n * c + c];
        ld += log(fabs(d));
        for (int r = c + 1; r < n; r++) {
            double f = S[n * r + c] / d;
            if (f == 0.0)
                continue;
            for (int j = c + 1; j < n; j++)
                S[n * r + j] -= f * S[n * c + j];
            for (int j = 0; j < m; j++)
                B[m * r + j] -= f * B[m * c + j];
        }
    }
    for (int c = n - 1; c >= 0; c--) {
        double d = S[n * c + c];
        for (int j = 0; j < m; j++) {
            double x = B[m * c + j];
            for (int k = c + 1; k < n; k++)
                x -= S[n * c + k] * B[m * k + j];
            B[m * c + j] = x / d;
        }
    }
    *logdet = ld;
    return EKF_OK;
}

int ekf_sweep_times(const double *z, const double *times, int n, double t0, double *tl, double *t_ref)
{
    int seen = 0;
    double best = -INFINITY;
    for (int i = 0; i < n; i++) {
        double t = times == NULL ? t0 : (isfinite(times[i]) ? times[i] : t0);
        tl[i] = t;
        if (isfinite(z[i])) {
            if (t > best || seen == 0)
                best = t;
            seen++;
        }
    }
    *t_ref = seen ? best : t0;
    return seen;
}

int ekf_update_sweep(double *s, const double *points, const double *model, int axis, const double *z,
                     const double *tl, int n, double t_state, const double *tuning, double *out)
{
    double noise_var = tuning[EKF_TU_NOISE_VAR], gate2 = tuning[EKF_TU_GATE2];
    double q_scale = tuning[EKF_TU_Q_SCALE];
    int adaptive = tuning[EKF_TU_ADAPTIVE] != 0.0, is_best = tuning[EKF_TU_IS_BEST] != 0.0;
    int scored = tuning[EKF_TU_SCORED] != 0.0;
    out[EKF_OUT_Q_SCALE] = q_scale;
    out[EKF_OUT_NOISE_VAR] = noise_var;
    if (n > EKF_MAX_SENSORS || n < 0)
        return EKF_TOO_MANY;
    int seen[EKF_MAX_SENSORS], ok[EKF_MAX_SENSORS];
    double dts[EKF_MAX_SENSORS], rows[13 * EKF_MAX_SENSORS], HP[12 * EKF_MAX_SENSORS];
    double d2[EKF_MAX_SENSORS];
    dts[0] = 0.0, seen[0] = 0;     /* n = 0: nothing is read, and the compiler is told so */
    int k_seen = 0;
    for (int i = 0; i < n; i++) {
        dts[i] = tl[i] - t_state;
        if (isfinite(z[i]))
            seen[k_seen++] = i;
    }
    int err = measure(s, points, model, axis, z, dts, seen, k_seen, rows);
    if (err)
        return err;
    int n_ok = 0;
    for (int attempt = 0; attempt < 2; attempt++) {
        /* HP = H P; S_ii = (HP)_i · H_i; the gate on ν² / (S_ii + σ²) */
        n_ok = 0;
        for (int r = 0; r < k_seen; r++) {
            const double *h = rows + 13 * r;
            double sii = 0.0;
            for (int j = 0; j < 12; j++) {
                double x = 0.0;
                for (int k = 0; k < 12; k++)
                    x += h[k] * P_AT(s, k, j);
                HP[12 * r + j] = x;
                sii += x * h[j];
            }
            double nu = h[12];
            d2[r] = nu * nu / (sii + noise_var);
            ok[r] = d2[r] <= gate2;
            n_ok += ok[r];
        }
        if (attempt || !((k_seen - n_ok) * 2 > k_seen && is_best))
            break;
        /* Most sensors off at once (filter.py's escape): open the process noise, or raise the noise. */
        if (q_scale < 1.0) {
            q_scale = 1.0;
            add_process_noise(s, tuning[EKF_TU_LAST_DT], tuning[EKF_TU_Q_ACC], tuning[EKF_TU_Q_ANG]);
        } else if (adaptive) {
            noise_var = fmin(noise_var * 9.0, tuning[EKF_TU_MAX_NOISE_VAR]);
        }
    }
    out[EKF_OUT_Q_SCALE] = q_scale;
    out[EKF_OUT_NOISE_VAR] = noise_var;
    int gated = n_ok < k_seen;
    out[EKF_OUT_GATED] = gated;
    out[EKF_OUT_ACCEPTED] = 0.0;
    out[EKF_OUT_RMS] = NAN;
    out[EKF_OUT_NIS] = NAN;
    if (scored)
        s[EKF_SCORE] += gate2 * (k_seen - n_ok);
    if (!n_ok)
        return EKF_OK;
    /* The used rows, compacted: H (m x 12), ν (m), HP (m x 12). */
    int m = 0;
    double nis = 0.0;
    for (int r = 0; r < k_seen; r++) {
        if (!ok[r])
            continue;
        nis += d2[r];
        if (m != r) {
            memmove(rows + 13 * m, rows + 13 * r, 13 * sizeof(double));
            memmove(HP + 12 * m, HP + 12 * r, 12 * sizeof(double));
        }
        m++;
    }
    double S[EKF_MAX_SENSORS * EKF_MAX_SENSORS], X[EKF_MAX_SENSORS * 13];
    for (int a = 0; a < m; a++) {
        for (int b = 0; b < m; b++) {
            double x = 0.0;
            for (int k = 0; k < 12; k++)
                x += HP[12 * a + k] * rows[13 * b + k];
            S[m * a + b] = x;
        }
        S[m * a + a] += noise_var;
        for (int k = 0; k < 12; k++)
            X[13 * a + k] = HP[12 * a + k];
        X[13 * a + 12] = rows[13 * a + 12];
    }
    double logdet, det = 0.0;
    if (m == 3) {
        /* ekf.log_det's closed form for 3 x 3 (math.log raises on a non-positive determinant) */
        double a = S[0], b = S[1], c = S[2], d = S[4], e = S[5], f = S[8];
        det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d);
    }
    err = solve(S, m, X, 13, &logdet);
    if (err)
        return err;
    if (m == 3) {
        if (scored && !(det > 0.0))
            return EKF_DOMAIN;
        logdet = log(det);
    }
    /* K = X[:, :12]ᵀ (12 x m); dx = K ν */
    double dx[12];
    for (int k = 0; k < 12; k++) {
        double x = 0.0;
        for (int a = 0; a < m; a++)
            x += X[13 * a + k] * rows[13 * a + 12];
        dx[k] = x;
    }
    if (scored) {
        double q = 0.0;
        for (int a = 0; a < m; a++)
            q += rows[13 * a + 12] * X[13 * a + 12];
        s[EKF_SCORE] += q + logdet - m * log(noise_var);
    }
    err = inject(s, dx);
    if (err)
        return err;
    /* Joseph form, (I − K H) P (I − K H)ᵀ + σ² K Kᵀ, as T = P − K (H P), then T − (T Hᵀ) Kᵀ + σ² K Kᵀ
     * (the same product in fewer operations: H P is known, K H has rank m). */
    double T[144], U[12 * EKF_MAX_SENSORS], *P = s + EKF_P;
    for (int i = 0; i < 12; i++)
        for (int j = 0; j < 12; j++) {
            double x = 0.0;
            for (int a = 0; a < m; a++)
                x += X[13 * a + i] * HP[12 * a + j];
            T[12 * i + j] = P[12 * i + j] - x;
        }
    for (int i = 0; i < 12; i++)
        for (int a = 0; a < m; a++) {
            double x = 0.0;
            for (int k = 0; k < 12; k++)
                x += T[12 * i + k] * rows[13 * a + k];
            U[m * i + a] = x;
        }
    for (int i = 0; i < 12; i++)
        for (int j = 0; j < 12; j++) {
            double x = 0.0, kk = 0.0;
            for (int a = 0; a < m; a++) {
                x += U[m * i + a] * X[13 * a + j];
                kk += noise_var * X[13 * a + i] * X[13 * a + j];
            }
            P[12 * i + j] = T[12 * i + j] - x + kk;
        }
    for (int i = 0; i < 12; i++)
        for (int j = i; j < 12; j++) {
            double x = (P[12 * i + j] + P[12 * j + i]) * 0.5;
            P[12 * i + j] = P[12 * j + i] = x;
        }
    double ss = 0.0;
    for (int a = 0; a < m; a++) {
        double post = rows[13 * a + 12];
        double hdx = 0.0;
        for (int k = 0; k < 12; k++)
            hdx += rows[13 * a + k] * dx[k];
        post -= hdx;
        ss += post * post;
    }
    out[EKF_OUT_ACCEPTED] = 1.0;
    out[EKF_OUT_RMS] = sqrt(ss / m);
    out[EKF_OUT_NIS] = nis / n_ok;
    return EKF_OK;
}

int ekf_update_crossing(double *s, const double *points, const double *model, int axis, double angle,
                        int sensor, double dt, const double *tuning, double *out)
{
    double noise_var = tuning[EKF_TU_NOISE_VAR], gate2 = tuning[EKF_TU_GATE2];
    double q_scale = tuning[EKF_TU_Q_SCALE], common = tuning[EKF_TU_COMMON];
    int adaptive = tuning[EKF_TU_ADAPTIVE] != 0.0, is_best = tuning[EKF_TU_IS_BEST] != 0.0;
    int scored = tuning[EKF_TU_SCORED] != 0.0, escape = tuning[EKF_TU_ESCAPE] != 0.0;
    double row[13];
    double z[EKF_MAX_SENSORS], dts[EKF_MAX_SENSORS];
    out[EKF_OUT_Q_SCALE] = q_scale;
    out[EKF_OUT_NOISE_VAR] = noise_var;
    if (sensor >= EKF_MAX_SENSORS)
        return EKF_TOO_MANY;
    z[sensor] = angle;
    dts[sensor] = dt;
    int err = measure(s, points, model, axis, z, dts, &sensor, 1, row);
    if (err)
        return err;
    double var_w = (1.0 - common) * noise_var;
    double *P = s + EKF_P, *pxb = s + EKF_PXB;
    double innovation = 0.0, PH[13], HPb = 0.0, S = 0.0, d2 = 0.0;
    for (int attempt = 0; attempt < 2; attempt++) {
        innovation = row[12] - s[EKF_B];
        for (int i = 0; i < 12; i++) {
            double x = 0.0;
            for (int k = 0; k < 12; k++)
                x += P[12 * i + k] * row[k];
            PH[i] = x + pxb[i];
        }
        double hp = 0.0, hph = 0.0;
        for (int k = 0; k < 12; k++)
            hp += row[k] * pxb[k];
        HPb = hp + s[EKF_PBB];
        for (int k = 0; k < 12; k++)
            hph += row[k] * PH[k];
        S = hph + HPb + var_w;
        d2 = innovation * innovation / S;
        if (d2 <= gate2 || attempt || !(escape && is_best))
            break;
        if (q_scale < 1.0) {
            q_scale = 1.0;
            add_process_noise(s, tuning[EKF_TU_LAST_DT], tuning[EKF_TU_Q_ACC], tuning[EKF_TU_Q_ANG]);
        } else if (adaptive) {
            noise_var = fmin(noise_var * 9.0, tuning[EKF_TU_MAX_NOISE_VAR]);
            var_w = (1.0 - common) * noise_var;
        } else {
            break;
        }
    }
    out[EKF_OUT_Q_SCALE] = q_scale;
    out[EKF_OUT_NOISE_VAR] = noise_var;
    out[EKF_OUT_D2] = d2;
    out[EKF_OUT_ACCEPTED] = 0.0;
    out[EKF_OUT_GATED] = 1.0;
    out[EKF_OUT_RMS] = NAN;
    if (d2 > gate2) {
        if (scored)
            s[EKF_SCORE] += gate2;
        return EKF_OK;
    }
    if (scored) {
        if (!(S > 0.0) || !(var_w > 0.0))
            return EKF_DOMAIN;
        s[EKF_SCORE] += d2 + log(S) - log(var_w);
    }
    double K[13], dx[13];
    PH[12] = HPb;
    for (int i = 0; i < 13; i++) {
        K[i] = PH[i] / S;
        dx[i] = K[i] * innovation;
    }
    err = inject(s, dx);
    if (err)
        return err;
    s[EKF_B] += dx[12];
    /* Joseph form over (x, b), (I − K hₐᵀ) Pₐ (I − K hₐᵀ)ᵀ + σw² K Kᵀ with hₐ = [H, 1], as
     * T = Pₐ − K (Pₐ hₐ)ᵀ, then T − (T hₐ) Kᵀ + σw² K Kᵀ (rank one: the same product, fewer operations). */
    double Pa[169], T[169], ha[13], g[13], u[13];
    for (int i = 0; i < 12; i++) {
        for (int j = 0; j < 12; j++)
            Pa[13 * i + j] = P[12 * i + j];
        Pa[13 * i + 12] = Pa[13 * 12 + i] = pxb[i];
        ha[i] = row[i];
    }
    Pa[168] = s[EKF_PBB];
    ha[12] = 1.0;
    for (int j = 0; j < 13; j++) {
        double x = 0.0;
        for (int k = 0; k < 13; k++)
            x += ha[k] * Pa[13 * k + j];
        g[j] = x;
    }
    for (int i = 0; i < 13; i++)
        for (int j = 0; j < 13; j++)
            T[13 * i + j] = Pa[13 * i + j] - K[i] * g[j];
    for (int i = 0; i < 13; i++) {
        double x = 0.0;
        for (int k = 0; k < 13; k++)
            x += T[13 * i + k] * ha[k];
        u[i] = x;
    }
    for (int i = 0; i < 13; i++)
        for (int j = 0; j < 13; j++)
            Pa[13 * i + j] = T[13 * i + j] - u[i] * K[j] + var_w * (K[i] * K[j]);
    for (int i = 0; i < 13; i++)
        for (int j = i; j < 13; j++) {
            double x = (Pa[13 * i + j] + Pa[13 * j + i]) * 0.5;
            Pa[13 * i + j] = Pa[13 * j + i] = x;
        }
    for (int i = 0; i < 12; i++) {
        for (int j = 0; j < 12; j++)
            P[12 * i + j] = Pa[13 * i + j];
        pxb[i] = Pa[13 * i + 12];
    }
    s[EKF_PBB] = Pa[168];
    double hdx = 0.0;
    for (int k = 0; k < 12; k++)
        hdx += row[k] * dx[k];
    out[EKF_OUT_ACCEPTED] = 1.0;
    out[EKF_OUT_GATED] = 0.0;
    out[EKF_OUT_RMS] = fabs(innovation - hdx - dx[12]);
    return EKF_OK;
}

/* geometry.quaternion_of: the unit quaternion (w, x, y, z), w >= 0, of a row-major rotation. */
static int quaternion_of(const double *R, double q[4])
{
    double r00 = R[0], r01 = R[1], r02 = R[2], r10 = R[3], r11 = R[4], r12 = R[5];
    double r20 = R[6], r21 = R[7], r22 = R[8];
    double trace = r00 + r11 + r22;
    int k = 0;
    double big = trace;
    if (r00 > big)
        k = 1, big = r00;
    if (r11 > big)
        k = 2, big = r11;
    if (r22 > big)
        k = 3, big = r22;
    double x, s;
    if (k == 0) {
        x = 1.0 + trace;
        s = 2.0 * sqrt(0.0 > x ? 0.0 : x);     /* Python's max(x, 0.0), NaN kept */
        if (s == 0.0)
            return EKF_ZERO_DIV;
        q[0] = 0.25 * s, q[1] = (r21 - r12) / s, q[2] = (r02 - r20) / s, q[3] = (r10 - r01) / s;
    } else if (k == 1) {
        x = 1.0 + r00 - r11 - r22;
        s = 2.0 * sqrt(0.0 > x ? 0.0 : x);
        if (s == 0.0)
            return EKF_ZERO_DIV;
        q[0] = (r21 - r12) / s, q[1] = 0.25 * s, q[2] = (r01 + r10) / s, q[3] = (r02 + r20) / s;
    } else if (k == 2) {
        x = 1.0 + r11 - r00 - r22;
        s = 2.0 * sqrt(0.0 > x ? 0.0 : x);
        if (s == 0.0)
            return EKF_ZERO_DIV;
        q[0] = (r02 - r20) / s, q[1] = (r01 + r10) / s, q[2] = 0.25 * s, q[3] = (r12 + r21) / s;
    } else {
        x = 1.0 + r22 - r00 - r11;
        s = 2.0 * sqrt(0.0 > x ? 0.0 : x);
        if (s == 0.0)
            return EKF_ZERO_DIV;
        q[0] = (r10 - r01) / s, q[1] = (r02 + r20) / s, q[2] = (r12 + r21) / s, q[3] = 0.25 * s;
    }
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (q[0] < 0)
        n = -n;
    if (n == 0.0)
        return EKF_ZERO_DIV;
    for (int i = 0; i < 4; i++)
        q[i] = q[i] / n;
    return EKF_OK;
}

int ekf_pose_out(const double *s, double *out)
{
    int err = quaternion_of(s + EKF_R, out + EKF_PO_Q);
    if (err)
        return err;
    memcpy(out + EKF_PO_POS, s + EKF_POS, 3 * sizeof(double));
    memcpy(out + EKF_PO_R, s + EKF_R, 9 * sizeof(double));
    memcpy(out + EKF_PO_VEL, s + EKF_VEL, 3 * sizeof(double));
    memcpy(out + EKF_PO_OMEGA, s + EKF_OMEGA, 3 * sizeof(double));
    static const int pose_rows[6] = {0, 1, 2, 6, 7, 8};
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            out[EKF_PO_COV + 6 * i + j] = P_AT(s, pose_rows[i], pose_rows[j]);
    memcpy(out + EKF_PO_LAST_POS, s + EKF_POS, 3 * sizeof(double));
    memcpy(out + EKF_PO_LAST_R, s + EKF_R, 9 * sizeof(double));
    return EKF_OK;
}

int ekf_tracker_sweep(double *const *hyps, int nh, const double *points, const double *model, int axis,
                      const double *z, const double *tl, int n, int n_seen, double t_ref, double *tuning,
                      double *out)
{
    double q_scale = tuning[EKF_TU_Q_SCALE];
    double last_dt = t_ref - hyps[0][EKF_T];
    last_dt = 0.0 > last_dt ? 0.0 : last_dt;     /* Python's max(x, 0.0) */
    tuning[EKF_TU_LAST_DT] = last_dt;
    out[EKF_SW_LAST_DT] = last_dt;
    out[EKF_SW_Q_SCALE] = q_scale;
    out[EKF_SW_NOISE_VAR] = tuning[EKF_TU_NOISE_VAR];
    out[EKF_SW_BEST] = 0.0;
    out[EKF_SW_ACCEPTED] = 0.0;
    out[EKF_SW_GATED] = 0.0;
    out[EKF_SW_RMS] = NAN;
    out[EKF_SW_NIS] = NAN;
    double q_acc = q_scale * tuning[EKF_TU_Q_ACC], q_ang = q_scale * tuning[EKF_TU_Q_ANG];
    for (int k = 0; k < nh; k++) {
        int err = ekf_predict(hyps[k], t_ref, q_acc, q_ang);
        if (err)
            return err;
    }
    double t_state = hyps[0][EKF_T];
    out[EKF_SW_T_STATE] = t_state;
    if (!n_seen)
        return EKF_OK;
    int best = 0;
    for (int k = 1; k < nh; k++)        /* the first lowest score, as min() */
        if (hyps[k][EKF_SCORE] < hyps[best][EKF_SCORE])
            best = k;
    out[EKF_SW_BEST] = best;
    tuning[EKF_TU_SCORED] = nh > 1;
    for (int k = 0; k < nh; k++) {
        double res[EKF_OUT_SIZE];
        tuning[EKF_TU_IS_BEST] = k == best;
        int err = ekf_update_sweep(hyps[k], points, model, axis, z, tl, n, t_state, tuning, res);
        /* the tracker's noise settings as the Python leaves them, also on an error */
        tuning[EKF_TU_Q_SCALE] = out[EKF_SW_Q_SCALE] = res[EKF_OUT_Q_SCALE];
        tuning[EKF_TU_NOISE_VAR] = out[EKF_SW_NOISE_VAR] = res[EKF_OUT_NOISE_VAR];
        if (err)
            return err;
        hyps[k][EKF_AGE] += 1.0;
        if (k == best) {
            out[EKF_SW_ACCEPTED] = res[EKF_OUT_ACCEPTED];
            out[EKF_SW_GATED] = res[EKF_OUT_GATED];
            out[EKF_SW_RMS] = res[EKF_OUT_RMS];
            out[EKF_SW_NIS] = res[EKF_OUT_NIS];
        }
    }
    return EKF_OK;
}

int ekf_tracker_update(double *const *hyps, int nh, const double *points, const double *model, int axis,
                       const double *z, const double *times, int n, double t0, double *tuning, double *out,
                       double *pose)
{
    double tl[EKF_MAX_SENSORS], t_ref;
    if (n > EKF_MAX_SENSORS || n < 0)
        return EKF_TOO_MANY;
    int n_seen = ekf_sweep_times(z, times, n, t0, tl, &t_ref);
    out[EKF_SW_N_SEEN] = n_seen;
    out[EKF_SW_T_REF] = t_ref;
    int err = ekf_tracker_sweep(hyps, nh, points, model, axis, z, tl, n, n_seen, t_ref, tuning, out);
    if (err)
        return err;
    int best = 0;
    for (int k = 1; k < nh; k++)        /* the pose to report: the first lowest score, as min() */
        if (hyps[k][EKF_SCORE] < hyps[best][EKF_SCORE])
            best = k;
    /* a rotation with no quaternion (a diverged state) is the Python's to report */
    out[EKF_SW_POSE_OK] = ekf_pose_out(hyps[best], pose) == EKF_OK;
    out[EKF_SW_POSE_OF] = best;
    return EKF_OK;
}

/* ekf_tracker_update, and on success the sweep's angles copied into z_keep (the tracker keeps each axis'
 * latest angles for a restart, and z is a scratch buffer the next sweep overwrites). */
int ekf_tracker_update_keep(double *const *hyps, int nh, const double *points, const double *model, int axis,
                            const double *z, const double *times, int n, double t0, double *tuning, double *out,
                            double *pose, double *z_keep)
{
    int err = ekf_tracker_update(hyps, nh, points, model, axis, z, times, n, t0, tuning, out, pose);
    if (!err)
        memcpy(z_keep, z, (size_t)n * sizeof(double));
    return err;
}

/* scalar.rotation_vector: axis times angle (|v| <= pi) of a row-major rotation. */
static void rotation_vector(const double *R, double v[3])
{
    const double pi = 3.141592653589793;
    double wx = R[7] - R[5], wy = R[2] - R[6], wz = R[3] - R[1];
    double s = 0.5 * sqrt(wx * wx + wy * wy + wz * wz);
    double c = 0.5 * (R[0] + R[4] + R[8] - 1.0);
    double angle = atan2(s, c);
    if (s < 1e-8 && c > 0) {
        double f = 0.5 * (1.0 + angle * angle / 6.0);
        v[0] = wx * f, v[1] = wy * f, v[2] = wz * f;
        return;
    }
    if (angle > pi - 1e-6) {
        double diag[3] = {R[0], R[4], R[8]};
        int k = 0;                       /* max(range(3), key=diag): the first largest */
        if (diag[1] > diag[k])
            k = 1;
        if (diag[2] > diag[k])
            k = 2;
        double col[3] = {R[k], R[3 + k], R[6 + k]};
        col[k] += 1.0;
        double n = sqrt(2.0 * (1.0 + diag[k]));
        v[0] = col[0] / n * angle, v[1] = col[1] / n * angle, v[2] = col[2] / n * angle;
        return;
    }
    double f = angle / (2.0 * s);
    v[0] = wx * f, v[1] = wy * f, v[2] = wz * f;
}

int ekf_close(const double *a, const double *b, double limit)
{
    double d[12], Rbt[9], M[9], C[144], x[12], ignored;
    for (int i = 0; i < 3; i++) {
        d[i] = a[EKF_POS + i] - b[EKF_POS + i];
        d[3 + i] = a[EKF_VEL + i] - b[EKF_VEL + i];
        d[9 + i] = a[EKF_OMEGA + i] - b[EKF_OMEGA + i];
    }
    const double *Rb = b + EKF_R;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            Rbt[3 * i + j] = Rb[3 * j + i];
    matmul3(a + EKF_R, Rbt, M);
    rotation_vector(M, d + 6);
    double dd = 0.0, trace = 0.0;
    for (int i = 0; i < 12; i++) {
        dd += d[i] * d[i];
        trace += a[EKF_P + 13 * i] + b[EKF_P + 13 * i];
    }
    /* dᵀ C⁻¹ d >= |d|² / λmax(C) >= |d|² / trace(C): most pairs are ruled out without a solve */
    if (dd > limit * trace)
        return 0;
    for (int i = 0; i < 144; i++)
        C[i] = a[EKF_P + i] + b[EKF_P + i];
    memcpy(x, d, sizeof d);
    if (solve(C, 12, x, 1, &ignored))
        return 0;                        /* singular: not one (as the LinAlgError the Python catches) */
    double q = 0.0;
    for (int i = 0; i < 12; i++)
        q += d[i] * x[i];
    return q < limit;
}

/* PoseTracker._prune's choice where no score is NaN: the hypotheses in order of score (stable, as sorted()),
 * less those whose score is prune_score or more above the best's and, with merge, those ekf_close (at
 * limit) to one kept before them; then the first cap of them. Their indices into keep; returns how many,
 * or -1 (a NaN score, or more than EKF_MAX_HYPS hypotheses): then the Python decides. */
int ekf_prune(double *const *hyps, int nh, double prune_score, int merge, double limit, int cap, int *keep)
{
    int order[EKF_MAX_HYPS];
    if (nh < 0 || nh > EKF_MAX_HYPS)
        return -1;
    for (int i = 0; i < nh; i++) {
        double s = hyps[i][EKF_SCORE];
        if (isnan(s))
            return -1;
        int j = i;                      /* insertion after every equal score: stable */
        while (j > 0 && hyps[order[j - 1]][EKF_SCORE] > s) {
            order[j] = order[j - 1];
            j--;
        }
        order[j] = i;
    }
    double best = nh ? hyps[order[0]][EKF_SCORE] : 0.0;
    int m = 0;
    for (int r = 0; r < nh; r++) {
        int i = order[r];
        if (hyps[i][EKF_SCORE] - best >= prune_score)
            continue;
        int merged = 0;
        for (int k = 0; merge && k < m && !merged; k++)
            merged = ekf_close(hyps[i], hyps[keep[k]], limit);
        if (!merged)
            keep[m++] = i;
    }
    return m < cap ? m : cap;
}

int ekf_tracker_crossing(double *const *hyps, int nh, const double *points, const double *model, int axis,
                         double angle, int sensor, double t, double q_predict, double new_sweep_pbb,
                         double *tuning, double *out, double *pose)
{
    double last_dt = t - hyps[0][EKF_T];
    last_dt = 0.0 > last_dt ? 0.0 : last_dt;     /* Python's max(x, 0.0) */
    tuning[EKF_TU_LAST_DT] = last_dt;
    out[EKF_CR_LAST_DT] = last_dt;
    out[EKF_CR_Q_SCALE] = tuning[EKF_TU_Q_SCALE];
    out[EKF_CR_NOISE_VAR] = tuning[EKF_TU_NOISE_VAR];
    out[EKF_CR_POSE_OK] = 0.0;
    double q_acc = q_predict * tuning[EKF_TU_Q_ACC], q_ang = q_predict * tuning[EKF_TU_Q_ANG];
    for (int k = 0; k < nh; k++) {
        int err = ekf_predict(hyps[k], t, q_acc, q_ang);
        if (err)
            return err;
    }
    double t_state = hyps[0][EKF_T];
    out[EKF_CR_T_STATE] = t_state;
    int best = 0;
    for (int k = 1; k < nh; k++)        /* the first lowest score, as min() */
        if (hyps[k][EKF_SCORE] < hyps[best][EKF_SCORE])
            best = k;
    out[EKF_CR_BEST] = best;
    if (new_sweep_pbb >= 0.0)           /* a new sweep: a new draw of the rotor's common angle error */
        for (int k = 0; k < nh; k++) {
            hyps[k][EKF_B] = 0.0;
            hyps[k][EKF_PBB] = new_sweep_pbb;
            memset(hyps[k] + EKF_PXB, 0, 12 * sizeof(double));
        }
    tuning[EKF_TU_SCORED] = nh > 1;
    for (int k = 0; k < nh; k++) {
        double res[EKF_OUT_SIZE];
        tuning[EKF_TU_IS_BEST] = k == best;
        int err = ekf_update_crossing(hyps[k], points, model, axis, angle, sensor, t - t_state, tuning, res);
        tuning[EKF_TU_Q_SCALE] = out[EKF_CR_Q_SCALE] = res[EKF_OUT_Q_SCALE];
        tuning[EKF_TU_NOISE_VAR] = out[EKF_CR_NOISE_VAR] = res[EKF_OUT_NOISE_VAR];
        if (err)
            return err;
        hyps[k][EKF_AGE] += 1.0;
        if (k == best) {
            out[EKF_CR_ACCEPTED] = res[EKF_OUT_ACCEPTED];
            out[EKF_CR_GATED] = res[EKF_OUT_GATED];
            out[EKF_CR_RMS] = res[EKF_OUT_RMS];
            out[EKF_CR_D2] = res[EKF_OUT_D2];
        }
    }
    int report = 0;
    for (int k = 1; k < nh; k++)
        if (hyps[k][EKF_SCORE] < hyps[report][EKF_SCORE])
            report = k;
    out[EKF_CR_POSE_OK] = ekf_pose_out(hyps[report], pose) == EKF_OK;
    out[EKF_CR_POSE_OF] = report;
    return EKF_OK;
}
