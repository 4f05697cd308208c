"""MuJoCo as the plant: an independent physics implementation of the FJR (docs/paper-notes.md, section 2.1).

The model (:func:`build_model`, MJCF built as a string):

* ``link``: a hinge ``q`` about the y axis carrying a point mass ``M`` at
  distance ``L`` below the joint at ``q = 0`` (height ``-L cos q``), so
  gravity ``g`` gives the torque ``-M g L sin q`` of (1);
* ``rotor``: a hinge ``q_m`` about the same axis, inertia ``J`` about it
  (centre of mass on the axis: no gravity torque), joint damping ``B`` (2);
* ``spring``: a fixed tendon of length ``q_m - q``, stiffness ``K`` and
  spring length 0: it applies ``K (q_m - q)`` to the link and
  ``-K (q_m - q)`` to the rotor, the physical sign of (2) (docs/paper-notes.md, section 2.1);
  MuJoCo cannot express the paper's misprinted ``paper-eq2`` sign;
* link friction ``F(q')`` from :func:`flexjoint.plant.friction_force`,
  subtracted from the link's generalized force, and the input torque ``u``
  as ``qfrc_applied`` on the rotor;
* integrator RK4 with ``timestep = h``, contacts off.

The point mass needs a (tiny) rotational inertia for MuJoCo to accept the
body: ``1e-12 M L^2`` about each axis, a relative change of the link inertia
of 1e-12.

How friction enters is the option ``friction_eval``:

``"stage"`` (default)
    Added to ``qfrc_passive`` by a MuJoCo passive-force callback, so it is
    evaluated at every RK4 stage, exactly as the compiled engine does. The
    callback is process-wide in MuJoCo; flexjoint installs it only inside
    :func:`friction_callback` (which :func:`open_loop` and
    :func:`simulate_mujoco` use around their stepping loops), chains any
    callback already installed, and acts only on models built here with
    this option (tagged by the custom numeric ``fj_friction``). Stepping
    such a model yourself needs ``with friction_callback(): ...``; no model
    can be compiled while it is installed (a limit of MuJoCo's Python
    bindings).
``"step"``
    Written into ``qfrc_applied`` before each step from the velocity at the
    start of the step (held over the step: a first-order error in ``h``),
    with no global callback.

:func:`simulate_mujoco` runs the closed loop of :func:`flexjoint.sim.loop.hybrid_loop`
through the step API (:class:`flexjoint.stepper.ControllerRuntime`), i.e.
with the semantics of ``sim.controller_integration = "sampled"`` whatever
that option says.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..config import Config
from ..errors import ConfigError, check_choice, check_positive
from ..plant import PlantParams, friction_force
from ..registry import register_backend
from ..robots.plants import RobotPlant
from ..sim.loop import hybrid_loop
from ..sim.simulate import initial_state, noise_matrix
from ..stepper import ControllerRuntime
from .mujoco_state import MUJOCO_LOCK, clear_warnings, first_bad, warned

__all__ = [
    "build_model",
    "model_xml",
    "open_loop",
    "simulate_mujoco",
    "mujoco_plant",
    "friction_callback",
    "FRICTION_EVAL",
]

FRICTION_EVAL = ("stage", "step")
#: Rotational inertia of the point mass, relative to ``M L^2`` (MuJoCo needs > 0).
POINT_INERTIA_REL = 1e-12
#: MuJoCo refuses a moving body whose mass or inertia is below its ``mjMINVAL`` (1e-15).
MJ_MINVAL = 1e-15
#: Floor of the point mass's inertia (so that a small link is not refused), kg m^2.
POINT_INERTIA_MIN = 10 * MJ_MINVAL
#: Smallest link inertia ``M L^2`` accepted: there the floor is at most 1e-6 of it, kg m^2.
LINK_INERTIA_MIN = 1e6 * POINT_INERTIA_MIN

_MJCF = """<mujoco model="flexjoint_fjr">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{h}" integrator="RK4" gravity="0 0 {minus_g}">
    <flag contact="disable"/>
  </option>
  <custom>
    <!-- friction model of flexjoint.plant.friction_force: kind c viscous coulomb eps stage -->
    <numeric name="fj_friction" data="{fkind} {fc} {fv} {fcoul} {feps} {stage}"/>
  </custom>
  <worldbody>
    <!-- (1): link, point mass M at distance L, hanging down at q = 0 -->
    <body name="link">
      <joint name="q" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 {minus_L}" mass="{M}" diaginertia="{Ip} {Ip} {Ip}"/>
    </body>
    <!-- (2): rotor, inertia J about its axis, viscous damping B -->
    <body name="rotor">
      <joint name="q_m" type="hinge" axis="0 1 0" damping="{B}"/>
      <inertial pos="0 0 0" mass="1" diaginertia="{J} {J} {J}"/>
    </body>
  </worldbody>
  <tendon>
    <!-- joint spring K (q_m - q): tendon length q_m - q, rest length 0 -->
    <fixed name="spring" stiffness="{K}" springlength="0">
      <joint joint="q_m" coef="1"/>
      <joint joint="q" coef="-1"/>
    </fixed>
  </tendon>
</mujoco>
"""

# dof indices in the model (joint order of the MJCF)
_LINK, _ROTOR = 0, 1


def _mujoco() -> Any:
    """Import :mod:`mujoco` or raise a :class:`ConfigError` saying how to install it."""
    try:
        import mujoco
    except ImportError:  # pragma: no cover - depends on the environment
        raise ConfigError(
            "plant.backend",
            "backend 'mujoco' needs the mujoco package (pip install 'flexjoint[mujoco]'); "
            "use backend = 'analytic' otherwise",
        ) from None
    return mujoco


def _check_plant(plant: PlantParams) -> None:
    if not isinstance(plant, PlantParams):
        raise ConfigError("plant", f"needs PlantParams (got {type(plant).__name__})")
    if plant.spring_sign != "physical":
        raise ConfigError(
            "plant.spring_sign",
            "the MuJoCo backend models the physical spring only; allowed: 'physical' "
            f"(got {plant.spring_sign!r})",
        )
    # M L^2: blame the input contributing more orders of magnitude (as PlantParams does)
    ml2_key = "plant.L" if abs(2.0 * math.log10(plant.L)) >= abs(math.log10(plant.M)) else "plant.M"
    for key, value, low, what in (
        ("plant.M", plant.M, POINT_INERTIA_MIN, "kg"),
        ("plant.J", plant.J, POINT_INERTIA_MIN, "kg m^2"),
        (ml2_key, plant.M * plant.L * plant.L, LINK_INERTIA_MIN, "kg m^2 for M L^2"),
    ):
        if not value >= low:
            raise ConfigError(
                key, f"the MuJoCo backend needs >= {low:g} {what} (MuJoCo's smallest mass and inertia; "
                f"got {value:g}); use backend = 'analytic' for so small a plant",
            )


def model_xml(plant: PlantParams, h: float, *, friction_eval: str = "stage") -> str:
    """The MJCF text of the plant (see the module docstring).

    Parameters
    ----------
    plant : PlantParams
        Physical parameters (``spring_sign`` must be ``"physical"``).
    h : float
        Integration step (MuJoCo ``timestep``), s (> 0).
    friction_eval : {"stage", "step"}
        How link friction is applied (module docstring).
    """
    _check_plant(plant)
    h = check_positive("sim.h", h)
    check_choice("friction_eval", friction_eval, FRICTION_EVAL)
    f = plant.friction
    r = repr  # shortest round-trip decimal of each float: MuJoCo reads them exactly
    return _MJCF.format(
        h=r(h),
        minus_g=r(-plant.g),
        minus_L=r(-plant.L),
        M=r(plant.M),
        Ip=r(max(POINT_INERTIA_REL * plant.M * plant.L * plant.L, POINT_INERTIA_MIN)),
        J=r(plant.J),
        B=r(plant.B),
        K=r(plant.K),
        fkind=f.code,
        fc=r(f.c),
        fv=r(f.viscous),
        fcoul=r(f.coulomb),
        feps=r(f.eps),
        stage=1 if friction_eval == "stage" else 0,
    )


def build_model(plant: PlantParams, h: float, *, friction_eval: str = "stage") -> Any:
    """Compile the plant into a ``mujoco.MjModel`` (RK4, ``timestep = h``).

    Parameters
    ----------
    plant : PlantParams
        Physical parameters (``spring_sign`` must be ``"physical"``).
    h : float
        Integration step, s (> 0).
    friction_eval : {"stage", "step"}
        How link friction is applied (module docstring). With ``"stage"``,
        step the model inside :func:`friction_callback`.

    Returns
    -------
    mujoco.MjModel
        Two dofs: ``0`` the link ``q``, ``1`` the rotor ``q_m``.
    """
    mj = _mujoco()
    with MUJOCO_LOCK:  # not while another thread has the friction callback installed
        return mj.MjModel.from_xml_string(model_xml(plant, h, friction_eval=friction_eval))


# ---------------------------------------------------------------------------
# friction: passive-force callback (every RK4 stage) or held over the step
# ---------------------------------------------------------------------------
_cb_depth = 0
_cb_prev: Callable[[Any, Any], None] | None = None


def _friction_params(m: Any) -> tuple | None:
    """``(kind, c, viscous, coulomb, eps)`` of a flexjoint model with stage friction, else None."""
    try:
        fp = m.numeric("fj_friction").data
    except KeyError:
        return None
    if fp.shape[0] < 6 or fp[5] != 1.0:
        return None
    return int(fp[0]), float(fp[1]), float(fp[2]), float(fp[3]), float(fp[4])


# one-entry cache of the last model seen by the callback (holding the object keeps its id unique)
_cb_cache: tuple[Any, Any] = (None, None)


def _passive_friction(m: Any, d: Any) -> None:
    """MuJoCo ``mjcb_passive``: subtract ``F(q')`` on the link of flexjoint models."""
    global _cb_cache
    prev = _cb_prev
    if prev is not None:
        prev(m, d)
    cache = _cb_cache  # read and replaced as one tuple: safe across threads
    if cache[0] is m:
        fp = cache[1]
    else:
        fp = _friction_params(m)
        _cb_cache = (m, fp)
    if fp is not None:
        d.qfrc_passive[_LINK] -= friction_force(fp[0], fp[1], fp[2], fp[3], fp[4], d.qvel[_LINK])


@contextlib.contextmanager
def friction_callback() -> Iterator[None]:
    """Install flexjoint's passive-force callback for the duration of the block.

    Needed to step a model built with ``friction_eval="stage"``. Re-entrant and
    thread-safe (a depth count); an already installed callback is chained and
    restored at the end. Models without flexjoint's tag are left alone.

    MuJoCo's Python bindings cannot compile a model (``MjModel.from_xml_*``)
    while a Python passive callback is installed, so build models before
    entering the block (as :func:`open_loop` and :func:`simulate_mujoco` do).
    The block holds :data:`flexjoint.plants.mujoco_state.MUJOCO_LOCK`, which flexjoint's model builders
    take too: another thread's :func:`build_model` waits for the block's end
    (so single-link MuJoCo runs on threads take turns), and so must not be
    waited for inside the block; exit the block on the thread that entered
    it. Models compiled by other code in other threads meanwhile still fail
    (use ``friction_eval="step"`` there).
    """
    global _cb_depth, _cb_prev, _cb_cache
    mj = _mujoco()
    with MUJOCO_LOCK:  # for the whole block: no model is compiled by flexjoint meanwhile
        if _cb_depth == 0:
            current = mj.get_mjcb_passive()
            _cb_prev = None if current is _passive_friction else current
            mj.set_mjcb_passive(_passive_friction)
        _cb_depth += 1
        try:
            yield
        finally:
            _cb_depth -= 1
            if _cb_depth == 0:
                mj.set_mjcb_passive(_cb_prev)
                _cb_prev = None
                _cb_cache = (None, None)


def _step_friction(plant: PlantParams, d: Any) -> None:
    f = plant.friction
    d.qfrc_applied[_LINK] = -friction_force(f.code, f.c, f.viscous, f.coulomb, f.eps, d.qvel[_LINK])


def _set_state(d: Any, x: np.ndarray) -> None:
    d.qpos[_LINK], d.qvel[_LINK], d.qpos[_ROTOR], d.qvel[_ROTOR] = x[0], x[1], x[2], x[3]


def _get_state(d: Any, out: np.ndarray) -> None:
    out[0], out[1], out[2], out[3] = d.qpos[_LINK], d.qvel[_LINK], d.qpos[_ROTOR], d.qvel[_ROTOR]


def _check_x0(x0: Any) -> np.ndarray:
    x = np.asarray(x0, dtype=float)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise ConfigError("x0", f"needs 4 finite values [q, q_dot, q_m, q_m_dot] (got {x0!r})")
    return x


# ---------------------------------------------------------------------------
# open loop
# ---------------------------------------------------------------------------
def open_loop(
    plant: PlantParams,
    u: Callable[[float], float] | np.ndarray,
    x0: Any,
    h: float,
    t_end: float,
    *,
    friction_eval: str = "stage",
) -> tuple[np.ndarray, np.ndarray]:
    """Drive the MuJoCo plant open loop with a torque held over each step.

    Parameters
    ----------
    plant : PlantParams
        Physical parameters.
    u : callable or array_like
        Input torque, N m: ``u(t)`` evaluated at ``t_k = k h`` and held over
        ``[t_k, t_k + h)``, or an array of the ``n = round(t_end / h)`` held
        values (``n + 1`` accepted, the last one ignored).
    x0 : array_like, shape (4,)
        Initial state ``[q, q', q_m, q_m']``, rad and rad/s.
    h : float
        Step, s (> 0).
    t_end : float
        Horizon, s; a whole multiple of ``h``.
    friction_eval : {"stage", "step"}
        How link friction is applied (module docstring).

    Returns
    -------
    t : ndarray, shape (n + 1,)
        Times ``k h``, s.
    x : ndarray, shape (n + 1, 4)
        States ``[q, q', q_m, q_m']`` at those times.
    """
    mj = _mujoco()
    h = check_positive("h", h)
    t_end = check_positive("t_end", t_end)
    n = int(round(t_end / h))
    if n < 1 or abs(n * h - t_end) > 1e-9 * t_end:
        raise ConfigError("t_end", f"must be a whole multiple of h={h:g} (got {t_end:g})")
    if callable(u):
        u_of_t = u
        useq = None
    else:
        useq = np.asarray(u, dtype=float)
        if useq.ndim != 1 or useq.shape[0] not in (n, n + 1):
            raise ConfigError("u", f"needs {n} (or {n + 1}) values, one per step (got shape {useq.shape})")
    x0 = _check_x0(x0)
    model = build_model(plant, h, friction_eval=friction_eval)
    d = mj.MjData(model)
    _set_state(d, x0)
    out = np.zeros((n + 1, 4))
    out[0] = x0
    stage = friction_eval == "stage"
    ctx = friction_callback() if stage else contextlib.nullcontext()
    with ctx:
        for k in range(n):
            d.qfrc_applied[_ROTOR] = useq[k] if useq is not None else float(u_of_t(k * h))
            if not stage:
                _step_friction(plant, d)
            mj.mj_step(model, d)
            _get_state(d, out[k + 1])
    return np.arange(n + 1) * h, out


# ---------------------------------------------------------------------------
# closed loop through the step API
# ---------------------------------------------------------------------------
class _MujocoPlant:
    """MuJoCo as a back-end of :func:`flexjoint.sim.loop.hybrid_loop`."""

    def __init__(self, mj: Any, model: Any, plant: PlantParams, x0: np.ndarray, m: int, stage: bool,
                 bound: float) -> None:
        self.mj, self.model, self.plant, self.m, self.stage, self.bound = mj, model, plant, m, stage, bound
        self.d = mj.MjData(model)
        _set_state(self.d, x0)
        self.x = np.zeros(4)

    def state(self) -> np.ndarray:
        x = np.zeros(4)
        _get_state(self.d, x)
        return x

    def advance(self, u: float, k: int, rt: Any) -> tuple[int, int]:
        return _advance(self.mj, self.model, self.d, self.plant, self.m, self.stage, u, rt.xc, self.bound,
                        self.x)


def mujoco_plant(cfg: Config, *,
                 friction_eval: str = "stage") -> tuple[Any, contextlib.AbstractContextManager]:
    """MuJoCo as a :class:`flexjoint.sim.loop.PlantBackend` of ``cfg``, and the context to step it in.

    The model is built (and the state set to the scenario's initial state) before the
    context (the friction callback of ``"stage"``) is entered; step the back-end only
    inside it. Used by :func:`simulate_mujoco` and by ``flexjoint hil``.
    """
    mj = _mujoco()
    sim = cfg.sim
    model = build_model(cfg.plant, sim.h, friction_eval=friction_eval)
    stage = friction_eval == "stage"
    backend = _MujocoPlant(mj, model, cfg.plant, initial_state(cfg), sim.steps_per_sample, stage,
                           sim.divergence_bound)
    return backend, (friction_callback() if stage else contextlib.nullcontext())


def simulate_mujoco(cfg: Config, run_name: str | None = None, *, friction_eval: str = "stage"):
    """Run the closed loop of ``cfg`` with MuJoCo as the plant.

    The hybrid loop of :func:`flexjoint.sim.loop.hybrid_loop`: one step-API
    sample per controller sample (measurement ``x + n_k`` with the noise of
    :func:`flexjoint.sim.simulate.noise_matrix`), then ``m = T_s / h``
    MuJoCo RK4 steps with the held, saturated command. After every step the
    plant state and the controller states are checked as in the engine: a
    non-finite value or one above ``sim.divergence_bound`` (or a MuJoCo
    bad-state warning, after which MuJoCo resets its state) ends the run
    with status ``"diverged"``, the time and the signal, keeping the rows
    recorded so far.

    Parameters
    ----------
    cfg : Config
        Scenario; ``cfg.plant.spring_sign`` must be ``"physical"``. The
        controller states advance once per sample (``"sampled"`` semantics)
        whatever ``sim.controller_integration`` says.
    run_name : str, optional
        Name of the run in ``metrics.json``.
    friction_eval : {"stage", "step"}
        How link friction is applied (module docstring).

    Returns
    -------
    SimResult
        Built by :func:`flexjoint.sim.simulate.build_result`, so its metrics
        are those of the analytic backend.
    """
    if not isinstance(cfg, Config):
        raise ConfigError("config", f"simulate_mujoco needs a Config (got {type(cfg).__name__})")
    if isinstance(cfg.plant, RobotPlant):  # several joints: flexjoint.plants.mujoco_robots
        from .mujoco_robots import simulate_mujoco_robot

        return simulate_mujoco_robot(cfg, run_name=run_name)
    backend, ctx = mujoco_plant(cfg, friction_eval=friction_eval)
    x0 = initial_state(cfg)
    rt = ControllerRuntime(cfg)
    with ctx:
        res = hybrid_loop(cfg, backend, rt, x0 + noise_matrix(cfg)[0], advance=True, run_name=run_name)
    res.info["backend"] = "mujoco"
    res.info["friction_eval"] = friction_eval
    return res


def _advance(mj, model, d, plant, m, stage, u, xc, bound, x) -> tuple[int, int]:
    """Take the ``m`` steps of one sample; return ``(signal, step)`` of a divergence or (-1, -1).

    With the friction callback the ``m`` steps run in one ``mj_step`` call
    and are checked at the end; if that fails, the sample is replayed from
    its saved start step by step (deterministic) to find the first
    offending step, as the engine reports it.
    """
    d.qfrc_applied[_ROTOR] = u
    # A reset by MuJoCo sets its counters back to 1, so a counter compared with its value
    # before the sample can miss it: clear them and test for any count instead.
    clear_warnings(mj, d)
    if stage:
        qpos, qvel, t_mj = d.qpos.copy(), d.qvel.copy(), d.time
        mj.mj_step(model, d, nstep=m)
        _get_state(d, x)
        if not warned(mj, d) and first_bad(x, xc, bound) < 0:
            return -1, -1
        d.qpos[:], d.qvel[:], d.time = qpos, qvel, t_mj  # replay the sample step by step
        d.qfrc_applied[_ROTOR] = u
        clear_warnings(mj, d)
    x_prev = np.zeros(4)
    for i in range(m):
        _get_state(d, x_prev)
        if not stage:
            _step_friction(plant, d)
        mj.mj_step(model, d)
        _get_state(d, x)
        if warned(mj, d):
            # MuJoCo found a bad state and reset itself: report the signal before the reset
            j = first_bad(x_prev, xc, bound)
            return (j if j >= 0 else int(np.argmax(np.abs(x_prev)))), i
        j = first_bad(x, xc, bound)
        if j >= 0:
            return j, i
    return -1, -1


register_backend("mujoco", simulate_mujoco)
