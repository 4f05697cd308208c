"""Decentralised control of a robot with several joints: one single-joint law per joint.

``[controller] kind = "decentralised"`` with ``[[controller.joints]]``, an
array of complete single-joint controller tables (each with its own ``kind``,
kinds may differ from joint to joint; one table is used for every joint)::

    [controller]
    kind = "decentralised"
    [[controller.joints]]
    kind = "etabtc"
    c1 = 5.0

Joint ``i`` (0-based here, ``j<i+1>`` in names) runs its law on its own
measurement ``x_m,i = [q_i, q_i', theta_i, theta_i']`` (entries ``i``,
``n + i``, ``2 n + i``, ``3 n + i`` of the plant state), its own reference
row ``y_d[i]``, its own slices of the controller states, memory and
diagnostics, and writes ``u_hat[i]``. Nothing is exchanged between joints:
the coupling through the link dynamics (inertia, Coriolis, gravity of the
other links) is, for each joint's law, part of the unknown dynamics. With
ETABTC this is the paper's claim carried to several joints: its RBF networks
(19), (37) and adaptive laws (29), (44), (53) are meant to absorb unknown
dynamics, so they should absorb the coupling too (whether they do is a
measured question, see docs/multijoint.md).

Names: controller states and diagnostics ``j1.<name>``, ``j2.<name>``, ...

Operating point (optional, ``q0``, ``theta0``, ``u0``: one value per joint,
rad, rad and N m; not in the paper). Joint ``i``'s law then runs in
coordinates about it: it sees ``q_i - q0_i``, ``theta_i - theta0_i`` and
``y_d,i - q0_i`` (velocities unchanged), and ``u_hat_i`` is ``u0_i`` plus
its output. Shifting ``q`` and ``theta`` by the same angle leaves the spring
``K (theta - q)`` unchanged; shifting ``theta`` by ``q0 + tau0/K`` and adding
``u0 = tau0`` hands the law a plant whose static torque ``tau0`` (gravity at
the operating point) is already balanced. The per-joint design
(:mod:`flexjoint.joint_design`) sets them from the robot's inverse dynamics.
Left out (the default), every law runs on the plant's own coordinates.

The plant a model-based single-joint law sees (``record(plant)``): joint
``i``'s single-link model ``plant.joint_plant(i)`` when the plant kind provides
one (a :class:`~flexjoint.plant.PlantParams`; the independent-links plant
gives its own link ``i``), the plant itself when it is a single link, and
otherwise the default :class:`~flexjoint.plant.PlantParams` (the paper's
link). A law with a ``nominal`` model of its own uses that instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numba import literal_unroll, njit

from ..composite import broadcast_tables, member_tables
from ..errors import ConfigError, check_finite
from ..plant import PlantParams
from ..records import make_record
from ..reference import N_DERIV
from ..registry import CONTROLLERS, ctrl_eval, ctrl_init
from .base import ControllerBase
from .etabtc import ETABTC

__all__ = ["Decentralised", "joint_plant", "OPERATING_POINT"]

#: The operating-point fields (module docstring): link angle (rad), rotor angle (rad), torque (N m).
OPERATING_POINT = ("q0", "theta0", "u0")


def joint_plant(plant: Any, i: int) -> PlantParams:
    """The single-link model a joint's law is given for joint ``i`` of ``plant`` (module docstring)."""
    if hasattr(plant, "joint_plant"):
        return plant.joint_plant(i)
    if isinstance(plant, PlantParams):
        return plant
    return PlantParams()


def _offsets(sizes: list[int]) -> np.ndarray:
    return np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)


@dataclass(frozen=True)
class Decentralised(ControllerBase):
    """One single-joint controller per joint (module docstring).

    Parameters
    ----------
    joints : tuple of controller components
        One single-joint controller per joint (kinds may differ); a single
        one is used for every joint of the plant (:meth:`broadcast`).
    """

    NAME: ClassVar[str] = "decentralised"
    #: The field that holds kinded tables, and the registry of their kinds (config.py).
    SUB_KINDS: ClassVar[dict[str, Any]] = {"joints": CONTROLLERS}

    joints: tuple[Any, ...] = field(default_factory=lambda: (ETABTC(),))
    q0: tuple[float, ...] = ()
    theta0: tuple[float, ...] = ()
    u0: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        joints = member_tables(self.joints, "controller.joints", "single-joint controller",
                               _check_joint)
        object.__setattr__(self, "joints", joints)
        for name in OPERATING_POINT:
            v = getattr(self, name)
            if not isinstance(v, tuple | list):
                raise ConfigError(f"controller.{name}",
                                  f"must be a list of numbers, one per joint (got {v!r})")
            object.__setattr__(self, name, tuple(check_finite(f"controller.{name}[{i}]", x)
                                                 for i, x in enumerate(v)))
        if len(joints) > 1:
            self._check_operating_point(len(joints))

    def _check_operating_point(self, n: int) -> None:
        for name in OPERATING_POINT:
            k = len(getattr(self, name))
            if k not in (0, n):
                raise ConfigError(f"controller.{name}", f"needs {n} values, one per joint (got {k})")

    @property
    def shifted(self) -> bool:
        """Whether an operating point is given (module docstring)."""
        return any(len(getattr(self, name)) for name in OPERATING_POINT)

    # ---- sizes -------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Joints (one law each)."""
        return len(self.joints)

    def broadcast(self, n: int) -> Decentralised:
        """This composite for a plant of ``n`` joints (one table is used for all)."""
        joints = broadcast_tables(self.joints, n, "controller.joints", "joint")
        self._check_operating_point(n)
        return self if joints is self.joints else replace(self, joints=joints)

    def _diag_width(self, c: Any) -> int:
        return max(len(c.diag_names), 1)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"j{i + 1}.{name}" for i, c in enumerate(self.joints) for name in c.state_names)

    @property
    def n_mem(self) -> int:
        return sum(max(c.n_mem, 1) for c in self.joints)

    @property
    def diag_names(self) -> tuple[str, ...]:
        out = []
        for i, c in enumerate(self.joints):
            names = c.diag_names or ("unused",)
            out += [f"j{i + 1}.{name}" for name in names]
        return tuple(out)

    def check_choices(self) -> None:
        for c in self.joints:
            c.check_choices()

    def record(self, plant: Any = None) -> Any:
        """The compiled record: the joints' records (a tuple; of several types when kinds differ), offsets."""
        recs = tuple(c.record(joint_plant(plant, i)) for i, c in enumerate(self.joints))
        n = len(recs)
        op = {name: np.array(getattr(self, name) or (0.0,) * n, dtype=float) for name in OPERATING_POINT}
        return make_record(
            self,
            joints=recs,
            shifted=self.shifted,
            # scratch of _shift (a joint's shifted measurement and reference row): overwritten
            # before every use, so results do not depend on it; every record has its own (built
            # here), so runs on threads (the engine releases the GIL) never share it
            xbuf=np.zeros(4),
            ybuf=np.zeros(N_DERIV),
            **op,
            xc_off=_offsets([c.n_states for c in self.joints]),
            mem_off=_offsets([max(c.n_mem, 1) for c in self.joints]),
            diag_off=_offsets([self._diag_width(c) for c in self.joints]),
        )


def _check_joint(i: int, c: Any) -> None:
    """``ConfigError`` unless ``c`` is a registered single-joint law (table ``i``)."""
    cls = type(c)
    if cls not in CONTROLLERS.values():
        raise ConfigError(f"controller.joints[{i}]", f"{cls.__name__} is not a registered controller")
    if not CONTROLLERS.has(cls, "eval") or isinstance(c, Decentralised):
        raise ConfigError(f"controller.joints[{i}].kind",
                          f"{c.NAME!r} is not a single-joint law (it has no one-joint eval)")


@njit(cache=True, inline="always")
def _joint_eval(c, p, i, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """Joint ``i``'s law ``c`` on its own measurement, reference row and slices; its ``u_hat_i``."""
    n = yd.shape[0]
    xs, ms, ds = slice(p.xc_off[i], p.xc_off[i + 1]), slice(p.mem_off[i], p.mem_off[i + 1]), \
        slice(p.diag_off[i], p.diag_off[i + 1])
    if p.shifted:  # joint i's law about its operating point (module docstring)
        _shift(p, i, x, yd)
        return p.u0[i] + ctrl_eval(c, t, p.xbuf, p.ybuf, xc[xs], mem[ms], at_sample, dxc[xs], diag[ds])
    # joint i's measurement [q_i, q_i', theta_i, theta_i'] is the strided view x[i::n]
    return ctrl_eval(c, t, x[i::n], yd[i], xc[xs], mem[ms], at_sample, dxc[xs], diag[ds])


@njit(cache=True)
def decentralised_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat) -> None:
    """Each joint's law on its own measurement ``x[i::n]`` and reference ``yd[i]`` into ``u_hat[i]``.

    The joints' laws may be of different kinds: ``p.joints`` is then a
    heterogeneous tuple, and ``literal_unroll`` compiles the loop's body once
    per kind. The body is one inlined call: written out in the loop, with the
    operating-point branch unpacking a tuple of arrays, numba 0.68 failed to
    type the unrolled loop ("Invalid use of getiter" on the tuple).
    """
    i = 0
    for c in literal_unroll(p.joints):
        u_hat[i] = _joint_eval(c, p, i, t, x, yd, xc, mem, at_sample, dxc, diag)
        i += 1


# Writes the buffers and returns nothing. Before, it returned them (``xi, ydi = _shifted(...)``
# in the joint loops): with an operating point, the step API's reset then read a freed array
# record (valgrind: a read of a MemInfo freed by NRT, allocated when the record's arrays were
# unboxed) and aborted the process at a later reset ("malloc(): unaligned tcache chunk
# detected"), under numba 0.68 and whether or not its reference-count pruning ran.
# tests/test_joint_design.py::test_designed_loop_starts_on_the_static_torque resets a designed
# runtime four times.
@njit(cache=True)
def _shift(p, i, x, yd) -> None:
    """Joint ``i``'s measurement and reference row about its operating point into ``p.xbuf``, ``p.ybuf``."""
    n = yd.shape[0]
    xb, yb = p.xbuf, p.ybuf
    xb[0] = x[i] - p.q0[i]
    xb[1] = x[n + i]
    xb[2] = x[2 * n + i] - p.theta0[i]
    xb[3] = x[3 * n + i]
    for k in range(yd.shape[1]):
        yb[k] = yd[i, k]
    yb[0] -= p.q0[i]


@njit(cache=True, inline="always")
def _joint_init(c, p, i, t, x, yd, xc, mem) -> None:
    """Joint ``i``'s ``init`` on its own measurement, reference row and state slices."""
    n = yd.shape[0]
    xs, ms = slice(p.xc_off[i], p.xc_off[i + 1]), slice(p.mem_off[i], p.mem_off[i + 1])
    if p.shifted:
        _shift(p, i, x, yd)
        ctrl_init(c, t, p.xbuf, p.ybuf, xc[xs], mem[ms])
    else:
        ctrl_init(c, t, x[i::n], yd[i], xc[xs], mem[ms])


@njit(cache=True)
def decentralised_init(p, t, x, yd, xc, mem) -> None:
    """Each joint's ``init`` (its kind's; kinds may differ, see :func:`decentralised_eval`)."""
    i = 0
    for c in literal_unroll(p.joints):
        _joint_init(c, p, i, t, x, yd, xc, mem)
        i += 1


CONTROLLERS.register(Decentralised, eval_vec=decentralised_eval, init_vec=decentralised_init)
