"""Tuning controller gains and trigger parameters with differential evolution.

The search is :func:`scipy.optimize.differential_evolution` over box bounds
``--param KEY=lo:hi`` (integer keys get ``integrality``). Why this method:

* deterministic for a given seed (its generator and our Latin hypercube
  initial population are seeded), so a tuning job can be rerun exactly;
* no extra dependency (scipy is already required);
* handles bounds natively, needs no gradient, and copes with the
  discontinuous, noisy-looking objectives of event-triggered loops (the
  number of updates is an integer; a run can diverge);
* a whole generation is evaluated at once (``updating="deferred"``; scipy
  offers this through ``workers=`` (a map) and ``vectorized=``; we use the
  vectorized hook to send each generation to our executor in batches, so
  the process pool or the Dask cluster runs it in parallel).

Constraints are penalties (a smaller value is better; every feasible point
beats every infeasible one, which beats every diverged one)::

    F = objective                                   feasible
    F = 1e9  * (1 + sum of relative violations)     a constraint violated
    F = 1e12 * (2 - t_end / sim.t_end)              a run diverged (later is better)
    F = 3e12                                        a run raised an error

with the constraints ``max_abs_u <= saturation.u_max`` (always) and each
``--constraint 'metric<=value'`` (or ``>=``); a NaN metric violates.

Robust tuning (``--robust N``): every candidate runs on the same ``N``
Monte Carlo draws of the plant (``rel:spread`` on K, J, B, M unless those
keys are tuned; draw ``j`` has seed ``run_seed(seed, j)``, common to all
candidates); the objective is the mean over the draws, each constraint must
hold on the worst draw, and any diverged draw makes the candidate diverged.

Tuning over the plant suite (``--suite-plants N``, the ``none`` design of the "your robot"
study: one parameter set for the whole class): every candidate runs on the same ``N`` random
plants of the suite's family (:func:`flexjoint.plant_suite.random_plants` with ``--suite-seed``, by
default 1, so that the suite report's plants, seed 0, are not the ones tuned on), each with its
own ``u_max`` and the suite's reference. The value minimised is then the number of plants that
miss the suite's targets (:func:`flexjoint.plant_suite.meets_targets`) plus the mean shortfall of the
runs (0 for a plant that meets them, 1 for one that diverged, else the sum of its relative
target violations capped at 1), a tie-breaker that rewards coming closer; ``--objective``,
``--constraint`` and ``--robust`` do not apply.

The budget counts candidate evaluations of the search: a population of
``P`` (default ``max(5, min(15 d, budget // 5))`` for ``d`` parameters) and
``budget // P - 1`` generations. The start (the base config's values) is
evaluated first, and is the first member of the initial population when it
lies inside the bounds.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from ..config import Config, config_to_dict, dumps_config
from ..errors import ConfigError
from ..io import atomic_file, write_json_atomic, write_text_atomic
from ..metrics import METRIC_NAMES
from ..plant_suite import TARGETS, meets_targets, random_plants
from .design import (
    ParamSpec,
    RunSpec,
    check_design_size,
    child_rng,
    config_leaves,
    parse_param,
    run_seed,
    scipy_rng,
)
from .executor import auto_batch_size, chunks, run_batch
from .montecarlo import default_dists, draw_overrides

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Constraint",
    "parse_constraint",
    "penalised",
    "tune",
    "TuneResult",
    "OBJECTIVES",
    "PENALTY_CONSTRAINT",
    "PENALTY_DIVERGED",
    "PENALTY_ERROR",
]

OBJECTIVES = METRIC_NAMES
PENALTY_CONSTRAINT = 1e9
PENALTY_DIVERGED = 1e12
PENALTY_ERROR = 3e12
_CON = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Constraint:
    """A metric bound ``metric <= value`` or ``metric >= value``.

    Parameters
    ----------
    metric : str
        One of :data:`flexjoint.metrics.METRIC_NAMES`.
    op : {"<=", ">="}
        Direction.
    value : float
        Bound, in the metric's unit.
    """

    metric: str
    op: str
    value: float

    def violation(self, v: float) -> float:
        """Relative violation (0 when satisfied; 1 for NaN)."""
        if v is None or not math.isfinite(v):
            return 1.0
        scale = max(abs(self.value), 1e-12)
        excess = v - self.value if self.op == "<=" else self.value - v
        return max(0.0, excess) / scale

    def worst(self, values: Sequence[float]) -> float:
        """The worst value over draws (max for ``<=``, min for ``>=``; NaN wins)."""
        arr = np.asarray(values, dtype=float)
        if arr.size == 0 or np.isnan(arr).any():
            return math.nan
        return float(arr.max() if self.op == "<=" else arr.min())

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.value:g}"


def parse_constraint(text: str) -> Constraint:
    """Parse ``'rms_z1<=0.02'`` (or ``>=``)."""
    m = _CON.match(text)
    if not m:
        raise ConfigError(
            "--constraint", f"must look like 'metric<=value' or 'metric>=value' (got {text!r})"
        )
    name, op, val = m.groups()
    if name not in METRIC_NAMES:
        raise ConfigError(
            "--constraint", f"unknown metric {name!r}; allowed: {', '.join(METRIC_NAMES)}"
        )
    try:
        value = float(val)
    except ValueError:
        raise ConfigError("--constraint", f"{val!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError("--constraint", f"bound must be finite (got {val!r})")
    return Constraint(name, op, value)


def _summary(rows: Sequence[dict[str, Any]], means: dict[str, float]) -> dict[str, Any]:
    """What every aggregate of a candidate's runs holds: counts, the metric ``means``, the
    earliest end (s) and the first error."""
    t_ends = [r["t_end"] for r in rows if r["t_end"] is not None]
    errors = [r["error"] for r in rows if r["status"] == "error"]
    return {"n_draws": len(rows), "n_diverged": sum(r["status"] == "diverged" for r in rows), **means,
            "t_end_min": float(min(t_ends)) if t_ends else math.nan, "error": errors[0] if errors else None}


def penalised(
    rows: Sequence[dict[str, Any]],
    objective: str,
    constraints: Sequence[Constraint],
    u_max: float,
    t_horizon: float,
) -> dict[str, Any]:
    """Aggregate the rows of one candidate (one per draw) to its penalised value.

    Returns a dict with ``F``, ``status`` ("ok", "diverged", "error"),
    ``feasible``, ``objective`` (mean over draws), ``violation`` (sum of
    relative violations), ``n_diverged`` and the mean of every metric.
    """
    means = {}
    for m in METRIC_NAMES:  # NaN unless every draw has the metric
        vals = [r[m] for r in rows if r[m] is not None]
        means[m] = float(np.mean(vals)) if len(vals) == len(rows) and vals else math.nan
    out = _summary(rows, means)
    raised = any(r["status"] == "error" for r in rows)
    obj = out[objective]
    out["objective"] = obj
    if raised:
        out.update(status="error", feasible=False, violation=math.nan, F=PENALTY_ERROR)
        return out
    if out["n_diverged"]:
        frac = min(1.0, max(0.0, out["t_end_min"] / t_horizon))
        out.update(
            status="diverged", feasible=False, violation=math.nan, F=PENALTY_DIVERGED * (2.0 - frac)
        )
        return out
    cons = [Constraint("max_abs_u", "<=", u_max * (1.0 + 1e-12)), *constraints]
    viol = sum(c.violation(c.worst([r[c.metric] for r in rows])) for c in cons)
    if not math.isfinite(obj):
        viol += 1.0
    out["violation"] = viol
    out["status"] = "ok"
    out["feasible"] = viol == 0.0
    out["F"] = obj if viol == 0.0 else PENALTY_CONSTRAINT * (1.0 + viol)
    return out


SUITE_OBJECTIVE = "suite_misses"


def suite_penalised(rows: Sequence[dict[str, Any]], u_maxes: Sequence[float]) -> dict[str, Any]:
    """Aggregate one candidate's runs on the suite plants (see the module docstring).

    ``F`` = plants missing the targets + mean shortfall; also ``n_meets``,
    ``n_diverged``, ``status`` ("ok", or "error" when a run raised), ``feasible``
    (every plant meets the targets) and the mean of every metric over the runs
    that produced it.
    """
    means = {}
    for m in METRIC_NAMES:  # over the runs that produced the metric
        vals = [r[m] for r in rows if r[m] is not None and math.isfinite(r[m])]
        means[m] = float(np.mean(vals)) if vals else math.nan
    out = _summary(rows, means)
    raised = any(r["status"] == "error" for r in rows)
    meets, shortfall = 0, 0.0
    for r, u_max in zip(rows, u_maxes, strict=True):
        if meets_targets(r, u_max):
            meets += 1
            continue
        if r["status"] != "ok":
            shortfall += 1.0
            continue
        bounds = {**TARGETS, "max_abs_u": u_max}
        v = sum(Constraint(k, "<=", b).violation(r[k]) for k, b in bounds.items())
        shortfall += min(1.0, v)
    out["n_meets"] = meets
    out["objective"] = len(rows) - meets
    out["violation"] = shortfall / max(1, len(rows))
    out["status"] = "error" if raised else "ok"
    out["feasible"] = meets == len(rows)
    out["F"] = PENALTY_ERROR if raised else (len(rows) - meets) + out["violation"]
    return out


@dataclass
class TuneResult:
    """The outcome of :func:`tune`.

    Attributes
    ----------
    best : dict
        Overrides of the best configuration found.
    best_config : Config
        The base config with ``best`` applied (named ``<base>-tuned``).
    best_eval, start_eval : dict
        History rows of the best and of the start configuration.
    history : pandas.DataFrame
        One row per evaluation of the search (the start first).
    n_evaluations, n_simulations : int
        Candidate evaluations and closed-loop runs actually simulated.
    message : str
        scipy's termination message.
    """

    best: dict[str, Any]
    best_config: Config
    best_eval: dict[str, Any]
    start_eval: dict[str, Any]
    history: Any
    n_evaluations: int
    n_simulations: int
    message: str
    settings: dict[str, Any] = field(default_factory=dict)


class _Evaluator:
    """Evaluates candidate vectors through an executor, with a cache and a history."""

    def __init__(
        self, base: Config, params, objective, constraints, draws, executor, batch_size, bar,
        u_maxes: Sequence[float] | None = None,
    ) -> None:
        self.base = base
        self.base_dict = config_to_dict(base)
        self.params = params
        self.objective = objective
        self.constraints = constraints
        self.draws = draws  # list of (seed, overrides) or [None] for the nominal run
        self.u_maxes = u_maxes  # suite tuning: each draw's actuator limit (N m); else None
        self.executor = executor
        self.batch_size = batch_size
        self.bar = bar
        self.cache: dict[tuple, dict[str, Any]] = {}
        self.history: list[dict[str, Any]] = []
        self.generation = -1
        self.n_sims = 0

    def overrides(self, x: Sequence[float]) -> dict[str, Any]:
        out = {}
        for p, v in zip(self.params, x, strict=True):
            out[p.key] = int(round(float(v))) if p.kind == "int" else float(v)
        return out

    def evaluate(self, xs: Sequence[Sequence[float]], role: str) -> list[float]:
        cands = [self.overrides(x) for x in xs]
        keys = [tuple(sorted(c.items())) for c in cands]
        new = list(dict.fromkeys(k for k in keys if k not in self.cache))
        specs: list[RunSpec] = []
        for ci, k in enumerate(new):
            cand = dict(k)
            for j, d in enumerate(self.draws):
                if d is None:
                    specs.append(RunSpec(ci * len(self.draws) + j, self.base.sim.seed, cand))
                else:
                    seed, ov = d
                    specs.append(
                        RunSpec(ci * len(self.draws) + j, seed, {**ov, **cand, "sim.seed": seed})
                    )
        rows_by_id: dict[int, dict[str, Any]] = {}
        if specs:
            size = self.batch_size or auto_batch_size(len(specs), self.executor.slots)
            batches = chunks(specs, size)
            tasks = [(self.base_dict, b) for b in batches]
            for _i, result in self.executor.run(run_batch, tasks):
                if isinstance(result, BaseException):
                    raise RuntimeError(f"a tuning batch was lost: {result!r}") from result
                for r in result:
                    rows_by_id[r["run_id"]] = r
            self.n_sims += len(specs)
        nd = len(self.draws)
        for ci, k in enumerate(new):
            rows = [rows_by_id[ci * nd + j] for j in range(nd)]
            if self.u_maxes is not None:
                self.cache[k] = suite_penalised(rows, self.u_maxes)
                continue
            self.cache[k] = penalised(
                rows,
                self.objective,
                self.constraints,
                self.base.saturation.u_max,
                self.base.sim.t_end,
            )
        out = []
        for cand, k in zip(cands, keys, strict=True):
            agg = self.cache[k]
            row = {
                "eval_id": len(self.history),
                "generation": self.generation,
                "role": role,
                **cand,
                **agg,
                "cached": k not in new,
            }
            self.history.append(row)
            out.append(float(agg["F"]))
        if self.bar is not None:
            self.bar.update(len(cands))
            best = min(h["F"] for h in self.history)
            self.bar.set_postfix(best=f"{best:.4g}", sims=self.n_sims)
        return out


def _check_settings(objective: str, seed: int, budget: int, robust: int, suite: tuple[int, int, int]) -> None:
    """Step 1: the scalar settings (one-line errors naming the flag).

    ``suite`` is ``(suite_plants, suite_seed, number of constraints)``.
    """
    n_suite, suite_seed, n_cons = suite
    if isinstance(n_suite, bool) or not isinstance(n_suite, int) or n_suite < 0:
        raise ConfigError("--suite-plants", f"must be an integer >= 0 (got {n_suite!r})")
    if isinstance(suite_seed, bool) or not isinstance(suite_seed, int) or suite_seed < 0:
        raise ConfigError("--suite-seed", f"must be an integer >= 0 (got {suite_seed!r})")
    if n_suite and robust:
        raise ConfigError("--suite-plants", "and --robust exclude each other (both choose the plants)")
    if n_suite and n_cons:
        raise ConfigError("--constraint", "does not apply with --suite-plants (the suite's targets are "
                                          "the constraints)")
    if objective not in OBJECTIVES:
        raise ConfigError(
            "--objective", f"must be one of {', '.join(OBJECTIVES)} (got {objective!r})"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("--seed", f"must be an integer >= 0 (got {seed!r})")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 10:
        raise ConfigError("--budget", f"must be an integer >= 10 (got {budget!r})")
    if isinstance(robust, bool) or not isinstance(robust, int) or robust < 0:
        raise ConfigError("--robust", f"must be an integer >= 0 (got {robust!r})")
    per = max(1, robust, n_suite)
    check_design_size(budget * per, "--budget", f"--budget {budget} x {per} plants simulations",
                      "use a smaller --budget, --robust or --suite-plants")


def _parse_bounds(data: dict[str, Any], params: Sequence[str]) -> list[ParamSpec]:
    """Step 2: the ``KEY=lo:hi`` bounds, each a key of the base scenario with a start value."""
    specs_p = [parse_param(p, data, ranges_only=True) for p in params]
    if not specs_p:
        raise ConfigError("--param", "give at least one --param KEY=lo:hi")
    keys = [p.key for p in specs_p]
    if len(set(keys)) != len(keys):
        raise ConfigError("--param", f"a key is given twice ({', '.join(keys)})")
    leaves = config_leaves(data)
    missing = [k for k in keys if k not in leaves]
    if missing:
        raise ConfigError(
            missing[0],
            "has no value in the base scenario to start from; give it one with --set "
            f"{missing[0]}=VALUE (or tune a key that the scenario sets)",
        )
    return specs_p


def _population(d: int, budget: int, popsize: int | None) -> tuple[int, int]:
    """Step 3: population size and number of generations for ``budget`` evaluations."""
    pop = popsize if popsize is not None else max(5, min(15 * d, budget // 5))
    if isinstance(pop, bool) or not isinstance(pop, int) or pop < 5:
        raise ConfigError("--popsize", f"must be an integer >= 5 (got {pop!r})")
    gens = budget // pop - 1
    if gens < 1:
        raise ConfigError(
            "--budget", f"must be at least 2 x the population ({2 * pop}) (got {budget})"
        )
    return pop, gens


def _robust_draws(base: Config, keys: Sequence[str], robust: int, spread: float,
                  seed: int) -> list[Any]:
    """Step 4: the common plant draws of robust tuning (``[None]``: the nominal plant only)."""
    if robust == 0:
        return [None]
    dists = [dd for dd in default_dists(spread) if dd.key not in keys]
    draws: list[Any] = []
    for j in range(robust):
        s = run_seed(seed, j)
        draws.append((s, draw_overrides(base, dists, s)))
    return draws


def _suite_draws(base: Config, n: int, suite_seed: int) -> tuple[list[Any], list[float]]:
    """Step 4 of suite tuning: ``n`` random suite plants as draws, and their ``u_max`` (N m).

    Each draw is the base put on the suite plant (:meth:`flexjoint.plant_suite.SuitePlant.scenario`:
    its plant, ``u_max`` and the suite's reference), the same way ``flexjoint suite`` runs a
    design on it.
    """
    if base.n_joints != 1:
        raise ConfigError("--suite-plants", "tunes single-link scenarios (the suite's plants); "
                                            f"this one has {base.n_joints} joints")
    draws, u_maxes = [], []
    for j, sp in enumerate(random_plants(n, suite_seed)):
        d = config_to_dict(sp.scenario(base))
        draws.append((run_seed(suite_seed, j), {k: d[k] for k in ("plant", "saturation", "reference")}))
        u_maxes.append(sp.u_max)
    return draws, u_maxes


def _search(ev: _Evaluator, start: np.ndarray, specs_p: Sequence[ParamSpec], pop: int,
            gens: int, seed: int) -> tuple[Any, bool]:
    """Step 5: evaluate the start, then run differential evolution; returns (scipy result, inside).

    ``inside`` says whether the start lies in the ``--param`` box (only then
    is it a member of the initial population and a possible answer).
    """
    # heavy imports (scipy.optimize, scipy.stats): kept out of the CLI's start-up (cliargs)
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    d = len(specs_p)
    lo = np.array([p.lo for p in specs_p], dtype=float)
    hi = np.array([p.hi for p in specs_p], dtype=float)
    integrality = np.array([p.kind == "int" for p in specs_p])
    ev.evaluate([start], "start")
    init = qmc.scale(qmc.LatinHypercube(d=d, **scipy_rng(child_rng(seed, 2))).random(pop), lo, hi)
    init[:, integrality] = np.round(init[:, integrality])
    inside = bool(np.all(start >= lo) and np.all(start <= hi))

    def func(x: np.ndarray) -> np.ndarray:
        ev.generation += 1
        x = np.asarray(x, dtype=float)
        cols = x[:, None] if x.ndim == 1 else x  # shape (d, S)
        return np.asarray(ev.evaluate(list(cols.T), "search"))

    res = differential_evolution(
        func,
        list(zip(lo, hi, strict=True)),
        maxiter=gens,
        init=init,
        x0=start if inside else None,
        **scipy_rng(child_rng(seed, 3)),
        tol=0.0,
        atol=0.0,
        polish=False,
        updating="deferred",
        vectorized=True,
        integrality=integrality if integrality.any() else None,
        mutation=(0.5, 1.0),
        recombination=0.7,
        strategy="best1bin",
    )
    return res, inside


def _best_index(history: pd.DataFrame, inside: bool) -> int:
    """Step 6: the evaluation with the smallest penalised value (the start only when inside)."""
    F = history["F"].to_numpy(dtype=float).copy()
    if not inside:  # the start lies outside the --param box: it cannot be the answer
        F[(history["role"] == "start").to_numpy()] = np.inf
    return int(np.argmin(F))


def tune(
    base: Config,
    params: Sequence[str],
    executor,
    *,
    objective: str | None = None,
    constraints: Sequence[str] = (),
    budget: int = 200,
    robust: int = 0,
    spread: float = 0.2,
    seed: int = 0,
    popsize: int | None = None,
    batch_size: int | None = None,
    progress: bool = True,
    suite_plants: int = 0,
    suite_seed: int = 1,
) -> TuneResult:
    """Search ``params`` (``KEY=lo:hi``) for the smallest penalised objective.

    Parameters
    ----------
    base : Config
        Start configuration; tuned keys start at its values.
    params : sequence of str
        ``KEY=lo:hi`` bounds of the tuned keys.
    executor : LocalExecutor or DaskExecutor
        Where the runs of each generation go.
    objective : str, optional
        Metric to minimise (``updates``, ``rms_z1``, ... of
        :data:`flexjoint.metrics.METRIC_NAMES`; default ``rms_z1``). Not with
        ``suite_plants``, which minimises the plants missing the suite's targets.
    constraints : sequence of str
        ``'metric<=value'`` / ``'metric>=value'``.
    budget : int
        Candidate evaluations of the search (>= 10).
    robust : int
        Monte Carlo draws per candidate (0: the nominal plant only).
    spread : float
        Relative half-width of the robust draws of K, J, B, M.
    seed : int
        Seed of the search and of the robust draws (>= 0).
    popsize : int, optional
        Population size (>= 5); default in the module docstring.
    batch_size : int, optional
        Runs per executor task.
    progress : bool
        Show a tqdm bar (evaluations, best value).
    suite_plants : int
        Tune over this many random plants of the suite (0: off); the value minimised is
        then the number of plants missing the suite's targets plus the mean shortfall
        (module docstring), and ``objective`` is not used.
    suite_seed : int
        Seed of those plants (>= 0; the suite report uses seed 0).
    """
    if suite_plants and objective is not None:
        raise ConfigError("--objective", "does not apply with --suite-plants (it minimises the plants "
                                         "missing the suite's targets)")
    objective = objective or "rms_z1"
    _check_settings(objective, seed, budget, robust, (suite_plants, suite_seed, len(constraints)))
    data = config_to_dict(base)
    specs_p = _parse_bounds(data, params)
    keys = [p.key for p in specs_p]
    cons = [parse_constraint(c) for c in constraints]
    pop, gens = _population(len(specs_p), budget, popsize)
    u_maxes = None
    if suite_plants:
        bad = [k for k in keys if k.split(".")[0] in ("plant", "saturation", "reference")]
        if bad:
            raise ConfigError(bad[0], "cannot be tuned with --suite-plants (each suite plant sets it)")
        draws, u_maxes = _suite_draws(base, suite_plants, suite_seed)
        objective = SUITE_OBJECTIVE
    else:
        draws = _robust_draws(base, keys, robust, spread, seed)
    leaves = config_leaves(data)
    start = np.array([float(leaves[k]) for k in keys])
    bar = tqdm(total=1 + pop * (gens + 1), unit="eval", desc="tune", disable=not progress)
    ev = _Evaluator(base, specs_p, objective, cons, draws, executor, batch_size, bar, u_maxes)
    try:
        res, inside = _search(ev, start, specs_p, pop, gens, seed)
    finally:
        bar.close()
    import pandas as pd  # heavy import (pandas): kept out of the CLI's start-up (cliargs)

    hist = pd.DataFrame(ev.history)
    best_row = ev.history[_best_index(hist, inside)]
    best = {k: best_row[k] for k in keys}
    desc = (
        f"flexjoint tune of {base.name}: minimise {objective}"
        + (f" subject to {', '.join(str(c) for c in cons)}" if cons else "")
        + (f", robust over {robust} draws (+-{spread:g})" if robust else "")
        + (f" over {suite_plants} random suite plants (seed {suite_seed})" if suite_plants else "")
        + f", seed {seed}, {len(ev.history)} evaluations"
    )
    best_cfg = base.with_overrides(best).replace(name=f"{base.name}-tuned", description=desc)
    settings = {
        "objective": objective,
        "constraints": [str(c) for c in cons],
        "params": list(params),
        "budget": budget,
        "population": pop,
        "generations": gens,
        "robust": robust,
        "spread": spread,
        "suite_plants": suite_plants,
        "suite_seed": suite_seed,
        "seed": seed,
        "penalties": {
            "constraint": PENALTY_CONSTRAINT,
            "diverged": PENALTY_DIVERGED,
            "error": PENALTY_ERROR,
        },
    }
    return TuneResult(best, best_cfg, best_row, ev.history[0], hist, len(ev.history),
                      ev.n_sims, str(res.message), settings)


def write_tune(result: TuneResult, folder: Path) -> None:
    """Write ``best.toml``, ``history.parquet``, ``history.csv``, ``tune.json`` into ``folder``."""
    folder = Path(folder)
    write_text_atomic(folder / "best.toml", dumps_config(result.best_config))
    write_history(result.history, folder)
    write_json_atomic(
        folder / "tune.json",
        {
            "settings": result.settings,
            "best": result.best,
            "best_eval": result.best_eval,
            "start_eval": result.start_eval,
            "n_evaluations": result.n_evaluations,
            "n_simulations": result.n_simulations,
            "message": result.message,
        },
    )


def write_history(history: Any, folder: Path) -> None:
    """Write the history as ``history.parquet`` and ``history.csv`` (each atomically)."""
    import pandas as pd  # heavy import (pandas): kept out of the CLI's start-up (cliargs)

    df = history if isinstance(history, pd.DataFrame) else pd.DataFrame(history)
    with atomic_file(Path(folder) / "history.parquet") as tmp:
        df.to_parquet(tmp, index=False)
    with atomic_file(Path(folder) / "history.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.17g")
