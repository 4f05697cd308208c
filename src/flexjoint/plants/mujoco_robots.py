"""MuJoCo as the plant for the robots with several elastic joints (``plant.backend = "mujoco"``).

The model is :func:`flexjoint.robots.mjcf.to_mjcf` (link hinges nested as in
the chain, each rotor a hinge on the world, each spring a fixed tendon of
length ``theta_i - q_i`` and stiffness ``K_i``, link friction ``fv_i`` and
rotor damping ``B_i`` as joint damping, RK4 with ``timestep = h``, contacts
off). The closed loop is :func:`flexjoint.sim.loop.hybrid_loop` (the step API
samples the controller; MuJoCo takes ``m = T_s / h`` steps with the held,
saturated torques as the motors' controls), i.e. the semantics of
``sim.controller_integration = "sampled"`` whatever that option says.

Smooth Coulomb link friction (``plant.fc > 0``) has no MuJoCo counterpart
and is refused.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from ..robots.mjcf import to_mjcf
from .mujoco_state import MUJOCO_LOCK, clear_warnings, first_bad, warned

__all__ = ["RobotMujocoPlant", "build_robot_model", "simulate_mujoco_robot"]

def build_robot_model(plant: Any, h: float) -> Any:
    """Compile the robot plant component into a ``mujoco.MjModel`` (RK4, ``timestep = h``)."""
    import mujoco

    if any(v > 0.0 for v in plant.fc):
        raise ConfigError("plant.fc", "must be 0 with plant.backend = 'mujoco' (no smooth Coulomb friction "
                          "there); use backend = 'analytic'")
    with MUJOCO_LOCK:  # not while another thread has the single link's friction callback installed
        return mujoco.MjModel.from_xml_string(to_mjcf(plant.robot(), h))


class RobotMujocoPlant:
    """A MuJoCo robot as a back-end of :func:`flexjoint.sim.loop.hybrid_loop`.

    ``state()`` returns ``[q, q', theta, theta']`` (4 n); ``advance(u, k, rt)``
    sets the motors to ``u`` (n torques, N m) and takes ``m`` steps.
    """

    def __init__(self, model: Any, n: int, x0: np.ndarray, m: int, bound: float) -> None:
        import mujoco

        self.mj, self.model, self.n, self.m, self.bound = mujoco, model, n, m, bound
        self.d = mujoco.MjData(model)
        link = [model.joint(f"link{i + 1}") for i in range(n)]
        rotor = [model.joint(f"rotor{i + 1}") for i in range(n)]
        self.qpos = np.array([int(j.qposadr[0]) for j in link] + [int(j.qposadr[0]) for j in rotor])
        self.qvel = np.array([int(j.dofadr[0]) for j in link] + [int(j.dofadr[0]) for j in rotor])
        self.act = np.array([model.actuator(f"u{i + 1}").id for i in range(n)])
        x0 = np.asarray(x0, dtype=float)
        self.d.qpos[self.qpos[:n]] = x0[:n]
        self.d.qvel[self.qvel[:n]] = x0[n:2 * n]
        self.d.qpos[self.qpos[n:]] = x0[2 * n:3 * n]
        self.d.qvel[self.qvel[n:]] = x0[3 * n:]
        mujoco.mj_forward(model, self.d)

    def state(self) -> np.ndarray:
        """The plant state now (a fresh array)."""
        n, d = self.n, self.d
        return np.concatenate([d.qpos[self.qpos[:n]], d.qvel[self.qvel[:n]], d.qpos[self.qpos[n:]],
                               d.qvel[self.qvel[n:]]])

    def advance(self, u: Any, k: int, rt: Any) -> tuple[int, int]:
        """Hold ``u`` over sample ``k`` (``m`` steps); ``(signal, step)`` of a divergence, or ``(-1, -1)``."""
        mj, d = self.mj, self.d
        d.ctrl[self.act] = np.atleast_1d(np.asarray(u, dtype=float))
        xc = np.asarray(rt.xc, dtype=float)
        clear_warnings(self.mj, self.d)
        qpos, qvel, t_mj = d.qpos.copy(), d.qvel.copy(), d.time
        mj.mj_step(self.model, d, nstep=self.m)
        if not warned(self.mj, self.d) and first_bad(self.state(), xc, self.bound) < 0:
            return -1, -1
        # replay the sample step by step (deterministic) to find the first offending step
        d.qpos[:], d.qvel[:], d.time = qpos, qvel, t_mj
        clear_warnings(self.mj, self.d)
        for i in range(self.m):
            x_prev = self.state()
            mj.mj_step(self.model, d)
            if warned(self.mj, self.d):
                j = first_bad(x_prev, xc, self.bound)
                return (j if j >= 0 else int(np.argmax(np.abs(x_prev)))), i
            j = first_bad(self.state(), xc, self.bound)
            if j >= 0:
                return j, i
        return -1, -1


def simulate_mujoco_robot(cfg: Any, run_name: str | None = None) -> Any:
    """Run the closed loop of ``cfg`` (a robot plant kind) with MuJoCo as the plant."""
    from ..sim.loop import hybrid_loop
    from ..sim.simulate import initial_state, noise_matrix
    from ..stepper import ControllerRuntime

    sim = cfg.sim
    model = build_robot_model(cfg.plant, sim.h)
    x0 = initial_state(cfg)
    rt = ControllerRuntime(cfg)
    backend = RobotMujocoPlant(model, cfg.plant.n_joints, x0, sim.steps_per_sample, sim.divergence_bound)
    res = hybrid_loop(cfg, backend, rt, x0 + noise_matrix(cfg)[0], advance=True, run_name=run_name)
    res.info["backend"] = "mujoco"
    return res
