/* host/native/ekf.c's interface: one hypothesis' state block, the measurement model of one
 * (station, axis), the tracker's tuning and the per-update outputs, each a flat array of doubles
 * whose layout host/native/ekf.py mirrors. */

/* state block: nominal state, time, score, the sweep's common angle error b and its covariances */
#define EKF_POS 0          /* p (3), m, room frame */
#define EKF_VEL 3          /* v (3), m/s */
#define EKF_R 6            /* R (9), object to room, row-major */
#define EKF_OMEGA 15       /* w (3), rad/s, room frame */
#define EKF_T 18           /* time of the state, s */
#define EKF_SCORE 19       /* cumulative -2 ln likelihood */
#define EKF_B 20           /* per crossing: the sweep's common angle error, rad */
#define EKF_PBB 21         /* ... its variance */
#define EKF_PXB 22         /* ... its covariance with the state (12) */
#define EKF_P 34           /* 12 x 12 error covariance, row-major */
#define EKF_AGE 178        /* updates the hypothesis has had */
#define EKF_STATE_SIZE 179

/* measurement model of one rotor of one station */
#define EKF_M_O 0              /* the rotor axis point (3), m, station frame */
#define EKF_M_TAN 3            /* the signed tangent of the fan tilt */
#define EKF_M_PHASE 4          /* rad */
#define EKF_M_HAS_GIB 5        /* 1: the gib terms apply */
#define EKF_M_GIB 6            /* (gib_sin, gib_cos), rad */
#define EKF_M_HAS_STATION 8    /* 1: the station is not at the identity */
#define EKF_M_ROT 9            /* the station's rotation (9), station to room, row-major */
#define EKF_M_POS 18           /* the station's position (3), m */
#define EKF_MODEL_SIZE 21

/* tuning: the tracker's state an update reads */
#define EKF_TU_NOISE_VAR 0
#define EKF_TU_GATE2 1
#define EKF_TU_Q_SCALE 2
#define EKF_TU_ADAPTIVE 3
#define EKF_TU_IS_BEST 4
#define EKF_TU_SCORED 5
#define EKF_TU_LAST_DT 6
#define EKF_TU_Q_ACC 7
#define EKF_TU_Q_ANG 8
#define EKF_TU_MAX_NOISE_VAR 9
#define EKF_TU_COMMON 10
#define EKF_TU_ESCAPE 11
#define EKF_TUNING_SIZE 12

/* outputs of an update */
#define EKF_OUT_ACCEPTED 0
#define EKF_OUT_GATED 1
#define EKF_OUT_RMS 2
#define EKF_OUT_NIS 3          /* sweep: mean normalised innovation of the used angles */
#define EKF_OUT_Q_SCALE 4      /* the tracker's process-noise scale after the update */
#define EKF_OUT_NOISE_VAR 5    /* ... and its angle noise variance */
#define EKF_OUT_D2 6           /* crossing: the angle's normalised innovation */
#define EKF_OUT_SIZE 7

/* a pose estimate out of the state: what PoseEstimate holds, and a copy of (p, R) the tracker keeps */
#define EKF_PO_POS 0           /* p (3) */
#define EKF_PO_R 3             /* R (9), row-major */
#define EKF_PO_Q 12            /* quaternion (w, x, y, z), w >= 0 */
#define EKF_PO_VEL 16          /* v (3) */
#define EKF_PO_OMEGA 19        /* w (3) */
#define EKF_PO_COV 22          /* 6 x 6 covariance of (p, rotation vector) */
#define EKF_PO_LAST_POS 58     /* p again (3) */
#define EKF_PO_LAST_R 61       /* R again (9) */
#define EKF_POSE_OUT_SIZE 70

/* outputs of a tracker's sweep (all hypotheses) */
#define EKF_SW_T_STATE 0       /* the state's time after the prediction, s */
#define EKF_SW_BEST 1          /* the index of the best hypothesis (the first lowest score) */
#define EKF_SW_ACCEPTED 2      /* ... its update: an angle was used */
#define EKF_SW_GATED 3         /* ... an angle was gated */
#define EKF_SW_RMS 4           /* ... the rms of its posterior residuals, rad */
#define EKF_SW_NIS 5           /* ... the mean normalised innovation of its used angles */
#define EKF_SW_Q_SCALE 6       /* the tracker's process-noise scale after the sweep */
#define EKF_SW_NOISE_VAR 7     /* ... its angle noise variance */
#define EKF_SW_LAST_DT 8       /* the prediction's step, s */
#define EKF_SW_N_SEEN 9        /* ekf_tracker_update: the sweep's seen sensors */
#define EKF_SW_T_REF 10        /* ... and its reference time (its last crossing), s */
#define EKF_SW_POSE_OK 11      /* ... 1: the pose of the best hypothesis is written */
#define EKF_SW_POSE_OF 12      /* ... the index of that hypothesis (the first lowest score after the update) */
#define EKF_SWEEP_OUT_SIZE 13

/* outputs of a tracker's crossing (all hypotheses) */
#define EKF_CR_T_STATE 0       /* the state's time after the prediction, s */
#define EKF_CR_BEST 1          /* the index of the best hypothesis (the first lowest score) */
#define EKF_CR_ACCEPTED 2      /* ... its update: the angle was used */
#define EKF_CR_GATED 3         /* ... the angle was gated */
#define EKF_CR_RMS 4           /* ... its posterior residual, rad */
#define EKF_CR_D2 5            /* ... the angle's normalised innovation */
#define EKF_CR_Q_SCALE 6       /* the tracker's process-noise scale after the crossing */
#define EKF_CR_NOISE_VAR 7     /* ... its angle noise variance */
#define EKF_CR_LAST_DT 8       /* the prediction's step, s */
#define EKF_CR_POSE_OK 9       /* 1: the pose of the best hypothesis after the update is written */
#define EKF_CR_POSE_OF 10      /* ... the index of that hypothesis */
#define EKF_CROSSING_OUT_SIZE 11

#define EKF_MAX_SENSORS 64
#define EKF_MAX_HYPS 16        /* ekf_prune's limit (the tracker keeps 2 after start-up, P3P starts up to 4) */

/* return codes */
#define EKF_OK 0
#define EKF_DOMAIN 1       /* Python's math would raise ValueError (math domain error) */
#define EKF_ZERO_DIV 2     /* ... ZeroDivisionError */
#define EKF_SINGULAR 3     /* numpy.linalg.solve would raise LinAlgError */
#define EKF_TOO_MANY 4     /* more than EKF_MAX_SENSORS sensors */

int ekf_tracker_sweep(double *const *hyps, int nh, const double *points, const double *model, int axis,
                      const double *z, const double *tl, int n, int n_seen, double t_ref, double *tuning,
                      double *out);
int ekf_tracker_update(double *const *hyps, int nh, const double *points, const double *model, int axis,
                       const double *z, const double *times, int n, double t0, double *tuning, double *out,
                       double *pose);
int ekf_tracker_crossing(double *const *hyps, int nh, const double *points, const double *model, int axis,
                         double angle, int sensor, double t, double q_predict, double new_sweep_pbb,
                         double *tuning, double *out, double *pose);
int ekf_tracker_update_keep(double *const *hyps, int nh, const double *points, const double *model, int axis,
                            const double *z, const double *times, int n, double t0, double *tuning, double *out,
                            double *pose, double *z_keep);
int ekf_pose_out(const double *s, double *out);
int ekf_close(const double *a, const double *b, double limit);
int ekf_prune(double *const *hyps, int nh, double prune_score, int merge, double limit, int cap, int *keep);
int ekf_predict(double *s, double t, double q_acc, double q_ang);
int ekf_sweep_times(const double *z, const double *times, int n, double t0, double *tl, double *t_ref);
int ekf_update_sweep(double *s, const double *points, const double *model, int axis, const double *z,
                     const double *tl, int n, double t_state, const double *tuning, double *out);
int ekf_update_crossing(double *s, const double *points, const double *model, int axis, double angle,
                        int sensor, double dt, const double *tuning, double *out);
