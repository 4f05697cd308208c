"""Record the golden results of the compiled core: metrics and trajectory digests.

Run from the repository root (it overwrites ``tests/golden/golden.json``)::

    PYTHONPATH=src python tests/golden/make_golden.py

For every case of :func:`cases` (every preset on a short horizon, and a fixed
list of option combinations on 2 s: every controller kind, every trigger
kind, each ETABTC option value, sampled and joint integration, the MuJoCo
backend and the scipy reference path) it stores

* every metric, as ``repr`` of the value (full precision);
* the status, the end time and the diverged signal;
* the sha256 of the trajectory arrays ``x, xc, yd, u_hat, u_c, u, cause, diag``
  (their raw bytes, in that order), and their shapes;
* for the MuJoCo and scipy cases, which are not guaranteed bit-identical
  across library versions and machines, also a decimated trajectory
  (every 100th row of ``x`` and ``u``) compared within a tolerance.

``tests/test_golden.py`` recomputes every case and compares.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

import flexjoint as fj

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden.json"
ARRAYS = ("x", "xc", "yd", "u_hat", "u_c", "u", "cause", "diag")
#: Rows kept from the trajectories of the backends compared within a tolerance.
DECIMATE = 100

#: The flatness controller's LQR gains ``K_x`` on paper-tuned-v1's plant (continuous design, and
#: discrete at 1 ms), given explicitly in its cases. LAPACK (scipy's Riccati solvers, OpenBLAS
#: kernels chosen per CPU) gives them to the last bits only on the machine that computed them:
#: the first records, made with the LQR design on one machine, differed on another by about
#: 1e-14 (relative) in the metrics. With the gains given, a case tests the engine bit for bit on
#: any machine; tests/test_golden.py checks that the LQR design still gives these gains
#: (relative 1e-12). Recorded with the pre-refactor code, 178fe20 (as the other cases).
FLATNESS_GAINS = {
    "lqr": [6.386203636326478, 4.755607084798055, 5.084629249279373, 0.008415366750839752],
    "dlqr": [6.325577970687576, 4.738813543338009, 5.073852218177018, 0.008397679111811931],
}

# A short ETABTC scenario at a 1 ms sample on which the option combinations run.
_BASE = "paper-tuned-v1"
T = {"sim.t_end": 2.0}


def cases() -> list[tuple[str, str, dict, str]]:
    """``(name, preset, overrides, path)``; path is ``engine``, ``mujoco`` or ``scipy``."""
    out: list[tuple[str, str, dict, str]] = []
    # every single-link preset, 3 s (long enough for events, divergence of paper-v1 is later);
    # the robots' presets came after this data was recorded (tests/test_multijoint_*.py)
    for p in fj.list_presets():
        if fj.load_preset(p).plant.n_joints != 1:
            continue
        out.append((f"preset:{p}", p, {"sim.t_end": 3.0}, "engine"))
    # every controller kind (each with its own defaults), periodic and mixed trigger
    for c in ("etabtc", "feedforward", "pd_gravity", "model_dsc", "flatness", "linear_dsc"):
        for integ in ("joint", "sampled"):
            o = {**T, "controller.kind": c, "sim.controller_integration": integ}
            if c == "flatness":
                o["controller.gains"] = FLATNESS_GAINS["lqr"]
            out.append((f"ctrl:{c}:{integ}", _BASE, o, "engine"))
    # every trigger kind and its options, on the base controller
    trig = [
        {"trigger.kind": "periodic"},
        {"trigger.kind": "periodic", "trigger.every": 3},
        {"trigger.kind": "mixed"},
        {"trigger.kind": "mixed", "trigger.integral_reset": "event"},
        {"trigger.kind": "mixed", "trigger.compare": "applied"},
        {"trigger.kind": "mixed", "trigger.external_mode": "rising", "trigger.min_inter_event": 0.003},
        {"trigger.kind": "fixed", "trigger.m": 0.05},
        {"trigger.kind": "fixed", "trigger.compare": "applied", "trigger.min_inter_event": 0.002},
        {"trigger.kind": "relative"},
        {"trigger.kind": "relative", "trigger.compare": "applied"},
        {"trigger.kind": "switching"},
        {"trigger.kind": "switching", "trigger.compare": "applied", "trigger.D": 0.5},
        {"trigger.kind": "send_on_delta"},
        {"trigger.kind": "send_on_delta", "trigger.compare": "applied"},
    ]
    for i, o in enumerate(trig):
        out.append((f"trig:{i}:{o['trigger.kind']}", _BASE, {**T, **o}, "engine"))
    # each ETABTC option value, in both integration modes
    opts = [
        ("controller.rho2_law", "printed"), ("controller.rho2_law", "consistent"),
        ("controller.filter_init", "alpha"), ("controller.filter_init", "state"),
        ("controller.filter_init", "zero"),
        ("controller.theta_convention", "chi_minus_alpha"),
        ("controller.theta_convention", "alpha_minus_chi"),
        ("controller.algebraic_loop", "lagged"), ("controller.algebraic_loop", "omit"),
        ("controller.algebraic_loop", "solve"),
        ("controller.rbf2_layout", "grid"), ("controller.rbf2_layout", "halton"),
        ("controller.rbf4_layout", "halton"),
        ("controller.xing_tanh", True),
        ("controller.tau2", 0.05),
    ]
    for key, val in opts:
        for integ in ("joint", "sampled"):
            out.append((f"opt:{key}={val}:{integ}", _BASE,
                        {**T, key: val, "sim.controller_integration": integ}, "engine"))
    # Xing's law on the DSC baselines, saturations, references, noise, x0, paper-eq2
    misc = [
        ("xing:model_dsc", {"controller.kind": "model_dsc", "controller.xing_tanh": True}),
        ("xing:linear_dsc", {"controller.kind": "linear_dsc", "controller.xing_tanh": True}),
        ("sat:erf", {"saturation.kind": "erf"}),
        ("sat:none", {"saturation.kind": "none"}),
        ("ref:smooth_step", {"reference.kind": "smooth_step", "reference.t_start": 0.5,
                             "reference.duration": 1.0}),
        ("noise", {"noise.std": [1e-3, 1e-2, 1e-3, 1e-2], "sim.seed": 7}),
        ("x0", {"sim.x0": [0.1, 0.0, 0.0, 0.0]}),
        ("x0:reference", {"sim.x0_mode": "reference"}),
        ("friction:viscous", {"plant.friction.kind": "viscous", "plant.friction.viscous": 0.05}),
        ("friction:coulomb", {"plant.friction.kind": "coulomb_viscous", "plant.friction.coulomb": 0.05}),
        ("friction:none", {"plant.friction.kind": "none"}),
        ("spring:paper-eq2", {"plant.spring_sign": "paper-eq2", "sim.t_end": 0.5}),
        ("ts:3e-4", {"sim.sample_period": 3e-4, "sim.t_end": 0.9}),
        ("ts:2.5e-3", {"sim.sample_period": 2.5e-3}),
        ("ts:1e-4", {"sim.sample_period": 1e-4, "sim.t_end": 1.0}),
        ("k4-300:joint", {"controller.k4": 300.0, "sim.controller_integration": "joint"}),
        ("pd:link", {"controller.kind": "pd_gravity", "controller.error_on": "link"}),
        ("flatness:dlqr", {"controller.kind": "flatness", "controller.design_period": 1e-3,
                           "controller.gains": FLATNESS_GAINS["dlqr"]}),
        ("ff:nominal", {"controller.kind": "feedforward", "controller.nominal.M": 0.3}),
    ]
    for name, o in misc:
        out.append((f"misc:{name}", _BASE, {**T, **o}, "engine"))
    # the other back-ends (2 s)
    for name, o in [
        ("mujoco:etabtc", {}),
        ("mujoco:pd", {"controller.kind": "pd_gravity"}),
        ("mujoco:noise", {"noise.std": [1e-3, 1e-2, 1e-3, 1e-2]}),
    ]:
        out.append((name, _BASE, {**T, "plant.backend": "mujoco", **o}, "mujoco"))
    for name, o in [
        ("scipy:sampled", {"sim.t_end": 0.5}),
        ("scipy:joint", {"sim.t_end": 0.2, "sim.controller_integration": "joint"}),
        ("scipy:pd", {"sim.t_end": 0.5, "controller.kind": "pd_gravity"}),
    ]:
        out.append((name, _BASE, {**T, **o}, "scipy"))
    return out


def run(preset: str, overrides: dict, path: str) -> fj.SimResult:
    """Run one case."""
    cfg = fj.load_preset(preset, overrides)
    if path == "scipy":
        from flexjoint.sim.scipy_reference import simulate_reference

        return simulate_reference(cfg)
    return fj.simulate(cfg)


def digest(res: fj.SimResult) -> str:
    """sha256 over the raw bytes of the trajectory arrays, in :data:`ARRAYS` order."""
    h = hashlib.sha256()
    for name in ARRAYS:
        a = np.ascontiguousarray(getattr(res, name))
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def record(res: fj.SimResult, path: str) -> dict:
    """What is stored for one case."""
    out = {
        "status": res.status,
        "t_end": repr(float(res.t_end)),
        "diverged_signal": res.diverged_signal,
        "metrics": {k: repr(v) for k, v in sorted(res.metrics.items())},
        "shapes": {n: list(np.shape(getattr(res, n))) for n in ARRAYS},
        "sha256": digest(res),
    }
    if path != "engine":
        out["x_dec"] = [[repr(float(v)) for v in row] for row in res.x[::DECIMATE]]
        out["u_dec"] = [repr(float(v)) for v in res.u[::DECIMATE]]
    return out


def main() -> None:
    data = {}
    for name, preset, overrides, path in cases():
        res = run(preset, overrides, path)
        # overrides as [key, value] pairs: their order matters (a new kind clears its section)
        data[name] = {"preset": preset, "overrides": [[k, v] for k, v in overrides.items()],
                      "path": path, **record(res, path)}
        print(f"{name:55s} {res.status:8s} {res.metrics.get('rms_z1')!r}", file=sys.stderr)
    tmp = GOLDEN.with_suffix(".tmp")
    tmp.write_text(json.dumps(dict(sorted(data.items())), indent=1) + "\n")
    tmp.replace(GOLDEN)


if __name__ == "__main__":
    main()
