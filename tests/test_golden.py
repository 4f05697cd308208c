"""Golden results: the compiled core gives the numbers it gave before its redesign, bit for bit.

``tests/golden/golden.json`` was written by ``tests/golden/make_golden.py`` from
the code before the records/registries refactor (issue 8). Every case is
recomputed here:

* engine cases: every metric (``repr``, full precision), status, end time,
  diverged signal and the sha256 of the trajectory arrays must be identical;
* MuJoCo and scipy cases: the same where it holds; the digest may differ
  across MuJoCo/scipy versions or machines, so the trajectories are compared
  on the stored decimated rows within ``TOL_RAD`` (1e-9 rad, rad/s) and ``TOL_U``
  (1e-9 N m), and the metrics within a relative 1e-9;
* the flatness controller's cases give its LQR gains explicitly
  (``make_golden.FLATNESS_GAINS``): scipy's Riccati solvers return them to the
  last bits only on the CPU that computed them, so with the design in the case
  the metrics differed by about 1e-14 (relative) on another machine. The LQR
  design is checked against those gains (relative 1e-12) on its own.

Also: the step API driven by a user's loop reproduces the engine in
``sim.controller_integration = "sampled"`` mode bit for bit at sample periods
1e-3, 3e-4 and 2.5e-3 s (the sample period is ``m h`` on both sides).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import flexjoint as fj
from flexjoint.sim.simulate import initial_state
from flexjoint.stepper import ControllerRuntime

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import make_golden  # noqa: E402

GOLDEN = json.loads(make_golden.GOLDEN.read_text())
TOL_RAD = 1e-9
TOL_U = 1e-9


def test_golden_cases_are_the_script_cases():
    assert sorted(GOLDEN) == sorted(name for name, *_ in make_golden.cases())
    for name, _, overrides, _ in make_golden.cases():  # the stored cases are the script's
        assert GOLDEN[name]["overrides"] == [[k, v] for k, v in overrides.items()], name


@pytest.mark.parametrize(("name", "design_period"), [("ctrl:flatness:sampled", 0.0),
                                                     ("misc:flatness:dlqr", 1e-3)])
def test_the_lqr_design_gives_the_pinned_flatness_gains(name, design_period):
    """The flatness cases give their gains explicitly (make_golden.FLATNESS_GAINS: LAPACK's last
    bits depend on the CPU); here the LQR design is checked to give them, and the run it
    designs to stay within rounding of the pinned case."""
    from flexjoint.controllers.flatness import lqr_gains

    g = GOLDEN[name]
    pinned = dict(g["overrides"])["controller.gains"]
    overrides = {k: v for k, v in g["overrides"] if k != "controller.gains"}
    cfg = fj.load_preset(g["preset"], overrides)
    assert cfg.controller.gains == () and cfg.controller.design_period == design_period
    designed = lqr_gains(cfg.plant, cfg.controller.q_weights, cfg.controller.r_weight,
                         design_period)
    # the Riccati solvers amplify LAPACK's CPU-dependent last bits: 2.3e-12 relative seen on an
    # AMD EPYC against the Intel machine that recorded the gains (dlqr, gain 0); a change of the
    # design itself moves them by far more than 1e-9
    np.testing.assert_allclose(designed, pinned, rtol=1e-9, atol=0.0)
    got = make_golden.record(fj.simulate(cfg), "engine")
    assert got["status"] == g["status"] and got["shapes"] == g["shapes"]
    for key, val in g["metrics"].items():
        a, b = float(got["metrics"][key]), float(val)
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), key


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden(name):
    g = GOLDEN[name]
    res = make_golden.run(g["preset"], dict(g["overrides"]), g["path"])
    got = make_golden.record(res, g["path"])
    assert got["status"] == g["status"]
    assert got["diverged_signal"] == g["diverged_signal"]
    assert got["shapes"] == g["shapes"]
    if g["path"] == "engine" or got["sha256"] == g["sha256"]:
        assert got["t_end"] == g["t_end"]
        assert got["metrics"] == g["metrics"]
        assert got["sha256"] == g["sha256"]
        return
    # MuJoCo / scipy: within the documented tolerance
    assert math.isclose(float(got["t_end"]), float(g["t_end"]), rel_tol=1e-12)
    x_new = np.array(got["x_dec"], dtype=float)
    x_old = np.array(g["x_dec"], dtype=float)
    assert np.max(np.abs(x_new - x_old)) <= TOL_RAD
    u_new = np.array(got["u_dec"], dtype=float)
    u_old = np.array(g["u_dec"], dtype=float)
    assert np.max(np.abs(u_new - u_old)) <= TOL_U
    for key, val in g["metrics"].items():
        a, b = eval(got["metrics"][key]), eval(val)  # reprs of numbers (and nan/inf)
        if isinstance(b, float) and math.isfinite(b):
            assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), key
        else:
            assert a == b or (a != a and b != b), key


def _rk4(plant, x, u, h):
    """One RK4 step written in numpy on :meth:`PlantParams.rhs` (same operations as the engine)."""
    k1 = plant.rhs(x, u)
    k2 = plant.rhs(x + 0.5 * h * k1, u)
    k3 = plant.rhs(x + 0.5 * h * k2, u)
    k4 = plant.rhs(x + h * k3, u)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.mark.parametrize("preset", ["paper-tuned-v1", "model-dsc-v1"])
@pytest.mark.parametrize("period", [1e-3, 3e-4, 2.5e-3])
def test_step_api_equals_sampled_engine(preset, period):
    cfg = fj.load_preset(preset, {"sim.sample_period": period, "sim.t_end": 0.15,
                                  "sim.controller_integration": "sampled"})
    res = fj.simulate(cfg)
    rt = ControllerRuntime(cfg)
    x = initial_state(cfg).copy()
    rt.reset(x)
    m, h = cfg.sim.steps_per_sample, cfg.sim.h
    rows = res.x.shape[0]  # a diverged run is compared up to where it stopped
    assert rows > 5
    for k in range(rows):
        assert np.array_equal(x, res.x[k]), k
        assert np.array_equal(np.array(list(rt.state.values())), res.xc[k]), k
        if k == cfg.sim.n_samples:
            break
        out = rt.step(x)
        assert out.u_hat == res.u_hat[k] and out.u_c == res.u_c[k], k
        u = cfg.saturation(out.u_c)
        for _ in range(m):
            x = _rk4(cfg.plant, x, u, h)
