"""Reference trajectories ``y_d(t)`` with analytic derivatives up to the fourth.

The plant is flat in ``q`` (inverse dynamics need ``y_d`` to ``y_d''''``), so
every reference provides derivatives 0..4 exactly.

* :class:`SumOfSines` ``y_d = offset + sum_i A_i sin(w_i t + phi_i)``; the
  paper's ``0.5 (sin t + sin 0.5 t)`` is :func:`paper_reference`.
* :class:`SmoothStep`: a step of height ``amplitude`` from ``t_start`` over
  ``duration`` s, along the degree-9 polynomial whose derivatives 1..4 vanish
  at both ends (so the inverse-dynamics torque is continuous).
* :class:`PerJoint` (``kind = "per-joint"``): one of the above per joint of a
  robot with several joints, ``[[reference.joints]]`` (one table is used for
  every joint); row ``i`` of the engine's ``yd`` (shape ``(n, N_DERIV)``) is
  joint ``i``'s. The single-joint kinds write row 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numba import literal_unroll, njit

from .composite import broadcast_tables, member_tables
from .errors import ConfigError, check_divisor, check_finite, check_nonnegative, check_positive
from .records import make_record
from .registry import REFERENCES, ref_eval

__all__ = ["SumOfSines", "SmoothStep", "PerJoint", "paper_reference", "sines_eval", "smooth_step_eval",
           "Reference"]

#: Entries of the reference vector: ``y_d`` and its derivatives 1..4.
N_DERIV = 5

# s(tau) = tau^5 (126 - 420 tau + 540 tau^2 - 315 tau^3 + 70 tau^4)
_STEP_COEF = np.array([0, 0, 0, 0, 0, 126.0, -420.0, 540.0, -315.0, 70.0])


@dataclass(frozen=True)
class SumOfSines:
    """``y_d(t) = offset + sum_i amplitudes[i] sin(omegas[i] t + phases[i])`` (rad).

    Parameters
    ----------
    amplitudes : tuple of float
        Amplitudes, rad.
    omegas : tuple of float
        Angular frequencies, rad/s (>= 0).
    phases : tuple of float, optional
        Phases, rad. Default all zero.
    offset : float
        Constant offset, rad.
    """

    NAME: ClassVar[str] = "sines"

    amplitudes: tuple[float, ...] = (0.5, 0.5)
    omegas: tuple[float, ...] = (1.0, 0.5)
    phases: tuple[float, ...] = field(default=())
    offset: float = 0.0
    kind: str = field(default="sines", init=False)

    def __post_init__(self) -> None:
        amps = tuple(
            check_finite(f"reference.amplitudes[{i}]", a) for i, a in enumerate(self.amplitudes)
        )
        oms = tuple(
            check_nonnegative(f"reference.omegas[{i}]", w) for i, w in enumerate(self.omegas)
        )
        if len(amps) == 0:
            raise ConfigError("reference.amplitudes", "needs at least one term")
        if len(oms) != len(amps):
            raise ConfigError("reference.omegas", f"must have {len(amps)} entries like amplitudes")
        ph = self.phases or (0.0,) * len(amps)
        ph = tuple(check_finite(f"reference.phases[{i}]", p) for i, p in enumerate(ph))
        if len(ph) != len(amps):
            raise ConfigError("reference.phases", f"must have {len(amps)} entries like amplitudes")
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "omegas", oms)
        object.__setattr__(self, "phases", ph)
        object.__setattr__(self, "offset", check_finite("reference.offset", self.offset))

    def record(self) -> Any:
        """The compiled record (``amplitudes``, ``omegas``, ``phases`` as arrays, ``offset``)."""
        return make_record(self)

    def __call__(self, t: float) -> np.ndarray:
        """``[y_d, y_d', y_d'', y_d''', y_d'''']`` at time ``t`` (s)."""
        out = np.zeros(N_DERIV)
        sines_eval(self.record(), float(t), out)
        return out


@dataclass(frozen=True)
class SmoothStep:
    """A C4-smooth step from ``offset`` to ``offset + amplitude`` (rad).

    Parameters
    ----------
    amplitude : float
        Step height, rad.
    t_start : float
        Time the transition starts, s (>= 0).
    duration : float
        Transition time, s (> 0).
    offset : float
        Initial value, rad.
    """

    NAME: ClassVar[str] = "smooth_step"

    amplitude: float = 0.5
    t_start: float = 1.0
    duration: float = 2.0
    offset: float = 0.0
    kind: str = field(default="smooth_step", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", check_finite("reference.amplitude", self.amplitude))
        object.__setattr__(self, "t_start", check_nonnegative("reference.t_start", self.t_start))
        object.__setattr__(self, "duration", check_positive("reference.duration", self.duration))
        check_divisor("reference.duration", self.duration, "duration")  # reference_eval divides by it
        object.__setattr__(self, "offset", check_finite("reference.offset", self.offset))

    def record(self) -> Any:
        """The compiled record (the fields by name)."""
        return make_record(self)

    def __call__(self, t: float) -> np.ndarray:
        """``[y_d, y_d', y_d'', y_d''', y_d'''']`` at time ``t`` (s)."""
        out = np.zeros(N_DERIV)
        smooth_step_eval(self.record(), float(t), out)
        return out


Reference = SumOfSines | SmoothStep


def paper_reference() -> SumOfSines:
    """The paper's reference ``y_d = 0.5 (sin t + sin 0.5 t)`` (Section IV)."""
    return SumOfSines(amplitudes=(0.5, 0.5), omegas=(1.0, 0.5))


@njit(cache=True, _nrt=False)
def sines_eval(p, t: float, out) -> None:
    """Write ``y_d`` and its derivatives 1..4 of a :class:`SumOfSines` at ``t`` into ``out[0:5]``."""
    out[0] = p.offset
    out[1] = 0.0
    out[2] = 0.0
    out[3] = 0.0
    out[4] = 0.0
    for i in range(p.amplitudes.shape[0]):
        a = p.amplitudes[i]
        w = p.omegas[i]
        ph = p.phases[i]
        s = math.sin(w * t + ph)
        c = math.cos(w * t + ph)
        out[0] += a * s
        out[1] += a * w * c
        out[2] -= a * w * w * s
        out[3] -= a * w * w * w * c
        out[4] += a * w * w * w * w * s


@njit(cache=True)
def smooth_step_eval(p, t: float, out) -> None:
    """Write ``y_d`` and its derivatives 1..4 of a :class:`SmoothStep` at ``t`` into ``out[0:5]``."""
    amp, t0, dur, off = p.amplitude, p.t_start, p.duration, p.offset
    tau = (t - t0) / dur
    for k in range(5):
        out[k] = 0.0
    if tau <= 0.0:
        out[0] = off
        return
    if tau >= 1.0:
        out[0] = off + amp
        return
    # derivatives of sum_j c_j tau^j, chain rule with dtau/dt = 1/dur
    scale = 1.0
    for k in range(5):
        acc = 0.0
        for j in range(k, 10):
            cj = _STEP_COEF[j]
            if cj == 0.0:
                continue
            fall = 1.0
            for m in range(k):
                fall *= j - m
            acc += cj * fall * tau ** (j - k)
        out[k] = amp * acc * scale
        scale /= dur
    out[0] += off


REFERENCES.register(SumOfSines, eval=sines_eval)
REFERENCES.register(SmoothStep, eval=smooth_step_eval)


@dataclass(frozen=True)
class PerJoint:
    """One single-joint reference per joint (``[[reference.joints]]``).

    Parameters
    ----------
    joints : tuple of reference components
        Joint ``i``'s reference (any single-joint kind; the joints' kinds may
        differ). One is used for every joint
        (:meth:`broadcast`).
    """

    NAME: ClassVar[str] = "per-joint"
    #: The field that holds kinded tables, and the registry of their kinds (config.py).
    SUB_KINDS: ClassVar[dict[str, Any]] = {"joints": REFERENCES}

    joints: tuple[Any, ...] = field(default_factory=lambda: (paper_reference(),))
    kind: str = field(default="per-joint", init=False)

    def __post_init__(self) -> None:
        joints = member_tables(self.joints, "reference.joints", "single-joint reference",
                               _check_joint_reference)
        object.__setattr__(self, "joints", joints)

    @property
    def n_joints(self) -> int:
        """Joints (one reference each)."""
        return len(self.joints)

    def broadcast(self, n: int) -> PerJoint:
        """This reference for a plant of ``n`` joints (one table is used for all)."""
        joints = broadcast_tables(self.joints, n, "reference.joints", "joint")
        return self if joints is self.joints else replace(self, joints=joints)

    def record(self) -> Any:
        """The compiled record: the joints' records (a tuple; of several types when the kinds differ)."""
        return make_record(self, joints=tuple(r.record() for r in self.joints))

    def __call__(self, t: float) -> np.ndarray:
        """Each joint's reference and its derivatives 1..4 at ``t`` (s), shape ``(n, N_DERIV)``."""
        return np.array([r(t) for r in self.joints])


def _check_joint_reference(i: int, r: Any) -> None:
    """``ConfigError`` unless ``r`` is a registered single-joint reference (table ``i``)."""
    if type(r) not in REFERENCES.values() or isinstance(r, PerJoint) or not REFERENCES.has(type(r), "eval"):
        raise ConfigError(f"reference.joints[{i}].kind",
                          f"{getattr(r, 'NAME', type(r).__name__)!r} is not a single-joint reference")


@njit(cache=True)
def per_joint_eval(p, t: float, yd) -> None:
    """Row ``i`` of ``yd`` from joint ``i``'s reference."""
    i = 0
    for r in literal_unroll(p.joints):  # the joints' kinds may differ (a heterogeneous tuple)
        ref_eval(r, t, yd[i])
        i += 1


REFERENCES.register(PerJoint, eval_vec=per_joint_eval)
