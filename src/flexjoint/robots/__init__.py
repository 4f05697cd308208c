"""Robots with several elastic joints: rigid-body models, Spong's reduced elastic-joint model.

* :mod:`~flexjoint.robots.twolink` -- two-link planar arm, closed-form ``M``, ``C q'``, ``g``;
* :mod:`~flexjoint.robots.urdf` -- URDF reader to a :class:`Chain` of revolute joints;
* :mod:`~flexjoint.robots.chain` -- compiled RNEA, CRBA and ABA (Featherstone) on such chains;
* :mod:`~flexjoint.robots.elastic` -- the elastic-joint robot: compiled RHS, RK4, exact
  inverse dynamics with q as flat output;
* :mod:`~flexjoint.robots.models` -- the robots shipped as package data.

State order: ``x = [q (n), q' (n), theta (n), theta' (n)]``, input ``u`` (n). See docs/multijoint.md.
"""

from .elastic import (
    RIGID_KINDS,
    ElasticJoints,
    ElasticRobot,
    RobotRecord,
    flat_inverse_dynamics,
    rhs,
    rigid_terms,
    rk4_step,
    simulate_open_loop,
    state_names,
)
from .twolink import TwoLinkArm
from .urdf import Chain, parse_urdf

__all__ = [
    "RIGID_KINDS",
    "Chain",
    "ElasticJoints",
    "ElasticRobot",
    "RobotRecord",
    "TwoLinkArm",
    "flat_inverse_dynamics",
    "parse_urdf",
    "rhs",
    "rigid_terms",
    "rk4_step",
    "simulate_open_loop",
    "state_names",
]
