"""The compiled pose solve (host/native/solver.c) against its Python (host/solvers/scalar.py), which is
the spec: the same bits on every float (compared as IEEE bytes, so NaN and the sign of zero count)
and the same exceptions, over many seeded problems: ideal and calibrated base stations (axis
offsets, fan tilts, phases, gib terms on and off), 3 to 8 sensors with some angles missing, starts
near and far, exact and noisy angles, and the degenerate cases where the Python raises or leaves
its own float arithmetic (the C then defers and the Python runs). The angles come from
host.measurement.predict_angles (numpy, independent of both); the expected values are the
Python's own outputs, the oracle the C copies.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from host import native
from host.geometry import rotation_angle
from host.measurement import IDEAL, Calibration, predict_angles
from host.solvers import scalar, solve_pose
from protocol.constellation import Constellation
from tests.helpers.synth import facing, paper_calibration, rot

pytestmark = pytest.mark.skipif(native._ekf is None, reason="host.native._ekf is not built (no C compiler)")

TRIANGLE = Constellation.load("paper-triangle")
QUAD = Constellation.load("quad")
SIGMA = 1.309e-6


@pytest.fixture(autouse=True)
def _native_on(monkeypatch):
    monkeypatch.delenv(native.PURE_PYTHON_VARIABLE, raising=False)


def _bits(x):
    """x with every float replaced by its IEEE bytes (tuples and lists alike: the C returns tuples)."""
    if isinstance(x, float):
        return struct.pack("<d", x)
    if isinstance(x, (tuple, list)):
        return tuple(_bits(v) for v in x)
    return x


def _outcome(f, *args, **kwargs):
    """('ok', result bits) or ('raised', exception type, message)."""
    try:
        return ("ok", _bits(f(*args, **kwargs)))
    except Exception as error:   # the exception itself is what is compared
        return ("raised", type(error), str(error))


def _random_calibration(rng, gib: bool) -> Calibration:
    g = (lambda: tuple(rng.uniform(-0.02, 0.02, 2))) if gib else (lambda: (0.0, 0.0))
    return Calibration(offset_r1=tuple(rng.uniform(-0.03, 0.03, 3)), offset_r2=tuple(rng.uniform(-0.03, 0.03, 3)),
                       tilt=tuple(rng.uniform(-0.1, 0.1, 2)), phase=tuple(rng.uniform(-0.01, 0.01, 2)),
                       gib_sin=g(), gib_cos=g())


def _problem(seed: int):
    """A seeded problem: (R, p start, obs, model) as solve_pose hands them to Gauss–Newton."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    kind = seed % 3
    cal = IDEAL if kind == 0 else _random_calibration(rng, gib=kind == 2)
    points = rng.uniform(-0.08, 0.08, (n, 3))
    position = np.array([rng.uniform(-1.0, 1.0), rng.uniform(0.8, 4.0), rng.uniform(-1.0, 1.0)])
    R_true = facing(position, rng.normal(scale=0.3, size=3))
    world = points @ R_true.T + position
    az, el = predict_angles(world, 0, cal), predict_angles(world, 1, cal)
    if seed % 2:
        az, el = az + rng.normal(scale=3e-4, size=n), el + rng.normal(scale=3e-4, size=n)
    obs = []
    for i in range(n):
        drop = rng.random()
        a = None if n > 3 and drop < 0.15 else float(az[i])
        e = None if n > 3 and 0.15 <= drop < 0.3 else float(el[i])
        obs.append((*points[i].tolist(), a, e))
    far = seed % 5 == 0
    R0 = rot(rng.normal(scale=0.4 if far else 2e-3, size=3)) @ R_true
    p0 = position + rng.normal(scale=0.3 if far else 2e-3, size=3)
    return tuple(R0.ravel().tolist()), tuple(p0.tolist()), obs, scalar.plane_model(cal)


def test_normal_equations_and_gauss_newton_are_the_pythons_bits():
    lib = native.library()
    ran = deferred = 0
    for seed in range(600):
        R, p, obs, model = _problem(seed)
        expect_ne = _outcome(scalar.normal_equations_python, R, p, obs, model)
        got_ne = scalar._native_normal_equations(lib, R, p, obs, model)
        assert got_ne is not None, seed
        assert ("ok", _bits(got_ne)) == expect_ne, seed
        expect = _outcome(scalar.gauss_newton_python, R, p, obs, model, SIGMA)
        got = scalar._native_gauss_newton(lib, R, p, obs, model, SIGMA, 12, None)
        if got is None:
            deferred += 1
        else:
            ran += 1
            assert ("ok", _bits(got)) == expect, seed
        assert _outcome(scalar.gauss_newton, R, p, obs, model, SIGMA) == expect, seed
        # started from given normal equations, as _refine_candidates does; a short iteration cap
        start = scalar.normal_equations_python(R, p, obs, model)
        for iterations in (1, 3, 12):
            assert (_outcome(scalar.gauss_newton, R, p, obs, model, SIGMA, iterations, start=start)
                    == _outcome(scalar.gauss_newton_python, R, p, obs, model, SIGMA, iterations, start=start)), seed
    # the comparison is of the C, not of the Python with itself
    assert ran > 0.95 * (ran + deferred), (ran, deferred)


def test_gauss_newton_converges_where_the_truth_is():
    """The C's refinement reaches the true pose of exact angles from a near start (independent truth)."""
    rng = np.random.default_rng(7)
    cal = _random_calibration(rng, gib=True)
    model = scalar.plane_model(cal)
    position = np.array([0.3, 2.0, -0.2])
    R_true = facing(position, (0.1, -0.2, 0.05))
    world = QUAD.positions @ R_true.T + position
    az, el = predict_angles(world, 0, cal), predict_angles(world, 1, cal)
    obs = [(*s.tolist(), float(a), float(e)) for s, a, e in zip(QUAD.positions, az, el)]
    R0 = tuple((rot((0.01, -0.01, 0.02)) @ R_true).ravel().tolist())
    R, p, rms, H = scalar._native_gauss_newton(native.library(), R0, tuple((position + 0.01).tolist()), obs, model,
                                               SIGMA, 12, None)
    assert np.allclose(p, position, atol=1e-9) and np.allclose(np.array(R).reshape(3, 3), R_true, atol=1e-9)
    assert rms < 0.01 * SIGMA     # it stops once a step would gain under 10 % of σ


def test_observations_carry_the_c_and_give_the_same_bits(monkeypatch):
    """An Observations (a solve's angles packed once) gives what the plain list gives, in C and in Python."""
    for seed in range(60):
        R, p, obs, model = _problem(seed)
        carried = scalar.Observations(obs)
        assert list(carried) == obs
        for name in ("normal_equations", "gauss_newton"):
            args = (SIGMA,) if name == "gauss_newton" else ()
            expect = _outcome(getattr(scalar, name + "_python"), R, p, obs, model, *args)
            assert _outcome(getattr(scalar, name), R, p, carried, model, *args) == expect, seed
            assert _outcome(getattr(scalar, name + "_python"), R, p, carried, model, *args) == expect, seed
        assert carried.native is native.library() and carried.packed is not None
    # the switch is read at the first call, and kept for the rest of the solve
    monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
    pure = scalar.Observations(obs)
    scalar.normal_equations(R, p, pure, model)
    assert pure.native is None
    monkeypatch.delenv(native.PURE_PYTHON_VARIABLE)
    scalar.normal_equations(R, p, pure, model)
    assert pure.native is None
    # angles the C's array cannot hold (not numbers) leave the Python to raise its own error
    bad = scalar.Observations([(0.0, 0.0, 0.0, "x", None)] + obs)
    assert (_outcome(scalar.normal_equations, R, p, bad, model)
            == _outcome(scalar.normal_equations_python, R, p, bad, model))
    assert bad.native is None       # packing failed once: the Python runs from then on


def test_rotation_angle_is_the_sum_written_out():
    """scalar.rotation_angle's trace summed left to right from 0.0, as Python 3.11's sum() of floats did."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        A = tuple(rot(rng.normal(size=3)).ravel().tolist())
        B = tuple(rot(rng.normal(scale=rng.choice((1e-9, 1e-3, 1.0)), size=3)).ravel().tolist())
        trace = 0.0
        for a, b in zip(A, B):
            trace += a * b
        assert _bits(scalar.rotation_angle(A, B)) == _bits(math.acos(min(1.0, max(-1.0, (trace - 1.0) / 2.0))))
        assert abs(scalar.rotation_angle(A, B) - rotation_angle(np.array(A).reshape(3, 3),
                                                                np.array(B).reshape(3, 3))) < 1e-7


def _both_ways(R, p, obs, model, **kwargs):
    """The public calls' outcomes (the C, deferring where it must) against the Python's."""
    for name in ("normal_equations", "gauss_newton"):
        args = (R, p, obs, model) + ((SIGMA,) if name == "gauss_newton" else ())
        expect = _outcome(getattr(scalar, name + "_python"), *args, **kwargs.get(name, {}))
        assert _outcome(getattr(scalar, name), *args, **kwargs.get(name, {})) == expect, name
    return expect


def test_a_sensor_on_a_rotor_axis_raises_the_pythons_error():
    lib = native.library()
    cal = Calibration(offset_r1=(0.01, -0.02, 0.0), offset_r2=(0.0, 0.01, 0.03), tilt=(0.02, -0.03))
    for c in (IDEAL, cal):
        model = scalar.plane_model(c)
        o = c.offset_r1
        R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        p = (o[0], o[1], 1.0)          # sensor 0 at the origin sits on the azimuth rotor's axis: rho2 = 0
        obs = [(0.0, 0.0, 0.0, 0.5, 0.5), (0.05, 0.0, 0.0, 0.5, 0.5), (0.0, 0.05, 0.0, 0.5, 0.5),
               (0.0, 0.0, 0.05, 0.5, 0.5)]
        assert scalar._native_normal_equations(lib, R, p, obs, model) is None
        assert scalar._native_gauss_newton(lib, R, p, obs, model, SIGMA, 12, None) is None
        expect = _both_ways(R, p, obs, model)
        assert expect[0] == "raised" and expect[1] is ZeroDivisionError


def test_an_asin_out_of_range_raises_the_pythons_error():
    """|c t / rho| > 1: a point nearly on the axis of a tilted fan (math domain error in the Python)."""
    lib = native.library()
    model = scalar.plane_model(Calibration(tilt=(0.4, 0.0)))
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    obs = [(0.0, 0.0, 0.0, 0.5, None), (0.05, 0.0, 0.0, 0.5, 0.5), (0.0, 0.05, 0.0, 0.5, 0.5),
           (0.0, 0.0, 0.05, 0.5, 0.5)]
    p = (0.001, 0.001, 1.0)
    assert scalar._native_normal_equations(lib, R, p, obs, model) is None
    expect = _both_ways(R, p, obs, model)
    assert expect[:2] == ("raised", ValueError)


def test_w_exactly_one_raises_the_pythons_zero_division():
    """1 − w² = 0 exactly: sqrt gives 0 and the Python divides by it."""
    lib = native.library()
    for tilt in np.linspace(0.05, 0.45, 400):
        t = math.tan(tilt)
        c = 5.0 / t
        if c * t / 5.0 == 1.0:
            break
    else:
        pytest.fail("no tilt with c t / rho == 1 found")
    model = scalar.plane_model(Calibration(tilt=(float(tilt), 0.0)))
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    obs = [(0.0, 0.0, 0.0, 0.5, None)] + [(0.05 * k, 0.01, 0.02, 0.5, 0.5) for k in (1, 2, 3)]
    p = (3.0, 4.0, c)                  # (a, b, c) = (3, 4, 5 / t): rho = 5, w = 1
    assert scalar._native_normal_equations(lib, R, p, obs, model) is None
    expect = _both_ways(R, p, obs, model)
    assert expect[:2] == ("raised", ZeroDivisionError)


def test_singular_geometry_defers_to_the_python():
    """Every sensor at one point: JᵀJ has rank 2, the Cholesky fails and the Python's LU decides."""
    lib = native.library()
    for c in (IDEAL, paper_calibration()):
        model = scalar.plane_model(c)
        R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        obs = [(0.01, 0.02, 0.03, 1.0, 1.2)] * 4
        assert scalar._native_gauss_newton(lib, R, (0.2, 2.0, 0.3), obs, model, SIGMA, 12, None) is None
        expect = _both_ways(R, (0.2, 2.0, 0.3), obs, model)
        assert expect[0] == "raised" or expect[0] == "ok"


def test_too_few_angles_and_no_iterations_raise_the_pythons_errors():
    R, p, obs, model = _problem(4)
    few = [(s[0], s[1], s[2], s[3], None) for s in obs[:5]]
    expect = _both_ways(R, p, few, model)
    assert expect[:2] == ("raised", ValueError) and "at least 6" in expect[2]
    assert (_outcome(scalar.gauss_newton, R, p, obs, model, SIGMA, 0)
            == _outcome(scalar.gauss_newton_python, R, p, obs, model, SIGMA, 0))
    assert _outcome(scalar.gauss_newton, R, p, [], model, SIGMA)[:2] == ("raised", ValueError)
    # a malformed start is the Python's error too
    assert (_outcome(scalar.gauss_newton, R, p, obs, model, SIGMA, start=((0.0,) * 20, (0.0,) * 6, 0.0, 8))
            == _outcome(scalar.gauss_newton_python, R, p, obs, model, SIGMA, start=((0.0,) * 20, (0.0,) * 6, 0.0, 8)))


def _has_nan(outcome) -> bool:
    return outcome[0] == "ok" and any(math.isnan(struct.unpack("<d", b)[0]) for b in _flat(outcome[1]))


def _flat(x):
    if isinstance(x, tuple):
        for v in x:
            yield from _flat(v)
    elif isinstance(x, bytes):
        yield x


def test_non_finite_inputs_give_the_pythons_bits():
    """A NaN or infinite angle (not None) or pose entry: where the Python raises or its results hold a
    NaN (whose bits IEEE 754 leaves to the operand order) the C defers, and the Python's own bits or
    exception come out; a huge finite angle stays in the C."""
    lib = native.library()
    neg = math.inf - math.inf       # the hardware's own NaN, sign bit set
    cases = 0
    for seed in range(12):
        R, p, obs, model = _problem(seed)
        s = obs[0]
        variants = [(R, p, [(s[0], s[1], s[2], bad, s[4])] + obs[1:]) for bad in (math.nan, math.inf, -math.inf, 1e300)]
        variants += [(R, (neg, p[1], p[2]), obs), (R, (p[0], math.nan, p[2]), obs), ((math.inf,) + R[1:], p, obs),
                     (R[:4] + (neg,) + R[5:], p, obs)]
        for R1, p1, obs1 in variants:
            expect = _outcome(scalar.normal_equations_python, R1, p1, obs1, model)
            got = scalar._native_normal_equations(lib, R1, p1, obs1, model)
            assert (got is None) == (expect[0] == "raised" or _has_nan(expect)), seed
            if got is not None:
                assert ("ok", _bits(got)) == expect, seed
                cases += 1
            _both_ways(R1, p1, obs1, model)
    assert cases >= 12      # the huge finite angle at least ran in the C


def test_wrapped_residuals_give_the_pythons_bits():
    """Angles a turn or more away from the prediction: the residual is wrapped by Python's float %."""
    lib = native.library()
    for seed in range(30):
        R, p, obs, model = _problem(seed)
        shifted = [(sx, sy, sz, None if a is None else a + (seed - 15) * math.pi, e) for sx, sy, sz, a, e in obs]
        got = scalar._native_normal_equations(lib, R, p, shifted, model)
        assert ("ok", _bits(got)) == _outcome(scalar.normal_equations_python, R, p, shifted, model), seed
        _both_ways(R, p, shifted, model)


def test_pure_python_switch_turns_the_c_off(monkeypatch):
    calls = []
    real = scalar._native_gauss_newton
    monkeypatch.setattr(scalar, "_native_gauss_newton", lambda *a: calls.append(1) or real(*a))
    R, p, obs, model = _problem(8)
    scalar.gauss_newton(R, p, obs, model, SIGMA)
    assert calls == [1]
    monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
    scalar.gauss_newton(R, p, obs, model, SIGMA)
    assert calls == [1]


def _solution_bits(sol):
    return (_bits(sol.rotation.tolist()), _bits(sol.position.tolist()), _bits(sol.rms_residual), sol.ambiguous,
            sol.method, _bits(sol.others), _bits(sol.normal))


@pytest.mark.parametrize("constellation", [TRIANGLE, QUAD], ids=["triangle", "quad"])
def test_solve_pose_is_the_same_with_and_without_the_c(monkeypatch, constellation):
    calls = []
    real = scalar._native_gauss_newton
    monkeypatch.setattr(scalar, "_native_gauss_newton", lambda *a: calls.append(1) or real(*a))
    rng = np.random.default_rng(11)
    cases = 0
    for cal in (IDEAL, paper_calibration(), _random_calibration(rng, gib=True)):
        for k in range(4):
            position = np.array([rng.uniform(-0.8, 0.8), rng.uniform(1.0, 3.5), rng.uniform(-0.8, 0.8)])
            R_true = facing(position, rng.normal(scale=0.2, size=3))
            world = constellation.positions @ R_true.T + position
            az = predict_angles(world, 0, cal) + rng.normal(scale=k * 2e-5, size=len(world))
            el = predict_angles(world, 1, cal) + rng.normal(scale=k * 2e-5, size=len(world))
            previous = (R_true, position + 0.01) if k == 3 else None
            outcomes = []
            for pure in ("1", ""):
                monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, pure)
                outcomes.append(_outcome(lambda: _solution_bits(solve_pose(az, el, constellation, calibration=cal,
                                                                           previous=previous))))
            assert outcomes[0] == outcomes[1], (cal, k)
            cases += outcomes[0][0] == "ok"
    assert cases >= 10 and calls     # poses were solved, and with the C


def test_an_int_sigma_and_an_older_build_leave_the_python_to_run(monkeypatch):
    """σ given as an int squares exactly in the Python (the C would round it): the Python runs. A
    compiled module built before the solver existed has no solver: the Python runs, no AttributeError."""
    R, p, obs, model = _problem(10)
    assert scalar._native_gauss_newton(native.library(), R, p, obs, model, 1, 12, None) is None
    assert _outcome(scalar.gauss_newton, R, p, obs, model, 1) == _outcome(scalar.gauss_newton_python, R, p, obs,
                                                                          model, 1)
    older = type("OlderBuild", (), {"lib": object(), "ffi": native.library().ffi})()
    monkeypatch.setattr(native, "library", lambda: older)
    carried = scalar.Observations(obs)
    assert (_outcome(scalar.gauss_newton, R, p, carried, model, SIGMA)
            == _outcome(scalar.gauss_newton_python, R, p, obs, model, SIGMA))
    assert carried.native is None
    assert _outcome(scalar.gauss_newton, R, p, obs, model, SIGMA) == _outcome(scalar.gauss_newton_python, R, p, obs,
                                                                              model, SIGMA)
