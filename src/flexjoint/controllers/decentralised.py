"""Decentralised control of a robot with several joints: one single-joint law per joint.

``[controller] kind = "decentralised"`` with ``[[controller.joints]]``, an
array of complete single-joint controller tables (each with its own ``kind``,
all the same kind; one table is used for every joint)::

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
from numba import njit

from ..composite import broadcast_tables, member_tables
from ..errors import ConfigError
from ..plant import PlantParams
from ..records import make_record
from ..registry import CONTROLLERS, ctrl_eval, ctrl_init
from .base import ControllerBase
from .etabtc import ETABTC

__all__ = ["Decentralised", "joint_plant"]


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
        One single-joint controller per joint, all of the same kind; a single
        one is used for every joint of the plant (:meth:`broadcast`).
    """

    NAME: ClassVar[str] = "decentralised"
    #: The field that holds kinded tables, and the registry of their kinds (config.py).
    SUB_KINDS: ClassVar[dict[str, Any]] = {"joints": CONTROLLERS}

    joints: tuple[Any, ...] = field(default_factory=lambda: (ETABTC(),))

    def __post_init__(self) -> None:
        joints = member_tables(self.joints, "controller.joints", "single-joint controller", "joints",
                               _check_joint)
        object.__setattr__(self, "joints", joints)

    # ---- sizes -------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Joints (one law each)."""
        return len(self.joints)

    def broadcast(self, n: int) -> Decentralised:
        """This composite for a plant of ``n`` joints (one table is used for all)."""
        joints = broadcast_tables(self.joints, n, "controller.joints", "joint")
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
        """The compiled record: the joints' records (one tuple of one type) and their slice offsets."""
        recs = tuple(c.record(joint_plant(plant, i)) for i, c in enumerate(self.joints))
        types = {_layout(r) for r in recs}
        if len(types) > 1:
            raise ConfigError("controller.joints", "the joints' records differ in layout (an optional "
                              "field, such as a nominal model, given for some joints only); give every "
                              "joint the same fields")
        return make_record(
            self,
            joints=recs,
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


def _layout(rec: Any) -> Any:
    """What makes two records of the same class differ in numba type: field names, array shapes' ranks."""
    out = []
    for name, v in zip(rec._fields, rec, strict=True):
        if hasattr(v, "_fields"):
            out.append((name, _layout(v)))
        elif isinstance(v, np.ndarray):
            out.append((name, v.ndim, v.dtype.str))
        else:
            out.append((name, type(v).__name__))
    return (type(rec).__name__, tuple(out))


@njit(cache=True)
def decentralised_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat) -> None:
    """Each joint's law on its own measurement ``x[i::n]`` and reference ``yd[i]`` into ``u_hat[i]``."""
    n = u_hat.shape[0]
    xo, mo, do = p.xc_off, p.mem_off, p.diag_off
    for i in range(n):
        # joint i's measurement [q_i, q_i', theta_i, theta_i'] is the strided view x[i::n]
        u_hat[i] = ctrl_eval(p.joints[i], t, x[i::n], yd[i], xc[xo[i]:xo[i + 1]], mem[mo[i]:mo[i + 1]],
                             at_sample, dxc[xo[i]:xo[i + 1]], diag[do[i]:do[i + 1]])


@njit(cache=True)
def decentralised_init(p, t, x, yd, xc, mem) -> None:
    """Each joint's ``init`` on its own measurement, reference and state slices."""
    n = yd.shape[0]
    xo, mo = p.xc_off, p.mem_off
    for i in range(n):
        ctrl_init(p.joints[i], t, x[i::n], yd[i], xc[xo[i]:xo[i + 1]], mem[mo[i]:mo[i + 1]])


CONTROLLERS.register(Decentralised, eval_vec=decentralised_eval, init_vec=decentralised_init)
