"""cffi builder (API mode, out of line) of host.native._ekf: the tracker's EKF algebra in C (ekf.c), a
Sweep frame's pulses to angles and times for the host pipeline's steady path (sweep.c) and the pose
solve's normal equations and Gauss–Newton (solver.c).

setup.py lists it as "host/native/build.py:ffibuilder", so `pip install` compiles it (a source checkout:
``python setup.py build_ext --inplace``). -O2 -ffp-contract=off and no -ffast-math: the C must round
every operation as written (no fused multiply-add), so a given input gives the same bits on every
build and run. Paths are relative to the project root, where setuptools builds.
"""
from pathlib import Path

from cffi import FFI

_HERE = Path(__file__).resolve().parent
_ROOT = _HERE.parents[1]

ffibuilder = FFI()
ffibuilder.cdef("""
#define EKF_STATE_SIZE ...
#define EKF_MODEL_SIZE ...
#define EKF_TUNING_SIZE ...
#define EKF_OUT_SIZE ...
#define EKF_MAX_SENSORS ...
#define EKF_POSE_OUT_SIZE ...
#define EKF_SWEEP_OUT_SIZE ...
int ekf_tracker_sweep(double *const *hyps, int nh, const double *points, const double *model, int axis,
                      const double *z, const double *tl, int n, int n_seen, double t_ref, double *tuning,
                      double *out);
int ekf_tracker_update(double *const *hyps, int nh, const double *points, const double *model, int axis,
                       const double *z, const double *times, int n, double t0, double *tuning, double *out,
                       double *pose);
#define EKF_CROSSING_OUT_SIZE ...
int ekf_tracker_crossing(double *const *hyps, int nh, const double *points, const double *model, int axis,
                         double angle, int sensor, double t, double q_predict, double new_sweep_pbb,
                         double *tuning, double *out, double *pose);
int ekf_pose_out(const double *s, double *out);
int ekf_close(const double *a, const double *b, double limit);
#define EKF_MAX_HYPS ...
int ekf_prune(double *const *hyps, int nh, double prune_score, int merge, double limit, int cap, int *keep);
int ekf_predict(double *s, double t, double q_acc, double q_ang);
int ekf_sweep_times(const double *z, const double *times, int n, double t0, double *tl, double *t_ref);
int ekf_update_sweep(double *s, const double *points, const double *model, int axis, const double *z,
                     const double *tl, int n, double t_state, const double *tuning, double *out);
int ekf_update_crossing(double *s, const double *points, const double *model, int axis, double angle,
                        int sensor, double dt, const double *tuning, double *out);
int ekf_tracker_update_keep(double *const *hyps, int nh, const double *points, const double *model, int axis,
                            const double *z, const double *times, int n, double t0, double *tuning, double *out,
                            double *pose, double *z_keep);
#define SWEEP_MAX_PULSES ...
#define SWEEP_TOO_MANY ...
int sweep_centre_angles(const char *payload, int n, uint64_t sync, double scale, double tick_hz, double *z,
                        double *times, int *counts, uint64_t *seen_mask);
#define SOLVER_OK ...
#define SOLVER_DEFER ...
#define SOLVER_POSE_SIZE ...
#define SOLVER_OBS_STRIDE ...
#define SOLVER_MODEL_SIZE ...
#define SOLVER_NE_SIZE ...
#define SOLVER_GN_SIZE ...
int solver_normal_equations(const double *pose, const double *obs, int n, const double *model, double *out);
int solver_gauss_newton(const double *pose, const double *obs, int n, const double *model, double sigma,
                        int max_iterations, const double *start, double *out);
""")
ffibuilder.set_source(
    "host.native._ekf", '#include "ekf.h"\n#include "sweep.h"\n#include "solver.h"',
    sources=[str((_HERE / name).relative_to(_ROOT)) for name in ("ekf.c", "sweep.c", "solver.c")],
    include_dirs=[str(_HERE.relative_to(_ROOT))],
    extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math", "-std=c99"],
    libraries=["m"],
)
