"""The optional last step of ``flexjoint design --knowledge exact``: a short, bounded tune.

The design rule (:mod:`flexjoint.robot_design`) picks ETABTC's constants from the plant's time
scales on a linear model; with the true plant values a user can go one step further and let
:func:`flexjoint.jobs.tune.tune` search around the rule's choice on the real closed loop (the
nonlinear plant, saturation, the event trigger). The search:

* tunes the four loop gains ``k1..k4`` and trigger (54)'s thresholds ``eps_s``, ``eps_z`` within
  a factor :data:`SPAN` below and above the rule's values (the rule's choice is the start and a
  member of the first population, so the answer is never worse than the rule's);
* minimises ``rms_z1`` subject to the suite's targets on the tail error and the update budget
  (:data:`flexjoint.plant_suite.TARGETS`) and ``max |u| <= u_max`` (the constraint
  :func:`~flexjoint.jobs.tune.tune` always adds), on the scenario as given (its
  reference and horizon);
* has a fixed budget of candidate evaluations (one closed-loop run each) and a seed: the same
  inputs give the same constants.
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import Config, config_to_dict
from .controllers import CONTROLLERS
from .errors import ConfigError
from .jobs.design import config_leaves
from .jobs.executor import LocalExecutor
from .jobs.tune import TuneResult, tune
from .plant_suite import TARGETS

__all__ = ["REFINED_KEYS", "SPAN", "Refinement", "refine"]

#: The keys the refinement searches (those the scenario has).
REFINED_KEYS = ("controller.k1", "controller.k2", "controller.k3", "controller.k4",
                "trigger.eps_s", "trigger.eps_z")
#: Each key is searched in ``[v / SPAN, v * SPAN]`` around the rule's value ``v``.
SPAN = 2.0


@dataclass(frozen=True)
class Refinement:
    """What :func:`refine` found.

    Attributes
    ----------
    config : Config
        The refined scenario (the rule's own when nothing better was found).
    improved : bool
        Whether the search found a better penalised value than the rule's start.
    meets : bool
        Whether the refined scenario meets the constraints (feasible).
    result : TuneResult
        The search itself (history, start and best rows).
    """

    config: Config
    improved: bool
    meets: bool
    result: TuneResult


def refine(cfg: Config, budget: int = 60, seed: int = 0, workers: int | None = None,
           progress: bool = False) -> Refinement:
    """Refine the designed ETABTC scenario ``cfg`` by a bounded tune (module docstring).

    Parameters
    ----------
    cfg : Config
        A scenario written by the design rule (single-link ETABTC).
    budget : int
        Candidate evaluations (closed-loop runs of ``cfg.sim.t_end`` each; >= 10).
    seed : int
        Seed of the search (>= 0).
    workers : int, optional
        Local worker processes (default: every core).
    progress : bool
        Show the search's progress bar.
    """
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 10:
        raise ConfigError("--refine", f"must be a number of runs >= 10 (got {budget!r})")
    kind = CONTROLLERS.name_of(cfg.controller)
    if kind != "etabtc":
        raise ConfigError("--refine", f"refines an ETABTC design (the controller is {kind!r})")
    leaves = config_leaves(config_to_dict(cfg))
    params = []
    for key in REFINED_KEYS:
        v = leaves.get(key)
        if isinstance(v, float) and v > 0.0:
            params.append(f"{key}={v / SPAN!r}:{v * SPAN!r}")
    if not params:
        raise ConfigError("--refine", "the scenario has none of the refined keys " + ", ".join(REFINED_KEYS))
    constraints = [f"max_abs_z1_tail<={TARGETS['max_abs_z1_tail']}", f"updates<={TARGETS['updates']}"]
    with LocalExecutor(workers) as ex:
        res = tune(cfg, params, ex, objective="rms_z1", constraints=constraints, budget=budget, seed=seed,
                   progress=progress)
    improved = res.best_eval["F"] < res.start_eval["F"]
    out = res.best_config.replace(name=cfg.name, description=cfg.description + (
        f"; refined by a {res.n_evaluations}-evaluation tune (seed {seed})" if improved else ""))
    return Refinement(out if improved else cfg, improved, bool(res.best_eval["feasible"]), res)

