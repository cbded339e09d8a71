/* host/native/solver.c's interface: the pose solve's normal equations and Gauss-Newton refinement
 * (host/solvers/scalar.py's normal_equations and gauss_newton, bit for bit). Flat arrays of doubles,
 * SI units (m, rad); host/solvers/scalar.py mirrors the layouts. */

#define SOLVER_OK 0
#define SOLVER_DEFER 1          /* the Python would raise or go to numpy here: it runs instead */

/* pose: R (9, row-major, object to base) then p (3, m) */
#define SOLVER_POSE_SIZE 12

/* one observed sensor: its point (3, m, object frame), azimuth, elevation (rad), which are seen */
#define SOLVER_OBS_STRIDE 6
#define SOLVER_OBS_SEEN 5       /* bit 0: azimuth seen, bit 1: elevation seen */

/* the plane model (scalar.PlaneModel) */
#define SOLVER_M_IDEAL 0        /* 1: every calibration term is zero */
#define SOLVER_M_O0 1           /* azimuth rotor's axis point (3), m */
#define SOLVER_M_O1 4           /* elevation rotor's axis point (3), m */
#define SOLVER_M_T0 7           /* signed tangents of the fan tilts */
#define SOLVER_M_T1 8
#define SOLVER_M_PH0 9          /* phases, rad */
#define SOLVER_M_PH1 10
#define SOLVER_M_HAS_G0 11      /* 1: azimuth gib terms (gib_sin, gib_cos) apply */
#define SOLVER_M_G0 12
#define SOLVER_M_HAS_G1 14      /* 1: elevation gib terms apply */
#define SOLVER_M_G1 15
#define SOLVER_MODEL_SIZE 17

/* normal equations: packed lower triangle of J^T J (21), J^T r (6), r^T r, the number of residuals */
#define SOLVER_NE_H 0
#define SOLVER_NE_G 21
#define SOLVER_NE_C 27
#define SOLVER_NE_K 28
#define SOLVER_NE_SIZE 29

/* Gauss-Newton out: R (9), p (3), rms (rad), J^T J at the last linearisation (21), whether the pose moved */
#define SOLVER_GN_R 0
#define SOLVER_GN_P 9
#define SOLVER_GN_RMS 12
#define SOLVER_GN_H 13
#define SOLVER_GN_MOVED 34
#define SOLVER_GN_SIZE 35

int solver_normal_equations(const double *pose, const double *obs, int n, const double *model, double *out);
int solver_gauss_newton(const double *pose, const double *obs, int n, const double *model, double sigma,
                        int max_iterations, const double *start, double *out);
