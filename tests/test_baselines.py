"""Baseline controllers: model-based DSC, flatness + LQR, linear DSC (and PD).

Each compiled law is checked against an independent statement of its
equations at random states; the model-based DSC's cancellation is checked
against the error system it is designed to produce; the flatness gains
against python-control's LQR; and every baseline tracks the paper reference
with its documented defaults (bounds measured, see docs/compare.md).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import flexjoint as fj
from flexjoint.config import Config, SimOptions, config_from_dict
from flexjoint.controllers import CONTROLLERS, Flatness, LinearDSC, ModelDSC, PDGravity
from flexjoint.controllers.flatness import flatness_eval, lqr_gains
from flexjoint.controllers.linear_dsc import linear_dsc_eval, linear_dsc_init
from flexjoint.controllers.model_dsc import model_dsc_eval, model_dsc_init
from flexjoint.controllers.xing import xing_tanh_law
from flexjoint.errors import ConfigError
from flexjoint.plant import PlantParams, inverse_dynamics
from flexjoint.triggers import RelativeThreshold

PAPER = PlantParams()
REF = fj.paper_reference()

finite = st.floats(-2.0, 2.0)
states = st.tuples(finite, finite, finite, finite)


def scaled(s: float) -> PlantParams:
    """The paper plant with M, K, J, B scaled by ``s`` (a nominal model with mismatch)."""
    return PlantParams(M=PAPER.M * s, K=PAPER.K * s, J=PAPER.J * s, B=PAPER.B * s)


def paper_run(ctrl, T_s=1e-4, t_end=10.0, sat="hard", **sim):
    cfg = Config(controller=ctrl, saturation=fj.Saturation(kind=sat, u_max=2.2),
                 sim=SimOptions(h=1e-4, sample_period=T_s, t_end=t_end, **sim))
    return fj.simulate(cfg)


# ---------------------------------------------------------------------------
# model-based DSC
# ---------------------------------------------------------------------------
def model_dsc_reference(c: ModelDSC, n: PlantParams, t, x, xc):
    """The module docstring's equations, written out again in plain Python."""
    yd = REF(t)
    I_l = n.M * n.L**2
    psi1 = n.K / I_l
    f2 = -(n.K * x[0] + n.friction(x[1])) / I_l - n.g * math.sin(x[0]) / n.L
    f4 = -(n.B * x[3] + n.K * (x[2] - x[0])) / n.J
    z1 = x[0] - yd[0]
    a1 = -c.k1 * z1 + yd[1]
    d2 = (a1 - xc[0]) / c.tau
    z2 = x[1] - xc[0]
    a2 = (-c.k2 * z2 - z1 + d2 - f2) / psi1
    d3 = (a2 - xc[1]) / c.tau
    z3 = x[2] - xc[1]
    a3 = -c.k3 * z3 + d3 - psi1 * z2
    d4 = (a3 - xc[2]) / c.tau
    z4 = x[3] - xc[2]
    u = n.J * (-c.k4 * z4 + d4 - f4 - z3)
    return u, np.array([d2, d3, d4]), (z1, z2, z3, z4), (a1, a2, a3)


@settings(max_examples=40, deadline=None)
@given(x=states, xc=states, t=st.floats(0, 20), s=st.sampled_from([0.8, 1.0, 1.2]))
def test_model_dsc_matches_its_equations(x, xc, t, s):
    c = ModelDSC(nominal=scaled(s))
    x, xc = np.array(x), np.array(xc[:3])
    dxc, diag = np.zeros(3), np.zeros(16)
    u = model_dsc_eval(c.record(PAPER), t, x, REF(t), xc.copy(), np.zeros(1), True, dxc, diag)
    u_ref, d_ref, _, _ = model_dsc_reference(c, scaled(s), t, x, xc)
    assert u == pytest.approx(u_ref, rel=1e-12, abs=1e-9)
    np.testing.assert_allclose(dxc, d_ref, rtol=1e-12, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(x=states, xc=states, t=st.floats(0, 20))
def test_model_dsc_cancellation_gives_the_designed_error_system(x, xc, t):
    """With the exact model, z' equals the error system of the module docstring."""
    c = ModelDSC()
    x, xc = np.array(x), np.array(xc[:3])
    dxc, diag = np.zeros(3), np.zeros(16)
    u = model_dsc_eval(c.record(PAPER), t, x, REF(t), xc.copy(), np.zeros(1), True, dxc, diag)
    dx = PAPER.rhs(x, u)
    yd = REF(t)
    z1, z2, z3, z4 = x[0] - yd[0], x[1] - xc[0], x[2] - xc[1], x[3] - xc[2]
    a1, a2, a3 = diag[3], diag[4], diag[5]
    th1, th2, th3 = xc[0] - a1, xc[1] - a2, xc[2] - a3
    psi1 = PAPER.psi1
    dz = np.array([dx[0] - yd[1], dx[1] - dxc[0], dx[2] - dxc[1], dx[3] - dxc[2]])
    expect = np.array([
        -c.k1 * z1 + z2 + th1,
        -c.k2 * z2 - z1 + psi1 * (z3 + th2),
        -c.k3 * z3 - psi1 * z2 + z4 + th3,
        -c.k4 * z4 - z3,
    ])
    np.testing.assert_allclose(dz, expect, rtol=1e-9, atol=1e-6 * (1 + np.abs(expect).max()))


def test_model_dsc_filter_init_alpha_rests_the_filters():
    c = ModelDSC()
    p = c.record(PAPER)
    x = np.array([0.1, -0.2, 0.3, 0.0])
    xc = np.zeros(3)
    model_dsc_init(p, 0.0, x, REF(0.0), xc, np.zeros(1))
    dxc, diag = np.zeros(3), np.zeros(16)
    model_dsc_eval(p, 0.0, x, REF(0.0), xc, np.zeros(1), False, dxc, diag)
    np.testing.assert_allclose(dxc, 0.0, atol=1e-9)     # chi_i(0) = alpha_{i-1}(0)


def test_model_dsc_exact_model_no_saturation_converges_like_tau():
    """Error after the transient is O(tau): halving tau halves it (measured 2.43e-4 at 2 ms)."""
    tails = []
    for tau in (0.002, 0.001):
        r = paper_run(ModelDSC(tau=tau), sat="none")
        assert r.ok
        tails.append(r.metrics["max_abs_z1_tail"])
    assert tails[0] < 3e-4
    assert tails[1] == pytest.approx(tails[0] / 2, rel=0.05)


@pytest.mark.parametrize("s", [1.2, 0.8])
def test_model_dsc_with_20_percent_mismatch_runs_and_reports(s):
    r = paper_run(ModelDSC(nominal=scaled(s)))
    assert r.ok
    exact = paper_run(ModelDSC())
    # measured: tail 2.4e-3 (x1.2) and 3.6e-3 (x0.8) against 2.4e-4 with the exact model
    assert exact.metrics["max_abs_z1_tail"] < r.metrics["max_abs_z1_tail"] < 5e-3


def test_model_dsc_mismatch_preset_builds_the_nominal_table():
    cfg = fj.load_preset("model-dsc-mismatch-v1")
    n = cfg.controller.nominal
    assert (n.M, n.K, n.J, n.B) == pytest.approx((0.3, 2.4, 0.0012, 0.72))
    assert cfg.plant == PAPER
    assert fj.load_preset("model-dsc-v1").controller.nominal is None


# ---------------------------------------------------------------------------
# flatness
# ---------------------------------------------------------------------------
def test_flatness_gains_match_python_control():
    import control  # a test dependency (make test installs it): no skip
    A, B = PAPER.linearize(0.0)
    Q, R = np.diag([400.0, 1.0, 0.0, 0.0]), np.array([[1.0]])
    K, _, _ = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(Flatness().gain_vector(PAPER), np.ravel(K), rtol=1e-6)
    # discrete design at 1 ms: python-control's dlqr on the ZOH model
    sysd = control.c2d(control.ss(A, B, np.eye(4), np.zeros((4, 1))), 1e-3, method="zoh")
    Kd, _, _ = control.dlqr(sysd.A, sysd.B, Q * 1e-3, R * 1e-3)
    np.testing.assert_allclose(lqr_gains(PAPER, (400, 1, 0, 0), 1.0, 1e-3), np.ravel(Kd), rtol=1e-6)
    # closed loop of the linearisation is stable, and the rotor-speed gain is far below the
    # ZOH bound B (1 + a)/(1 - a) = 2.06 at 1 ms
    assert np.linalg.eigvals(A - B @ K.reshape(1, 4)).real.max() < 0
    assert 0 < Flatness().gain_vector(PAPER)[3] < 0.1


@settings(max_examples=30, deadline=None)
@given(x=states, t=st.floats(0, 20))
def test_flatness_law_is_feedforward_plus_state_feedback(x, t):
    c = Flatness(gains=(1.0, 2.0, 3.0, 0.5), nominal=scaled(1.2))
    x = np.array(x)
    u = flatness_eval(c.record(PAPER), t, x, REF(t), np.zeros(0), np.zeros(1), True,
                      np.zeros(0), np.zeros(16))
    u_ff, q, q1, qm, qm1 = inverse_dynamics(scaled(1.2).record(), REF(t))
    expect = u_ff + np.dot([1.0, 2.0, 3.0, 0.5], np.array([q, q1, qm, qm1]) - x)
    assert u == pytest.approx(expect, rel=1e-12, abs=1e-12)


def test_flatness_from_the_reference_state_is_the_feedforward():
    """Started on the flat state without saturation, the feedback stays near zero."""
    r = paper_run(Flatness(), sat="none", x0_mode="reference")
    assert r.ok and r.metrics["max_abs_z1"] < 1e-4


def test_flatness_rejects_bad_gains():
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"controller": {"kind": "flatness", "gains": [1.0, 2.0]}})
    assert exc.value.field == "controller.gains"


@pytest.mark.parametrize("design_period", [0.0, 1e-3])
def test_the_lqr_design_is_stabilising_or_refused(design_period):
    """The designed gains stabilise the linearised plant (continuous: Re < 0; discrete: |z| < 1),
    and weights for which the Riccati solver returns non-stabilising gains without an error
    (q_weights[0] = 1e300 gave (0, 0, -500, 0), run 'ok' with rms 1.57 rad) are refused."""
    from scipy.linalg import expm

    A, B = PAPER.linearize(0.0)
    k = lqr_gains(PAPER, (400.0, 1.0, 0.0, 0.0), 1.0, design_period)
    if design_period == 0.0:
        assert np.max(np.linalg.eigvals(A - B @ k[None, :]).real) < 0.0
    else:
        E = expm(np.block([[A, B], [np.zeros((1, 5))]]) * design_period)
        assert np.max(np.abs(np.linalg.eigvals(E[:4, :4] - E[:4, 4:] @ k[None, :]))) < 1.0
    cfg = fj.load_preset("paper-tuned-v1", {"controller.kind": "flatness",
                                            "controller.q_weights": [1e300, 1.0, 1.0, 1.0],
                                            "controller.design_period": design_period})
    # (the discrete solver fails outright on these weights: "failed to find a finite solution")
    why = "do not stabilise" if design_period == 0.0 else "LQR design"
    with pytest.raises(ConfigError, match=why) as exc:
        fj.simulate(cfg)  # the gains are designed when the record is built, before the run
    assert exc.value.field == "controller.gains"


# ---------------------------------------------------------------------------
# linear DSC
# ---------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(x=states, xc=states, t=st.floats(0, 20))
def test_linear_dsc_is_the_proportional_cascade(x, xc, t):
    c = LinearDSC()
    x = np.array(x)
    xc6 = np.array([*xc[:3], 0.0, 0.0, 0.0])
    dxc, diag = np.zeros(6), np.zeros(16)
    u = linear_dsc_eval(c.record(PAPER), t, x, REF(t), xc6.copy(), np.zeros(3), True, dxc, diag)
    yd = REF(t)
    a1 = -c.k1 * (x[0] - yd[0]) + yd[1]          # (17)
    a2 = -c.k2 * (x[1] - xc6[0])                  # (28) with sigma1 = 0
    a3 = -c.k3 * (x[2] - xc6[1])                  # (43) with sigma2 = 0
    assert u == pytest.approx(-c.k4 * (x[3] - xc6[2]), rel=1e-12, abs=1e-12)   # (52)
    np.testing.assert_allclose(
        dxc, [(a1 - xc6[0]) / c.tau, (a2 - xc6[1]) / c.tau, (a3 - xc6[2]) / c.tau, 0, 0, 0],
        rtol=1e-12, atol=1e-9,
    )


def test_linear_dsc_initial_filters_follow_etabtc_rule():
    c = LinearDSC()
    p = c.record(PAPER)
    x = np.array([0.0, 0.0, 0.0, 0.0])
    xc = np.zeros(6)
    linear_dsc_init(p, 0.0, x, REF(0.0), xc, np.zeros(3))
    yd = REF(0.0)
    a1 = -c.k1 * (x[0] - yd[0]) + yd[1]
    a2 = -c.k2 * (x[1] - a1)
    a3 = -c.k3 * (x[2] - a2)
    np.testing.assert_allclose(xc, [a1, a2, a3, 0, 0, 0], rtol=1e-12)


# ---------------------------------------------------------------------------
# every baseline on the paper scenario, documented defaults
# ---------------------------------------------------------------------------
# (controller, bound on max |z1| over t in [5, 10] s) -- measured (docs/compare.md):
# model_dsc 2.5e-4, flatness 3.2e-6 (0.1 ms) / 3.2e-5 (1 ms), linear_dsc 0.062, pd 0.136
TRACKING = [
    (ModelDSC(), 5e-4),
    (Flatness(), 1e-4),
    (LinearDSC(), 0.08),
    (PDGravity(), 0.16),
]


@pytest.mark.parametrize("T_s", [1e-4, 1e-3])
@pytest.mark.parametrize("ctrl, bound", TRACKING, ids=[c.NAME for c, _ in TRACKING])
def test_baseline_tracks_paper_reference(ctrl, bound, T_s):
    r = paper_run(ctrl, T_s=T_s)
    assert r.ok
    assert r.metrics["max_abs_z1_tail"] < bound
    assert np.abs(r.x).max() < 10.0            # bounded plant states (rad, rad/s)
    assert np.abs(r.u).max() <= 2.2 + 1e-12
    if r.xc.size:
        assert np.abs(r.xc).max() < 1e3        # bounded filter states


def test_every_baseline_is_registered_with_its_kind():
    assert {"model_dsc", "flatness", "linear_dsc"} <= set(CONTROLLERS)
    assert sorted(CONTROLLERS[n].KIND for n in CONTROLLERS) == list(range(len(CONTROLLERS)))


@pytest.mark.parametrize(
    "kind, key, value",
    [("model_dsc", "tau", 0.0), ("model_dsc", "xing_delta", 1.0), ("linear_dsc", "k4", -1.0),
     ("linear_dsc", "filter_init", "rest"), ("flatness", "r_weight", 0.0),
     ("flatness", "q_weights", [1.0, -1.0, 0.0, 0.0])],
)
def test_bad_controller_parameters_name_the_key(kind, key, value):
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"controller": {"kind": kind, key: value}})
    assert exc.value.field.startswith(f"controller.{key}")


# ---------------------------------------------------------------------------
# Xing et al.'s modified control law
# ---------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(alpha=st.floats(-50, 50), z=st.floats(-5, 5), delta=st.floats(0, 0.9),
       m1=st.floats(1e-3, 1.0), eps=st.floats(1e-3, 1.0))
def test_xing_law_inequalities(alpha, z, delta, m1, eps):
    """``z w <= 0`` and ``z w / (1 + delta) <= -|z alpha| - |z| m1 + 2 * 0.2785 eps``."""
    w = xing_tanh_law(alpha, z, delta, m1, eps)
    assert z * w <= 1e-12
    assert z * w / (1 + delta) <= -abs(z * alpha) - abs(z) * m1 + 2 * 0.2785 * eps + 1e-9


def test_xing_option_with_the_relative_rule_tracks():
    base = Config(controller=LinearDSC(), trigger=RelativeThreshold(delta=0.1, m1=0.02),
                  sim=SimOptions(h=1e-4, sample_period=1e-3, t_end=10.0))
    plain = fj.simulate(base)
    xing = fj.simulate(replace(base, controller=LinearDSC(
        xing_tanh=True, xing_delta=0.1, xing_m1=0.03, xing_eps=0.01)))
    assert plain.ok and xing.ok
    # the recorded command is the modified law of the recorded (u_law, z4)
    names = xing.diag_names
    u_law, z4 = xing.diag[:, names.index("u_law")], xing.diag[:, names.index("z4")]
    expect = [xing_tanh_law(a, z, 0.1, 0.03, 0.01) for a, z in zip(u_law, z4, strict=True)]
    np.testing.assert_allclose(xing.u_hat, expect, rtol=1e-12, atol=1e-12)
    assert not np.allclose(plain.u_hat, xing.u_hat)
    assert xing.metrics["max_abs_z1_tail"] < 0.08
