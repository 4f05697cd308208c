"""Feasibility and time scales of a scenario: can this plant follow this reference?

:func:`check` answers, for a scenario's plant, reference and actuator, before
anything is simulated:

* the exact inverse-dynamics torque along ``y_d`` (the plant is flat in ``q``:
  :func:`flexjoint.plant.inverse_dynamics`), its peak against ``u_max`` and
  the margin ``1 - peak/u_max``; a reference whose peak torque reaches
  ``u_max`` cannot be followed by any controller;
* the peak link speed ``max |y_d'|`` and rotor speed ``max |q_m'|`` along it;
* the plant's time scales: the spring natural frequency ``sqrt(K/(M L^2))``
  (rad/s), the locked-link rotor frequency ``sqrt(K/J)``, the flexible mode
  ``sqrt(K/J + (K + M g L)/(M L^2))`` of the free plant, and the rotor time
  constant ``J/B`` (s);
* the RK4 stability limit on ``sim.h``: the simulator holds ``u`` over each
  step, so RK4 integrates the open-loop plant; linearised about the
  hanging/upright rest state ``q = 0`` (where the restoring stiffness
  ``K + M g L`` is largest) its eigenvalues ``lambda_i`` give the largest
  ``h`` with ``|R(h lambda_i)| <= 1`` for all ``i``, ``R(z) = 1 + z + z^2/2 +
  z^3/6 + z^4/24`` (the RK4 stability function). On the negative real axis
  that is ``|h lambda| <= 2.785``, on the imaginary axis ``2.828``; other
  directions are found by bisection on ``|R|``.

The torque is evaluated on the controller-sample grid ``t = k T_s`` over the
horizon (at least 20 000 points, whichever is finer).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from ._numba_cache import entry_point
from .config import Config
from .errors import ConfigError
from .plant import PlantParams, inverse_dynamics
from .registry import ref_eval

__all__ = [
    "FeasibilityReport",
    "check",
    "inverse_dynamics_along",
    "rk4_stability_radius",
    "rk4_step_limit",
    "RK4_REAL_LIMIT",
    "RK4_IMAG_LIMIT",
]

#: Where the RK4 stability region crosses the negative real axis, ``h |lambda|``.
RK4_REAL_LIMIT = 2.785293563405282
#: Where it crosses the imaginary axis, ``sqrt(8)``.
RK4_IMAG_LIMIT = math.sqrt(8.0)

_MIN_POINTS = 20_000


def _rk4_gain(z: complex) -> float:
    """``|R(z)|`` of the classical RK4 method."""
    return abs(1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0)


def rk4_stability_radius(angle: float) -> float:
    """Distance from 0 to the RK4 stability boundary along ``exp(i angle)``.

    Parameters
    ----------
    angle : float
        Direction in the complex plane, rad; ``pi`` is the negative real axis,
        ``pi/2`` the imaginary axis. Right half-plane directions (``|angle| <
        pi/2``) have radius 0 except on the boundary (RK4 is not A-stable
        there either: it amplifies growing modes, which is correct).

    Returns
    -------
    float
        ``r`` such that ``|R(r e^{i angle})| = 1`` at the first crossing from
        inside (``|R| < 1`` just beyond 0 for left half-plane directions).
    """
    d = complex(math.cos(angle), math.sin(angle))
    if d.real > 1e-12:
        return 0.0
    # |R| < 1 just off the origin for Re d < 0; on the imaginary axis |R| <= 1 up to sqrt(8).
    step = 0.01
    r = step
    while _rk4_gain(r * d) <= 1.0 + 1e-15 and r < 10.0:
        r += step
    lo, hi = r - step, r
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _rk4_gain(mid * d) <= 1.0 + 1e-15:
            lo = mid
        else:
            hi = mid
    return lo


def rk4_step_limit(eigenvalues: np.ndarray) -> float:
    """Largest RK4 step ``h`` (s) for which every eigenvalue is inside the stability region.

    Eigenvalues with a positive real part (an unstable rest state, e.g. an
    inverted link) do not bound ``h``: RK4 then follows the growth, as it
    should. Zero eigenvalues do not bound it either.

    Parameters
    ----------
    eigenvalues : array of complex
        Eigenvalues of the linearised dynamics, 1/s.
    """
    h = math.inf
    for lam in np.asarray(eigenvalues, dtype=complex):
        mag = abs(lam)
        if mag < 1e-12 or lam.real > 1e-12 * mag:
            continue
        h = min(h, rk4_stability_radius(math.atan2(lam.imag, lam.real)) / mag)
    return h


@njit(cache=True)
def _id_loop(pp, rp, ts, u, qd, qmd):
    yd = np.zeros(5)
    for k in range(ts.shape[0]):
        ref_eval(rp, ts[k], yd)
        uu, _, q1, _, qm1 = inverse_dynamics(pp, yd)
        u[k] = uu
        qd[k] = q1
        qmd[k] = qm1


# called from Python: its compiled callees are the twins the engine uses too (the reference's
# evaluation is compiled once for both; flexjoint._numba_cache.entry_point)
_id_loop = entry_point(_id_loop)


def inverse_dynamics_along(cfg: Config, n: int | None = None) -> tuple[np.ndarray, ...]:
    """Exact inverse dynamics along the scenario's reference.

    Parameters
    ----------
    cfg : Config
        The scenario (plant, reference, horizon).
    n : int, optional
        Number of grid points over ``[0, t_end]``; default: the controller
        samples, at least 20 000.

    Returns
    -------
    t, u, q_dot, q_m_dot : ndarray
        Times (s), torque keeping ``q = y_d`` exactly (N m), link and rotor speeds (rad/s).
    """
    if n is None:
        n = max(cfg.sim.n_samples + 1, _MIN_POINTS)
    t = np.linspace(0.0, cfg.sim.t_end, int(n))
    u = np.zeros_like(t)
    qd = np.zeros_like(t)
    qmd = np.zeros_like(t)
    _id_loop(cfg.plant.record(), cfg.reference.record(), t, u, qd, qmd)
    return t, u, qd, qmd


@dataclass(frozen=True)
class FeasibilityReport:
    """What :func:`check` found (units in the field names' docs).

    Attributes
    ----------
    peak_torque : float
        ``max |u_id(t)|`` of the exact inverse dynamics along ``y_d``, N m.
    peak_torque_time : float
        When it occurs, s.
    u_max : float
        Actuator limit, N m (``inf`` without saturation).
    torque_margin : float
        ``1 - peak_torque/u_max`` (negative: infeasible).
    peak_link_speed, peak_rotor_speed : float
        ``max |y_d'|`` and ``max |q_m'|`` along the reference, rad/s.
    spring_frequency : float
        ``sqrt(K/(M L^2))``, rad/s.
    rotor_frequency : float
        ``sqrt(K/J)``, rad/s (rotor on the spring, link held).
    flexible_mode : float
        ``sqrt(K/J + (K + M g L)/(M L^2))``, rad/s.
    rotor_time_constant : float
        ``J/B``, s (``inf`` for ``B = 0``).
    inertia_ratio : float
        ``J/(M L^2)``.
    h : float
        The scenario's RK4 step, s.
    h_rk4_limit : float
        RK4 stability limit on ``h`` for this plant, s.
    feasible : bool
        Peak torque below ``u_max`` and ``h`` within the RK4 limit.
    verdict : str
        One line saying so, and why.
    """

    peak_torque: float
    peak_torque_time: float
    u_max: float
    torque_margin: float
    peak_link_speed: float
    peak_rotor_speed: float
    spring_frequency: float
    rotor_frequency: float
    flexible_mode: float
    rotor_time_constant: float
    inertia_ratio: float
    h: float
    h_rk4_limit: float
    feasible: bool
    verdict: str

    @property
    def torque_feasible(self) -> bool:
        """The peak inverse-dynamics torque is below ``u_max``."""
        return self.peak_torque < self.u_max

    @property
    def step_ok(self) -> bool:
        """``sim.h`` is within the RK4 stability limit."""
        return self.h <= self.h_rk4_limit

    def as_dict(self) -> dict:
        """Plain-dict form (JSON-ready)."""
        return asdict(self)

    def format(self) -> str:
        """Multi-line human-readable text (what ``flexjoint check`` prints)."""
        um = "none" if math.isinf(self.u_max) else f"{self.u_max:.4g} N m"
        margin = "" if math.isinf(self.u_max) else f" (margin {100 * self.torque_margin:+.1f}%)"
        tr = "inf" if math.isinf(self.rotor_time_constant) else f"{self.rotor_time_constant:.4g} s"
        lines = [
            f"peak inverse-dynamics torque  {self.peak_torque:.4g} N m at t = {self.peak_torque_time:.3f} s",
            f"actuator limit u_max          {um}{margin}",
            f"peak link speed               {self.peak_link_speed:.4g} rad/s",
            f"peak rotor speed              {self.peak_rotor_speed:.4g} rad/s",
            f"spring frequency sqrt(K/ML^2) {self.spring_frequency:.4g} rad/s",
            f"rotor frequency sqrt(K/J)     {self.rotor_frequency:.4g} rad/s",
            f"flexible mode                 {self.flexible_mode:.4g} rad/s",
            f"rotor time constant J/B       {tr}",
            f"inertia ratio J/(M L^2)       {self.inertia_ratio:.4g}",
            f"RK4 step limit                {self.h_rk4_limit:.4g} s (sim.h = {self.h:.4g} s)",
            f"verdict: {self.verdict}",
        ]
        return "\n".join(lines)


def check(cfg: Config) -> FeasibilityReport:
    """Feasibility and time scales of ``cfg`` (see the module docstring).

    Parameters
    ----------
    cfg : Config
        The scenario.

    Returns
    -------
    FeasibilityReport
    """
    if not isinstance(cfg, Config):
        raise ConfigError("config", f"check needs a Config (got {type(cfg).__name__})")
    pl = cfg.plant
    t, u, qd, qmd = inverse_dynamics_along(cfg)
    k = int(np.argmax(np.abs(u)))
    peak = float(abs(u[k]))
    u_max = math.inf if cfg.saturation.kind == "none" else float(cfg.saturation.u_max)
    margin = 1.0 - peak / u_max
    I_l = pl.M * pl.L**2
    A, _ = pl.linearize(0.0)
    h_lim = rk4_step_limit(np.linalg.eigvals(A))
    h = cfg.sim.h
    problems = []
    if not peak < u_max:
        problems.append(
            f"the reference needs {peak:.4g} N m, more than u_max = {u_max:.4g} N m "
            "(no controller can follow it; lower the reference or raise saturation.u_max)"
        )
    if not h <= h_lim:
        problems.append(f"sim.h = {h:.4g} s is beyond the RK4 stability limit {h_lim:.4g} s")
    if problems:
        verdict = "infeasible: " + "; ".join(problems)
    else:
        um = "no saturation" if math.isinf(u_max) else f"{100 * margin:.1f}% torque margin"
        verdict = f"feasible: {um}, sim.h at {h / h_lim:.2g} of the RK4 limit"
    return FeasibilityReport(
        peak_torque=peak,
        peak_torque_time=float(t[k]),
        u_max=u_max,
        torque_margin=margin,
        peak_link_speed=float(np.max(np.abs(qd))),
        peak_rotor_speed=float(np.max(np.abs(qmd))),
        spring_frequency=math.sqrt(pl.K / I_l),
        rotor_frequency=math.sqrt(pl.K / pl.J),
        flexible_mode=math.sqrt(pl.K / pl.J + (pl.K + pl.M * pl.g * pl.L) / I_l),
        rotor_time_constant=pl.J / pl.B if pl.B > 0 else math.inf,
        inertia_ratio=pl.J / I_l,
        h=h,
        h_rk4_limit=h_lim,
        feasible=not problems,
        verdict=verdict,
    )


def warning_line(cfg: Config) -> str | None:
    """One line for ``simulate`` when ``cfg`` is infeasible, else ``None``.

    Only the single-link plant is checked (``None`` for the plant kinds of several joints).
    """
    if not isinstance(cfg.plant, PlantParams):
        return None
    rep = check(cfg)
    if rep.feasible:
        return None
    return "warning: " + rep.verdict + " (see 'flexjoint check')"
