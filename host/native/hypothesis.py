"""One track hypothesis whose state lives in a flat float64 buffer that host/native/ekf.c updates
in place, and the calls into it that host/filter.py makes per sweep and per crossing.

The attributes are those of host.ekf.Hypothesis (p, v, w 3-tuples, R a row-major 9-tuple, P the
12×12 covariance, t, score, age, b, Pxb, Pbb) so the tracker's policy reads and writes both alike;
P and Pxb are views of the buffer, and assigning them copies into it. The buffer's layout is
ekf.h's (STATE_* below mirror it).
"""
from __future__ import annotations

import numpy as np

# ekf.h's state block
STATE_POS, STATE_VEL, STATE_R, STATE_OMEGA = 0, 3, 6, 15
STATE_T, STATE_SCORE, STATE_B, STATE_PBB, STATE_PXB, STATE_P, STATE_AGE = 18, 19, 20, 21, 22, 34, 178
# ekf.h's measurement model, tuning and output slots
MODEL_O, MODEL_TAN, MODEL_PHASE, MODEL_HAS_GIB, MODEL_GIB = 0, 3, 4, 5, 6
MODEL_HAS_STATION, MODEL_ROT, MODEL_POS = 8, 9, 18
TU_NOISE_VAR, TU_GATE2, TU_Q_SCALE, TU_ADAPTIVE, TU_IS_BEST, TU_SCORED = 0, 1, 2, 3, 4, 5
TU_LAST_DT, TU_Q_ACC, TU_Q_ANG, TU_MAX_NOISE_VAR, TU_COMMON, TU_ESCAPE = 6, 7, 8, 9, 10, 11
OUT_ACCEPTED, OUT_GATED, OUT_RMS, OUT_NIS, OUT_Q_SCALE, OUT_NOISE_VAR, OUT_D2 = 0, 1, 2, 3, 4, 5, 6
SW_T_STATE, SW_BEST, SW_ACCEPTED, SW_GATED, SW_RMS, SW_NIS, SW_Q_SCALE, SW_NOISE_VAR, SW_LAST_DT = range(9)
SW_N_SEEN, SW_T_REF, SW_POSE_OK, SW_POSE_OF = 9, 10, 11, 12
(CR_T_STATE, CR_BEST, CR_ACCEPTED, CR_GATED, CR_RMS, CR_D2, CR_Q_SCALE, CR_NOISE_VAR, CR_LAST_DT, CR_POSE_OK,
 CR_POSE_OF) = range(11)
# ekf.h's pose out: what a PoseEstimate holds, then the (p, R) the tracker keeps
PO_POS, PO_R, PO_Q, PO_VEL, PO_OMEGA, PO_COV, PO_LAST_POS, PO_LAST_R = 0, 3, 12, 16, 19, 22, 58, 61
_POSE_FLAT = STATE_P + (np.r_[0:3, 6:9][:, None] * 12 + np.r_[0:3, 6:9]).ravel()


def raise_for(code: int) -> None:
    """The exception the Python reference raises where the C returned ``code`` (ekf.h's codes)."""
    if code == 1:
        raise ValueError("math domain error")
    if code == 2:
        raise ZeroDivisionError("float division by zero")
    if code == 3:
        raise np.linalg.LinAlgError("Singular matrix")
    raise ValueError(f"the native EKF returned error code {code}")


class NativeHypothesis:
    """host.ekf.Hypothesis with its state in one buffer the C updates in place."""

    __slots__ = ("state", "ptr", "_P", "_Pxb", "_lib")

    def __init__(self, native, R, p, P, t):
        s = np.zeros(native.lib.EKF_STATE_SIZE)
        s[STATE_POS:STATE_POS + 3] = np.asarray(p, float).ravel()
        s[STATE_R:STATE_R + 9] = np.asarray(R, float).ravel()
        s[STATE_P:STATE_P + 144] = np.asarray(P, float).ravel()
        s[STATE_T] = t
        self.state, self._lib = s, native.lib
        self.ptr = native.ffi.from_buffer("double[]", s)   # kept: it holds the buffer
        self._P = s[STATE_P:STATE_P + 144].reshape(12, 12)
        self._Pxb = s[STATE_PXB:STATE_PXB + 12]

    def _get3(self, k: int) -> tuple:
        return tuple(self.state[k:k + 3].tolist())

    def _set3(self, k: int, value) -> None:
        self.state[k:k + 3] = value

    p = property(lambda self: self._get3(STATE_POS), lambda self, v: self._set3(STATE_POS, v))
    v = property(lambda self: self._get3(STATE_VEL), lambda self, v: self._set3(STATE_VEL, v))
    w = property(lambda self: self._get3(STATE_OMEGA), lambda self, v: self._set3(STATE_OMEGA, v))

    @property
    def R(self) -> tuple:
        """Rotation object→room, a row-major 9-tuple."""
        return tuple(self.state[STATE_R:STATE_R + 9].tolist())

    @R.setter
    def R(self, value) -> None:
        self.state[STATE_R:STATE_R + 9] = np.asarray(value, float).ravel()

    @property
    def P(self) -> np.ndarray:
        """The 12×12 error covariance (a view of the buffer)."""
        return self._P

    @P.setter
    def P(self, value) -> None:
        self._P[...] = value

    @property
    def Pxb(self) -> np.ndarray:
        """Per crossing: the state's covariance with the sweep's common angle error (a view)."""
        return self._Pxb

    @Pxb.setter
    def Pxb(self, value) -> None:
        self._Pxb[...] = value

    def _scalar(k: int, doc: str):   # noqa: N805 - a property factory used in the class body
        # read through the C pointer: the same double as float(state[k]), without numpy's scalar
        return property(lambda self: self.ptr[k],
                        lambda self, value: self.state.__setitem__(k, value), doc=doc)

    t = _scalar(STATE_T, "The state's time, s.")
    score = _scalar(STATE_SCORE, "Cumulative −2 ln likelihood of the innovations.")
    b = _scalar(STATE_B, "Per crossing: the sweep's common angle error estimate, rad.")
    Pbb = _scalar(STATE_PBB, "... and its variance, rad².")
    del _scalar

    @property
    def age(self) -> int:
        """Updates the hypothesis has had."""
        return int(self.ptr[STATE_AGE])

    @age.setter
    def age(self, value: int) -> None:
        self.state[STATE_AGE] = value

    def predict(self, t: float, q_acc: float, q_ang: float) -> None:
        """Move the state and its covariance to time t under the constant-velocity model."""
        code = self._lib.ekf_predict(self.ptr, t, q_acc, q_ang)
        if code:
            raise_for(code)

    def pose_covariance(self) -> np.ndarray:
        """The 6×6 covariance of (p, δθ)."""
        return self.state[_POSE_FLAT].reshape(6, 6)

    def new_sweep(self, pbb: float) -> None:
        """Per crossing, a new sweep: b = 0, Pxb = 0, Pbb = ``pbb``."""
        s = self.state
        s[STATE_B] = 0.0
        s[STATE_PBB] = pbb
        self._Pxb[:] = 0.0


def model_block(native, model, pose) -> np.ndarray:
    """ekf.h's measurement model of one rotor: ``model`` a (axis, scalar.PlaneModel) pair, ``pose``
    the station's (R 9-tuple, t) in the room frame, or None at the identity."""
    axis, plane = model
    m = np.zeros(native.lib.EKF_MODEL_SIZE)
    m[MODEL_O:MODEL_O + 3] = plane.o0 if axis == 0 else plane.o1
    m[MODEL_TAN] = plane.t0 if axis == 0 else plane.t1
    m[MODEL_PHASE] = plane.ph0 if axis == 0 else plane.ph1
    g = plane.g0 if axis == 0 else plane.g1
    if g is not None:
        m[MODEL_HAS_GIB] = 1.0
        m[MODEL_GIB:MODEL_GIB + 2] = g
    if pose is not None:
        m[MODEL_HAS_STATION] = 1.0
        m[MODEL_ROT:MODEL_ROT + 9] = pose[0]
        m[MODEL_POS:MODEL_POS + 3] = pose[1]
    return m
