"""Properties of the tracking law (eq. 20-43) in open and closed loop."""

import dataclasses
import math

import numpy as np
import pytest
from closed_loop import (
    ConstantReference,
    Reference,
    closed_loop_derivative,
    continuous_rk4_step,
    coupled_model,
    flown,
    law_inputs,
    paper_model,
    simulate_continuous,
    simulate_sampled,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from uuv_autopilot.gnc.attitude import (
    error_angle,
    error_quaternion,
    from_axis_angle,
    omega_from_quat_derivative,
    quat_mul,
    rotate_inverse,
)
from uuv_autopilot.gnc.control import TrackingGains, TrackingLaw
from uuv_autopilot.gnc.lyapunov_w import WKind, WShape

settings.register_profile("control", deadline=None, max_examples=60)
settings.load_profile("control")

FULL_KD = (
    (2.0, 0.3, 0.0, 0.0, 0.1, 0.0),
    (0.3, 1.5, 0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.2, 0.0, 0.0),
    (0.0, 0.0, 0.2, 1.2, 0.0, 0.0),
    (0.1, 0.0, 0.0, 0.0, 0.8, 0.0),
    (0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
)


def random_state(rng, scale=1.0):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(rng.normal(size=3) * scale) + tuple(q) + tuple(rng.normal(size=6) * 0.5 * scale)


def random_desired(rng):
    q_d = rng.normal(size=4)
    q_d /= np.linalg.norm(q_d)
    return dict(
        x_d_m=tuple(rng.normal(size=3)), x_d_dot_ms=tuple(rng.normal(size=3)),
        x_d_ddot_ms2=tuple(rng.normal(size=3)), q_d=tuple(q_d),
        omega_d_rads=tuple(rng.normal(size=3)), omega_d_dot_rads2=tuple(rng.normal(size=3)),
    )


def start_state(q, x=(0.0, 0.0, 0.0), nu=(0.0,) * 6):
    return tuple(x) + tuple(q) + tuple(nu)


def test_reference_helper_rates_are_consistent_with_q_d():
    # the analytic omega_d^D of the helper is 2 U(q_d)^T q_d_dot (eq. 7, 18)
    ref = Reference(q_offset=from_axis_angle((0.0, 0.0, 1.0), 2.0))
    h = 1e-5
    for t in (0.0, 1.3, 4.7):
        qm, qp = ref.attitude(t - h)[0], ref.attitude(t + h)[0]
        q_d, w, w_dot = ref.attitude(t)
        q_dot = tuple((b - a) / (2 * h) for a, b in zip(qm, qp))
        np.testing.assert_allclose(omega_from_quat_derivative(q_d, q_dot), w, atol=1e-8)
        wm, wp = ref.attitude(t - h)[1], ref.attitude(t + h)[1]
        np.testing.assert_allclose([(b - a) / (2 * h) for a, b in zip(wm, wp)], w_dot, atol=1e-7)


@pytest.mark.parametrize("make_model", [coupled_model, paper_model], ids=["coupled", "diagonal"])
@given(seed=st.integers(0, 2**31 - 1))
def test_outputs_are_the_defined_errors(make_model, seed):
    rng = np.random.default_rng(seed)
    model = make_model()
    law = TrackingLaw(model, TrackingGains(lambda_=0.7, c=1.3, k_d=FULL_KD))
    state, des = random_state(rng), random_desired(rng)
    out = flown(law, position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    q_err = error_quaternion(des["q_d"], state[3:7])
    np.testing.assert_allclose(out.q_err, q_err, atol=1e-12)
    np.testing.assert_allclose(out.e, tuple(np.subtract(state[0:3], des["x_d_m"])) + q_err[1:], atol=1e-12)
    assert out.error_angle_rad == pytest.approx(error_angle(q_err), abs=1e-12)
    s = np.subtract(state[7:13], out.nu_r)
    np.testing.assert_allclose(out.s, s, atol=1e-12)  # eq. (20)
    assert out.V == pytest.approx(0.5 * s @ np.array(model.M) @ s, rel=1e-12)  # eq. (21)
    tau = np.array(model.inverse_dynamics(state[3:7], state[7:13], out.nu_r, out.nu_r_dot)) - np.array(FULL_KD) @ s
    np.testing.assert_allclose(out.tau, tau, atol=1e-9)  # eq. (24)
    ref = law.virtual_reference(position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    assert (ref.nu_r, ref.nu_r_dot, ref.s, ref.e) == (out.nu_r, out.nu_r_dot, out.s, out.e)
    np.testing.assert_allclose(ref.kd_s, np.array(FULL_KD) @ s, atol=1e-12)


@given(st.integers(0, 2**31 - 1))
def test_nu_r_is_eq_40_for_vector_quaternion_feedback(seed):
    rng = np.random.default_rng(seed)
    lam, c = 0.8, 1.7
    law = TrackingLaw(paper_model(), TrackingGains(lambda_=lam, c=c))
    state, des = random_state(rng), random_desired(rng)
    out = flown(law, position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    q, q_d = state[3:7], des["q_d"]
    q_err = error_quaternion(q_d, q)
    v_d = rotate_inverse(q, des["x_d_dot_ms"])
    x_err = np.subtract(state[0:3], des["x_d_m"])
    nu_r1 = np.subtract(v_d, lam * np.array(rotate_inverse(q_d, x_err)))
    omega_d = rotate_inverse(q_err, des["omega_d_rads"])  # eq. (18)
    sgn = 1.0 if q_err[0] >= 0.0 else -1.0
    nu_r2 = np.array(omega_d) - 2.0 * c * sgn * np.array(q_err[1:])
    np.testing.assert_allclose(out.nu_r, np.concatenate([nu_r1, nu_r2]), atol=1e-12)


@pytest.mark.parametrize(
    "kind,p,eta0",
    [
        (WKind.ONE_MINUS_ABS, 1, 0.6),
        (WKind.ONE_MINUS, 1, -0.3),
        (WKind.ONE_PLUS, 1, 0.4),
        (WKind.ONE_MINUS_ABS_POW, 2, 0.5),
        (WKind.COS_POW, 3, -0.5),
        (WKind.NEG_LOG_ABS, 1, 0.7),
        (WKind.INV_ABS_POW, 2, -0.8),
        (WKind.INV_ONE_PLUS_POW, 1, 0.2),
        (WKind.INV_ONE_MINUS_POW, 2, -0.2),
    ],
)
def test_nu_r_dot_equals_finite_difference_along_closed_loop_trajectory(kind, p, eta0):
    # GIVEN a coupled vehicle tracking a moving reference, controller in continuous time
    plant = coupled_model()
    law = TrackingLaw(plant, TrackingGains(lambda_=0.8, c=1.2, k_d=FULL_KD, w=WShape(kind, p=p)))
    ref = Reference(q_offset=from_axis_angle((1.0, -2.0, 0.5), 0.3))
    t0 = 0.0
    q_d0 = ref.attitude(t0)[0]
    q0 = quat_mul(q_d0, (eta0,) + tuple(math.sqrt(1 - eta0**2) * np.array([0.6, 0.0, 0.8])))
    state = list(start_state(q0, x=(0.5, -0.3, 0.2), nu=(0.2, -0.1, 0.1, 0.1, 0.05, -0.2)))
    f = closed_loop_derivative(law, plant, ref)
    h = 1e-3
    outs = []
    t = t0
    for _ in range(400):
        outs.append(flown(law, **law_inputs(state, ref, t)))
        state = continuous_rk4_step(f, state, t, h)
        t += h
    # THEN nu_r_dot is the time derivative of nu_r along the trajectory
    nu_r = np.array([o.nu_r for o in outs])
    nu_r_dot = np.array([o.nu_r_dot for o in outs])
    fd = (-nu_r[4:] + 8.0 * nu_r[3:-1] - 8.0 * nu_r[1:-3] + nu_r[:-4]) / (12.0 * h)  # 4th-order stencil
    assert not any(o.gain_clamped for o in outs)
    np.testing.assert_allclose(fd, nu_r_dot[2:-2], atol=3e-5 * (1.0 + np.abs(nu_r_dot).max()))


def test_lyapunov_derivative_is_eq_25_along_trajectories():
    # GIVEN the exact model, full K_d, a moving reference and a large initial error
    plant = coupled_model()
    law = TrackingLaw(plant, TrackingGains(lambda_=1.0, c=1.0, k_d=FULL_KD))
    ref = Reference()
    state = list(start_state(from_axis_angle((0.3, -1.0, 0.2), 2.5), x=(1.0, 2.0, -1.0),
                             nu=(0.5, -0.3, 0.2, 0.4, -0.2, 0.3)))
    f = closed_loop_derivative(law, plant, ref)
    kd = np.array(FULL_KD)

    def v_and_rate(st, t):
        out = flown(law, **law_inputs(st, ref, t))
        s = np.array(out.s)
        d = np.array(plant.d_lin) + np.array(plant.d_quad) * np.abs(st[7:13])
        return out.V, -(s @ kd @ s + s @ (d * s))  # eq. (25)

    h, t = 0.01, 0.0
    v_start = v_and_rate(state, t)[0]
    predicted = 0.0
    for _ in range(200):
        v0, r0 = v_and_rate(state, t)
        mid = continuous_rk4_step(f, state, t, 0.5 * h)
        _, rm = v_and_rate(mid, t + 0.5 * h)
        state = continuous_rk4_step(f, state, t, h)
        t += h
        v1, r1 = v_and_rate(state, t)
        integral = h / 6.0 * (r0 + 4.0 * rm + r1)  # Simpson
        assert v1 - v0 == pytest.approx(integral, rel=1e-4, abs=1e-9)
        assert v1 <= v0
        predicted += integral
    assert v_and_rate(state, t)[0] - v_start == pytest.approx(predicted, rel=1e-6)


@pytest.mark.parametrize(
    "q0",
    [
        from_axis_angle((0.2, 1.0, -0.4), math.radians(179.0)),
        from_axis_angle((0.0, 0.0, 1.0), math.radians(-179.0)),
        (0.0, 1.0, 0.0, 0.0),  # upside down: eta~ = 0 exactly, sgn(0) = +1 decides
        (0.0, 0.0, 1.0, 0.0),  # on its back by pitch
    ],
)
def test_errors_converge_from_179_degrees_and_from_upside_down(q0):
    plant = paper_model()
    law = TrackingLaw(plant, TrackingGains())  # paper gains: c = 1, lambda = 1, K_d = I
    ref = ConstantReference(x_d=(3.0, -2.0, 1.0))
    state, outs = simulate_sampled(law, plant, ref, start_state(q0), dt_s=0.1, t_end_s=40.0)
    final = outs[-1]
    assert final.error_angle_rad < 1e-4
    assert np.linalg.norm(final.e[:3]) < 1e-3
    assert np.linalg.norm(final.s) < 1e-4
    assert all(math.isfinite(v) for o in outs for v in o.tau)


def test_moving_reference_is_tracked_from_a_flip_with_coupled_vehicle():
    plant = coupled_model()
    law = TrackingLaw(plant, TrackingGains(k_d=(50.0,) * 6))
    ref = Reference()
    q0 = quat_mul(ref.attitude(0.0)[0], (0.0, 0.0, 0.0, 1.0))  # 180 deg from q_d(0)
    _, outs = simulate_continuous(law, plant, ref, start_state(q0), h=0.02, t_end_s=30.0)
    tail = outs[-100:]
    assert max(o.error_angle_rad for o in tail) < 1e-3
    assert max(np.linalg.norm(o.e[:3]) for o in tail) < 1e-3


@given(st.integers(0, 2**31 - 1),
       st.sampled_from([WKind.ONE_MINUS_ABS, WKind.ONE_MINUS_ABS_POW, WKind.COS_POW,
                        WKind.NEG_LOG_ABS, WKind.INV_ABS_POW]))
def test_q_d_and_minus_q_d_give_the_same_tau_for_even_w(seed, kind):
    rng = np.random.default_rng(seed)
    law = TrackingLaw(coupled_model(), TrackingGains(k_d=FULL_KD, w=WShape(kind, p=2)))
    state, des = random_state(rng), random_desired(rng)
    plus = flown(law, position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    des["q_d"] = tuple(-v for v in des["q_d"])
    minus = flown(law, position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    if abs(plus.q_err[0]) < 1e-9:
        return  # sgn(0) = +1 is deliberately not symmetric
    np.testing.assert_allclose(plus.tau, minus.tau, rtol=1e-10, atol=1e-9)
    assert plus.error_angle_rad == pytest.approx(minus.error_angle_rad, abs=1e-12)


def test_asymmetric_w_tells_q_d_from_minus_q_d():
    law = TrackingLaw(paper_model(), TrackingGains(w=WShape(WKind.ONE_MINUS)))
    rng = np.random.default_rng(3)
    state, des = random_state(rng), random_desired(rng)
    plus = flown(law, position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    des["q_d"] = tuple(-v for v in des["q_d"])
    minus = flown(law, position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    assert np.max(np.abs(np.subtract(plus.tau[3:], minus.tau[3:]))) > 1.0


SETTLE_CASES = [
    (WKind.ONE_MINUS_ABS, 1, 0.3, 1.0),
    (WKind.ONE_MINUS_ABS, 1, -0.3, -1.0),
    (WKind.ONE_MINUS, 1, -0.99, 1.0),  # from near the unstable point to the stable one
    (WKind.ONE_PLUS, 1, 0.99, -1.0),
    (WKind.ONE_MINUS_ABS_POW, 1, 0.2, 1.0),
    (WKind.ONE_MINUS_ABS_POW, 2, -0.3, -1.0),
    (WKind.COS_POW, 1, 0.1, 1.0),
    (WKind.COS_POW, 1, -0.1, -1.0),
    (WKind.NEG_LOG_ABS, 1, 0.1, 1.0),
    (WKind.NEG_LOG_ABS, 1, -0.1, -1.0),
    (WKind.INV_ABS_POW, 1, 0.2, 1.0),
    (WKind.INV_ABS_POW, 2, -0.5, -1.0),
    (WKind.INV_ONE_PLUS_POW, 1, -0.9, 1.0),
    (WKind.INV_ONE_MINUS_POW, 2, 0.9, -1.0),
]


@pytest.mark.parametrize("kind,p,eta0,target", SETTLE_CASES)
def test_closed_loop_settles_at_a_stable_equilibrium_of_table_1(kind, p, eta0, target):
    assert target in kind.stable_equilibria
    plant = paper_model()
    law = TrackingLaw(plant, TrackingGains(w=WShape(kind, p=p, dw_limit=10.0)))
    q_d = from_axis_angle((1.0, 1.0, 1.0), 0.7)
    ref = ConstantReference(x_d=(1.0, 0.0, -1.0), q_d=q_d)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    q0 = quat_mul(q_d, (eta0,) + tuple(math.sqrt(1.0 - eta0**2) * axis))
    _, outs = simulate_sampled(law, plant, ref, start_state(q0), dt_s=0.05, t_end_s=40.0)
    final = outs[-1]
    assert final.q_err[0] == pytest.approx(target, abs=1e-6)
    assert np.linalg.norm(final.e) < 1e-3
    assert all(math.isfinite(v) for o in outs for v in o.tau)


@pytest.mark.parametrize("kind", [k for k in WKind if k.singular_points])
def test_tau_is_finite_and_flagged_at_singular_points(kind):
    law = TrackingLaw(coupled_model(), TrackingGains(w=WShape(kind, p=2)))
    rng = np.random.default_rng(11)
    des = random_desired(rng)
    for eta in kind.singular_points:
        # q = q_d q~ with eta~ exactly at the singular point
        q_err = (eta,) + ((0.0, 0.0, 0.0) if abs(eta) == 1.0 else (0.0, 0.6, 0.8))
        q = quat_mul(des["q_d"], q_err)
        out = flown(law, position_m=(1.0, 2.0, 3.0), q=q, nu=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6), **des)
        fields = [out.tau, out.s, out.nu_r, out.nu_r_dot, out.e, out.q_err, (out.V, out.W, out.error_angle_rad)]
        assert all(math.isfinite(v) for f in fields for v in f)
        assert out.gain_clamped


def test_regular_states_are_not_flagged():
    law = TrackingLaw(paper_model(), TrackingGains(w=WShape(WKind.NEG_LOG_ABS)))
    des = random_desired(np.random.default_rng(5))
    q = quat_mul(des["q_d"], from_axis_angle((0.0, 1.0, 0.0), 0.5))
    assert not flown(law, position_m=(0.0, 0.0, 0.0), q=q, nu=(0.0,) * 6, **des).gain_clamped


def test_vehicle_on_the_reference_stays_on_it():
    plant = coupled_model()
    law = TrackingLaw(plant, TrackingGains())
    ref = Reference()
    x_d, v_ned, _ = ref.position(0.0)
    q_d, w_d, _ = ref.attitude(0.0)
    state = start_state(q_d, x=x_d, nu=rotate_inverse(q_d, v_ned) + tuple(w_d))
    _, outs = simulate_continuous(law, plant, ref, state, h=0.01, t_end_s=5.0)
    assert max(np.linalg.norm(o.e) for o in outs) < 1e-8


def test_update_neither_mutates_inputs_nor_returns_mutable_output():
    law = TrackingLaw(paper_model())
    args = dict(position_m=[1.0, 2.0, 3.0], q=[0.5, 0.5, 0.5, 0.5], nu=[0.1] * 6, x_d_m=[0.0] * 3,
                x_d_dot_ms=[0.1] * 3, x_d_ddot_ms2=[0.2] * 3, q_d=[1.0, 0.0, 0.0, 0.0],
                omega_d_rads=[0.1, 0.2, 0.3], omega_d_dot_rads2=[0.0] * 3)
    snapshot = {k: list(v) for k, v in args.items()}
    first = flown(law, **args)
    assert {k: list(v) for k, v in args.items()} == snapshot
    assert flown(law, **args) == first  # no hidden state
    with pytest.raises(dataclasses.FrozenInstanceError):
        first.tau = (0.0,) * 6
    # W and K_d are bound at construction: swapping the gains afterwards would apply only half of them
    with pytest.raises(AttributeError):
        law.gains = TrackingGains(c=2.0)
    with pytest.raises(AttributeError):
        law.model = paper_model()


def test_gains_reject_bad_values_with_a_reason():
    with pytest.raises(ValueError, match="lambda_"):
        TrackingGains(lambda_=0.0)
    with pytest.raises(ValueError, match="c must"):
        TrackingGains(c=-1.0)
    with pytest.raises(ValueError, match=">= 0"):
        TrackingGains(k_d=(1.0, 1.0, -1.0, 1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="symmetric"):
        TrackingGains(k_d=np.triu(np.ones((6, 6))).tolist())
    with pytest.raises(ValueError, match="semi-definite"):
        TrackingGains(k_d=(np.eye(6) - 2.0 * np.outer(np.ones(6), np.ones(6)) / 6.0 * 1.5).tolist())
    with pytest.raises(ValueError, match="6 diagonal"):
        TrackingGains(k_d=(1.0, 1.0))
    with pytest.raises(ValueError, match="WShape"):
        TrackingGains(w=WKind.ONE_MINUS_ABS)
    with pytest.raises(ValueError, match="Model"):
        TrackingLaw("paper")


def test_sgn_of_zero_removes_the_equilibrium_at_eta_zero():
    # GIVEN the vehicle exactly 180 degrees from q_d (eta~ = 0), at rest, at x_d
    plant = paper_model()
    q0 = (0.0, 0.0, 0.6, 0.8)
    ref = ConstantReference()
    # WHEN W = 1 - |eta~|^(p+1), W'(0) = 0: eta~ = 0 is an (unstable) equilibrium and nothing moves
    law_pow = TrackingLaw(plant, TrackingGains(w=WShape(WKind.ONE_MINUS_ABS_POW, p=1)))
    _, outs = simulate_sampled(law_pow, plant, ref, start_state(q0), dt_s=0.1, t_end_s=5.0)
    assert max(abs(o.q_err[0]) for o in outs) == 0.0
    assert max(abs(v) for o in outs for v in o.tau) == 0.0
    # WHILE W = 1 - |eta~| with sgn(0) = +1 (eq. 41) leaves it for eta~ = +1
    law_abs = TrackingLaw(plant, TrackingGains())
    _, outs = simulate_sampled(law_abs, plant, ref, start_state(q0), dt_s=0.1, t_end_s=40.0)
    assert outs[-1].q_err[0] == pytest.approx(1.0, abs=1e-6)
