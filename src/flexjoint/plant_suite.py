"""The plants of a suite (``flexjoint suite``) and the targets a run on one of them must meet.

The suite definition (``suites/fjr-suite-v1.toml`` in the package, docs/robot.md) holds
published parameter sets, each with its source, and the bounds of a seeded random family
(see :mod:`flexjoint.suite` for how a plant is drawn and what a suite run does). This module
holds what the jobs machinery needs too (``flexjoint tune --suite-plants`` draws its plants
here): it imports nothing from :mod:`flexjoint.jobs`, :mod:`flexjoint.suite` or
:mod:`flexjoint.robot_design`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config
from .errors import ConfigError
from .plant import Friction, PlantParams
from .reference import SumOfSines, paper_reference

__all__ = [
    "DEFAULT_SUITE",
    "TARGETS",
    "SuitePlant",
    "load_suite",
    "suite_reference",
    "meets_targets",
    "published_plants",
    "random_plants",
    "suite_plants",
]

#: The issue's targets for one run.
TARGETS = {"rms_z1": 0.05, "max_abs_z1_tail": 0.02, "updates": 500}
DEFAULT_SUITE = "fjr-suite-v1"


@dataclass(frozen=True)
class SuitePlant:
    """One plant of the suite.

    Attributes
    ----------
    id : str
        ``"paper"``, ... for published sets, ``"r0007"`` for random ones.
    source : str
        Citation (published) or ``"random, seed S"``.
    plant : PlantParams
        True parameters.
    u_max : float
        Actuator limit, N m.
    reference_scale : float
        Factor on the paper's ``y_d`` amplitudes.
    nominal : PlantParams
        What the ``rough`` design is told.
    """

    id: str
    source: str
    plant: PlantParams
    u_max: float
    reference_scale: float
    nominal: PlantParams

    @property
    def link_inertia(self) -> float:
        """``M L^2``, kg m^2."""
        return self.plant.M * self.plant.L**2

    @property
    def spring_frequency(self) -> float:
        """``sqrt(K/(M L^2))``, rad/s."""
        return math.sqrt(self.plant.K / self.link_inertia)

    @property
    def inertia_ratio(self) -> float:
        """``J/(M L^2)``."""
        return self.plant.J / self.link_inertia

    def scenario(self, cfg: Config, saturation_kind: str | None = None) -> Config:
        """``cfg`` run on this plant: its plant, its ``u_max`` and the suite's reference.

        The saturation keeps its kind unless ``saturation_kind`` is given; controller,
        trigger and simulation options are ``cfg``'s.
        """
        kind = {"kind": saturation_kind} if saturation_kind else {}
        sat = replace(cfg.saturation, u_max=self.u_max, **kind)
        return cfg.replace(plant=self.plant, reference=suite_reference(self.reference_scale), saturation=sat)


def load_suite(name: str = DEFAULT_SUITE) -> dict[str, Any]:
    """The suite definition ``name`` (a packaged suite id or a TOML path) as a dict."""
    p = Path(name)
    if p.suffix == ".toml" and p.is_file():
        return tomllib.loads(p.read_text())
    root = resources.files("flexjoint.suites")
    files = {f.name[:-5]: f for f in root.iterdir() if f.name.endswith(".toml")}
    if name not in files:
        raise ConfigError("--suite", f"unknown suite {name!r}; available: {', '.join(sorted(files))}")
    return tomllib.loads(files[name].read_text())


def suite_reference(scale: float = 1.0) -> SumOfSines:
    """The paper's ``y_d`` (:func:`~flexjoint.reference.paper_reference`), amplitudes x ``scale``."""
    ref = paper_reference()
    return replace(ref, amplitudes=tuple(a * scale for a in ref.amplitudes))


def _peak_torque(plant: PlantParams, scale: float, t_end: float) -> float:
    from .feasibility import inverse_dynamics_along

    cfg = Config(plant=plant, reference=suite_reference(scale))
    cfg = cfg.with_overrides({"sim.t_end": t_end})
    _, u, _, _ = inverse_dynamics_along(cfg)
    return float(np.abs(u).max())


def _nominal(plant: PlantParams, rng: np.random.Generator, spread: float) -> PlantParams:
    f = rng.uniform(1.0 - spread, 1.0 + spread, size=4)
    return PlantParams(M=plant.M * f[0], L=plant.L, g=plant.g, K=plant.K * f[1], J=plant.J * f[2],
                       B=plant.B * f[3], friction=plant.friction, spring_sign=plant.spring_sign)


def random_plants(n: int, seed: int, spec: dict[str, Any] | None = None) -> list[SuitePlant]:
    """``n`` random plants of the suite's family, plant ``i`` from its own child seed.

    Parameters
    ----------
    n : int
        Number of plants (>= 0).
    seed : int
        Seed (>= 0); plant ``i`` does not depend on ``n``.
    spec : dict, optional
        The suite definition (default :func:`load_suite`).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ConfigError("--n-random", f"must be an integer >= 0 (got {n!r})")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("--seed", f"must be an integer >= 0 (got {seed!r})")
    spec = spec or load_suite()
    r = spec["random"]
    t_end = float(spec.get("t_end", 20.0))
    factor = float(spec.get("u_max_factor", 1.5))
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])

        def logu(lohi, rng=rng):
            lo, hi = (float(v) for v in lohi)
            return float(10 ** rng.uniform(math.log10(lo), math.log10(hi)))

        I_l = logu(r["link_inertia"])
        ws = logu(r["spring_frequency"])
        jr = logu(r["inertia_ratio"])
        tr = logu(r["rotor_time_constant"])
        grav = bool(rng.random() < float(r["gravity_probability"]))
        J = jr * I_l
        plant = PlantParams(M=I_l, L=1.0, g=float(r["g"]) if grav else 0.0, K=ws * ws * I_l, J=J, B=J / tr,
                            friction=Friction(kind="none"))
        nominal = _nominal(plant, rng, float(r["rough_spread"]))
        u_max = factor * _peak_torque(plant, 1.0, t_end)
        out.append(SuitePlant(f"r{i:04d}", f"random, seed {seed}", plant, u_max, 1.0, nominal))
    return out


def published_plants(spec: dict[str, Any] | None = None, seed: int = 0) -> list[SuitePlant]:
    """The suite's published sets (``u_max`` by the rule where the source gives none)."""
    spec = spec or load_suite()
    t_end = float(spec.get("t_end", 20.0))
    factor = float(spec.get("u_max_factor", 1.5))
    spread = float(spec["random"]["rough_spread"])
    out = []
    for k, e in enumerate(spec.get("published", [])):
        plant = PlantParams(M=e["M"], L=e["L"], g=e["g"], K=e["K"], J=e["J"], B=e["B"],
                            friction=Friction(kind=e.get("friction", "none")))
        scale = float(e.get("reference_scale", 1.0))
        u_max = float(e["u_max"]) if "u_max" in e else factor * _peak_torque(plant, scale, t_end)
        rng = np.random.default_rng([seed, 1_000_000 + k])
        out.append(SuitePlant(e["id"], e["source"], plant, u_max, scale, _nominal(plant, rng, spread)))
    return out


def suite_plants(n_random: int, seed: int, spec: dict[str, Any] | None = None) -> list[SuitePlant]:
    """Published sets first, then ``n_random`` random plants."""
    spec = spec or load_suite()
    return published_plants(spec, seed) + random_plants(n_random, seed, spec)


def meets_targets(row: dict[str, Any], u_max: float) -> bool:
    """Status ok and the issue's targets (rms_z1, tail, updates, max |u| <= u_max)."""
    if row.get("status") != "ok":
        return False
    try:
        return (row["rms_z1"] <= TARGETS["rms_z1"] and row["max_abs_z1_tail"] <= TARGETS["max_abs_z1_tail"]
                and row["updates"] <= TARGETS["updates"] and row["max_abs_u"] <= u_max * (1 + 1e-9))
    except (TypeError, KeyError):
        return False
