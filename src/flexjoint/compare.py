"""Comparing (controller, trigger) pairs on one scenario, on equal terms, and the Pareto figure.

Every chosen pair runs on the same base scenario (a preset or TOML file with
``--set`` overrides): plant, reference, saturation, timing (step ``h`` and
controller sample period ``T_s``: every pair is compared at the base's
sample period) and initial state are the base's; only the controller and
the trigger change. A component of the same kind as the base's keeps the
base's parameters (so a tuned preset keeps its tuning); another kind gets
its documented defaults.

Equal terms (the default, :func:`scenario_for`): a trigger rule of another
kind than the base's takes the base rule's shared options
:data:`EQUAL_TERMS` (``compare``, what the event error compares, and
``min_inter_event``, the guard), so every rule runs with the same guard
and the same comparison signal. Every threshold rule's threshold is swept
(:data:`~flexjoint.triggers` classes name it in ``THRESHOLD``), and
:meth:`CompareResult.equal_rms` reads each rule's updates at the reference
pair's rms ``z1`` off its sweep curve (log-log interpolation), so rules are
compared at equal accuracy. ``equal_terms=False`` (``--unequal``) gives every
other rule its own defaults (no guard, ``compare = "command"``): that
comparison is labelled as such.

Which pairs (:func:`select_pairs`):

* no ``--controllers`` and no ``--triggers``: every controller of
  :data:`COMPARE_CONTROLLERS` with the periodic rule, and ETABTC with every
  rule of :data:`COMPARE_TRIGGERS`;
* only ``--controllers``: each of them with the periodic rule;
* only ``--triggers``: ETABTC with each of them;
* both: every combination.

On a plant of several joints a one-joint law runs per joint
(``decentralised``) and a single-actuator rule per actuator
(``per-actuator``), the base's own when they are of the named kind; a sweep
scales every actuator's threshold alike; the reference frontier and the
overlay figures (one-joint) are left out.

For each run with a threshold rule, the threshold is swept over
``sweep_points`` values from 1/4 to 4 times its value (a curve on the
Pareto figure), and the reference frontier (:mod:`flexjoint.frontier`) is
computed on the same scenario. Runs go in batches to the jobs' executor
(:class:`flexjoint.jobs.executor.LocalExecutor`: from Python a process pool
unless one is passed; numba caches the compiled engine on disk, so each
worker loads it once; the ``flexjoint compare`` command uses threads of its
own process, as ``sweep`` and ``montecarlo`` do).

Written to the output folder (atomically): ``metrics.json`` (``runs``: one
:meth:`SimResult.summary` entry per pair, named ``"controller+trigger"``;
``sweeps`` and ``frontier``: the same schema plus the swept value;
``equal_rms``), ``COMPARE.md``, ``pareto.png/svg``, ``overlay*.png/svg``
(q, z1, u and inter-event times, :func:`flexjoint.plots.overview`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from . import sim
from .config import Config, dumps_config
from .controllers import CONTROLLERS
from .controllers.decentralised import Decentralised
from .errors import ConfigError
from .frontier import DEFAULT_DELTAS, frontier_configs, frontier_points, frontier_updates_at
from .io import atomic_dir, write_json_atomic, write_text_atomic
from .jobs.executor import LocalExecutor, auto_batch_size, chunks, default_workers, each_until_stopped
from .triggers import TRIGGERS
from .triggers.actuators import PerActuator, VectorTrigger

__all__ = [
    "DEFAULT_PRESET",
    "COMPARE_CONTROLLERS",
    "COMPARE_TRIGGERS",
    "EQUAL_TERMS",
    "CompareRun",
    "CompareResult",
    "select_pairs",
    "scenario_for",
    "sweep_field",
    "build_specs",
    "run_compare",
    "write_compare",
]

DEFAULT_PRESET = "paper-tuned-v1"
#: controllers of the default comparison (``feedforward`` is the frontier's, open loop)
COMPARE_CONTROLLERS: tuple[str, ...] = ("etabtc", "model_dsc", "flatness", "linear_dsc", "pd_gravity")
#: trigger rules of the default comparison
COMPARE_TRIGGERS: tuple[str, ...] = (
    "periodic", "mixed", "fixed", "relative", "switching", "send_on_delta",
)
#: trigger options every compared rule takes from the base scenario's rule (equal terms)
EQUAL_TERMS: tuple[str, ...] = ("compare", "min_inter_event")
SWEEP_RANGE = (0.25, 4.0)


def sweep_field(trigger: str) -> str | None:
    """The threshold field a sweep varies for rule ``trigger`` (its class's ``THRESHOLD``).

    ``None`` for a rule without a threshold (``periodic``). The mixed rule's
    ``a`` scales ``u0``, hence both of its thresholds.
    """
    return getattr(TRIGGERS[trigger], "THRESHOLD", None)


def run_name(controller: str, trigger: str) -> str:
    """``"controller+trigger"``."""
    return f"{controller}+{trigger}"


def select_pairs(
    controllers: Sequence[str] | None = None, triggers: Sequence[str] | None = None
) -> list[tuple[str, str]]:
    """The (controller, trigger) pairs to run (module docstring); validates the names.

    Raises
    ------
    ConfigError
        Field ``--controllers`` / ``--triggers`` for an unknown or repeated name.
    """
    for flag, names, registry in (
        ("--controllers", controllers, CONTROLLERS), ("--triggers", triggers, TRIGGERS)
    ):
        if names is None:
            continue
        if not names:
            raise ConfigError(flag, "needs at least one name")
        for n in names:
            if n not in registry:
                raise ConfigError(flag, f"unknown name {n!r}; allowed: {', '.join(registry)}")
        if len(set(names)) != len(names):
            raise ConfigError(flag, f"names must not repeat (got {', '.join(names)})")
    if controllers is None and triggers is None:
        pairs = [(c, "periodic") for c in COMPARE_CONTROLLERS]
        pairs += [("etabtc", t) for t in COMPARE_TRIGGERS if t != "periodic"]
        return pairs
    if triggers is None:
        return [(c, "periodic") for c in controllers]  # type: ignore[union-attr]
    if controllers is None:
        return [("etabtc", t) for t in triggers]
    return [(c, t) for c in controllers for t in triggers]


def _trigger_fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()


def scenario_for(base: Config, controller: str, trigger: str, *, equal_terms: bool = True) -> Config:
    """``base`` with the named controller and trigger kinds.

    A kind equal to the base's keeps the base's component (and its
    parameters); another kind gets its defaults, and with ``equal_terms``
    a rule also takes the base rule's :data:`EQUAL_TERMS` options (the
    guard ``min_inter_event`` and the ``compare`` signal) where both rules
    have them.
    """
    ctrl_cls, trig_cls = CONTROLLERS[controller], TRIGGERS[trigger]
    if base.n_joints > 1:
        return _scenario_for_joints(base, ctrl_cls, trig_cls, equal_terms)
    ctrl = base.controller if type(base.controller) is ctrl_cls else ctrl_cls()
    return replace(base, controller=ctrl, trigger=_rule_for(base.trigger, trig_cls, equal_terms))


def _rule_for(base_rule: Any, trig_cls: type, equal_terms: bool) -> Any:
    """``base_rule`` if it is of ``trig_cls``, else ``trig_cls``'s defaults (with the equal terms)."""
    if type(base_rule) is trig_cls:
        return base_rule
    trig = trig_cls()
    if equal_terms:
        shared = _trigger_fields(type(base_rule)) & _trigger_fields(trig_cls)
        terms = {k: getattr(base_rule, k) for k in EQUAL_TERMS if k in shared}
        if terms:
            trig = replace(trig, **terms)
    return trig


def _scenario_for_joints(base: Config, ctrl_cls: type, trig_cls: type, equal_terms: bool) -> Config:
    """:func:`scenario_for` on a plant of several joints.

    A one-joint law runs per joint (``decentralised``; the base's joint laws when every
    joint's is of that kind, else that law's defaults for every joint, without the base's
    operating point), and a single-actuator rule per actuator (``per-actuator``): actuator
    ``i`` keeps the base's rule ``i`` when it is of that kind and gets the rule's defaults
    with base rule ``i``'s equal terms otherwise (the base's rules may be of several kinds).
    Vector laws and composites are taken as named, as on one joint.
    """
    joints = getattr(base.controller, "joints", None)
    if type(base.controller) is ctrl_cls:
        ctrl = base.controller
    elif ctrl_cls is not Decentralised and not CONTROLLERS.has(ctrl_cls, "eval_vec"):  # a one-joint law
        ctrl = base.controller if joints and all(type(c) is ctrl_cls for c in joints) \
            else Decentralised(joints=(ctrl_cls(),))
    else:
        ctrl = ctrl_cls()
    if type(base.trigger) is trig_cls:
        trig = base.trigger
    elif getattr(trig_cls, "ACTUATORS", 1) == 1:
        trig = PerActuator(actuators=tuple(_rule_for(r, trig_cls, equal_terms)
                                           for r in _base_rules(base.trigger)))
    else:
        trig = trig_cls()
    return replace(base, controller=ctrl, trigger=trig)


def _base_rules(trig: Any) -> tuple[Any, ...]:
    """The single-actuator rules of a trigger for several actuators."""
    if isinstance(trig, PerActuator):
        return tuple(trig.actuators)
    if isinstance(trig, VectorTrigger):
        return (trig.rule,)
    return (trig,)


def _threshold_rules(trig: Any) -> tuple[Any, ...]:
    """The rules whose threshold a sweep varies: the rule itself, or a per-actuator trigger's rules."""
    return tuple(trig.actuators) if isinstance(trig, PerActuator) else (trig,)


def _with_threshold(trig: Any, factor: float) -> Any:
    """``trig`` with each rule's own threshold (:func:`sweep_field`) times ``factor``.

    Every actuator's rule is scaled alike; a rule without a threshold (``periodic``) is left
    as it is, so a per-actuator trigger may mix kinds.
    """
    def scaled(r: Any) -> Any:
        fname = sweep_field(r.NAME)
        return r if fname is None else replace(r, **{fname: getattr(r, fname) * factor})

    if isinstance(trig, PerActuator):
        return replace(trig, actuators=tuple(scaled(r) for r in trig.actuators))
    return scaled(trig)


@dataclass(frozen=True)
class CompareRun:
    """One simulation of a comparison.

    Attributes
    ----------
    name : str
        Run name (``"controller+trigger"``, with ``"@field=value"`` for sweep points).
    config : Config
        The scenario.
    role : {"run", "sweep", "frontier"}
        A compared pair, a point of a threshold sweep, or a frontier point.
    group : str
        The pair a sweep point belongs to (``""`` for runs and the frontier).
    param : str
        Swept field (``""`` for runs).
    value : float
        Swept value (NaN for runs).
    """

    name: str
    config: Config
    role: str = "run"
    group: str = ""
    param: str = ""
    value: float = math.nan


def _sweep_values(current: float, points: int) -> list[float]:
    if points <= 1:
        return []
    factors = np.geomspace(SWEEP_RANGE[0], SWEEP_RANGE[1], points)
    return [float(current * f) for f in factors if abs(f - 1.0) > 1e-9]


def build_specs(
    base: Config,
    pairs: Sequence[tuple[str, str]],
    *,
    sweep_points: int = 5,
    frontier: bool = True,
    frontier_deltas: Sequence[float] = DEFAULT_DELTAS,
    equal_terms: bool = True,
) -> list[CompareRun]:
    """Every simulation of a comparison: the pairs, their threshold sweeps, the frontier."""
    specs: list[CompareRun] = []
    for c, t in pairs:
        specs.append(CompareRun(run_name(c, t), scenario_for(base, c, t, equal_terms=equal_terms)))
    for spec in list(specs):
        trig = spec.config.trigger
        # the first rule with a threshold names the sweep; every rule with one is scaled alike
        rules = [r for r in _threshold_rules(trig) if sweep_field(r.NAME) is not None]
        if not rules:
            continue
        fname = sweep_field(rules[0].NAME)
        current = float(getattr(rules[0], fname))
        for v in _sweep_values(current, sweep_points):  # per actuator: every rule's by v / current
            cfg = replace(spec.config, trigger=_with_threshold(trig, v / current))
            specs.append(CompareRun(f"{spec.name}@{fname}={v:.4g}", cfg, "sweep", spec.name, fname, v))
    if frontier and base.n_joints == 1:  # the frontier's feedforward is a one-joint law
        for d, cfg in zip(frontier_deltas, frontier_configs(base, frontier_deltas), strict=True):
            specs.append(CompareRun(f"feedforward+send_on_delta@delta={d:.4g}", cfg, "frontier",
                                    "frontier", "delta", float(d)))
    return specs


def _slim(res: Any) -> Any:
    """The result without controller states and diagnostics (smaller to pass between processes)."""
    n = res.t.shape[0]
    return replace(res, xc=np.zeros((n, 0)), xc_names=(), diag=np.zeros((n, 0)), diag_names=())


def rms_tail(res: Any) -> float:
    """rms of ``z1`` over the second half of the configured horizon, rad (NaN if not reached)."""
    z = res.z1[res.t >= 0.5 * res.config.sim.t_end - 1e-12]
    return float(np.sqrt(np.mean(z * z))) if z.size else math.nan


def updates_tail(res: Any) -> int:
    """Actuator updates in the second half of the configured horizon."""
    return int(np.count_nonzero(res.cause[res.t >= 0.5 * res.config.sim.t_end - 1e-12]))


def _warm_up(cfg: Config) -> None:
    """Run one sample of ``cfg`` in this process (compiles the engine, writes numba's cache)."""
    sim.simulate(replace(cfg, sim=replace(cfg.sim, t_end=cfg.sim.sample_period)))


def run_one_compare(spec: CompareRun) -> tuple[dict[str, Any], Any]:
    """Simulate one spec; the slim result is kept for compared pairs only."""
    res = sim.simulate(spec.config, run_name=spec.name)
    summary = res.summary()
    summary["rms_z1_tail"] = rms_tail(res)
    summary["updates_tail"] = updates_tail(res)
    if spec.role != "run":
        summary["group"] = spec.group
        summary["param"] = spec.param
        summary["value"] = spec.value
    summary["wall_time_s"] = float(res.info.get("wall_time_s", math.nan))
    return summary, (_slim(res) if spec.role == "run" else None)


def run_compare_batch(specs: Sequence[CompareRun]) -> list[tuple[dict[str, Any], Any]]:
    """One executor task: the specs of a batch, simulated one after the other.

    On a thread executor being closed (Ctrl-C) it stops between two runs
    (:func:`flexjoint.jobs.executor.each_until_stopped`).
    """
    return each_until_stopped(run_one_compare, specs)


@dataclass
class CompareResult:
    """What :func:`run_compare` produced.

    Attributes
    ----------
    base : Config
        The base scenario.
    runs : list of dict
        One summary per compared pair (``SimResult.summary()`` schema), in pair order.
    results : list of SimResult
        The compared runs (without controller states/diagnostics), same order.
    sweeps : list of dict
        Threshold-sweep summaries, with ``group``, ``param``, ``value``.
    frontier : list of dict
        Frontier summaries, with ``param = "delta"`` and ``value``.
    equal_terms : bool
        Whether the rules ran on equal terms (:func:`scenario_for`).
    rms_tolerance : float
        Relative tolerance of "equal rms" in :meth:`equal_rms`.
    """

    base: Config
    runs: list[dict[str, Any]] = field(default_factory=list)
    results: list[Any] = field(default_factory=list)
    sweeps: list[dict[str, Any]] = field(default_factory=list)
    frontier: list[dict[str, Any]] = field(default_factory=list)
    equal_terms: bool = True
    rms_tolerance: float = 0.01

    def frontier_curve(self, tail: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Frontier ``(updates, rms_z1)`` sorted by updates (``tail``: both over the second half)."""
        if tail:
            return frontier_points(self.frontier, "rms_z1_tail", "updates_tail")
        return frontier_points(self.frontier)

    def versus_frontier(self, summary: dict[str, Any], tail: bool = False) -> tuple[float, str]:
        """The frontier's updates at this run's rms_z1 (see :func:`frontier_updates_at`)."""
        if summary.get("status") != "ok":
            return math.nan, "none"
        u, r = self.frontier_curve(tail)
        return frontier_updates_at(float(summary.get("rms_z1_tail" if tail else "rms_z1",
                                                     math.nan)), u, r)

    def reference_run(self) -> dict[str, Any] | None:
        """The compared pair with the base scenario's own controller and rule, if it ran."""
        c, t = self.base.controller.NAME, self.base.trigger.NAME
        for s in self.runs:
            if s["controller"] == c and s["trigger"] == t and s["status"] == "ok":
                return s
        return None

    def sweep_points_of(self, group: str) -> list[dict[str, Any]]:
        """A compared pair's summary and its sweep points' summaries (finished runs only)."""
        pts = [s for s in self.runs if s["name"] == group]
        pts += [s for s in self.sweeps if s["group"] == group]
        return [s for s in pts if s["status"] == "ok"]

    def equal_rms(self) -> list[dict[str, Any]]:
        """Each threshold rule's fewest updates at the reference pair's accuracy.

        The reference is :meth:`reference_run` (e.g. ``etabtc+mixed`` on
        ``paper-tuned-v1``). For every compared pair with a threshold rule
        (the reference's included), among the pair and its sweep points, the
        one with the fewest updates whose rms ``z1`` is at most the
        reference's times ``1 + rms_tolerance``; over the whole horizon
        (``updates``, ``rms_z1``) and over its second half (``updates_tail``,
        ``rms_z1_tail``). A tolerance is needed because the whole-horizon
        rms barely moves with the threshold (the start-up transient sets it),
        so an exact crossing is ill-conditioned. ``ratio``: those updates over
        the reference's. Empty without a reference run.
        """
        ref = self.reference_run()
        if ref is None:
            return []
        tol = 1.0 + self.rms_tolerance
        out = []
        for s in self.runs:
            fname = sweep_field(s["trigger"])
            if fname is None or s["status"] != "ok":
                continue
            entry: dict[str, Any] = {"name": s["name"], "param": fname,
                                     "rms_tolerance": self.rms_tolerance}
            pts = self.sweep_points_of(s["name"])
            best_ref: dict[str, int] = {}
            for tag, rkey, ukey in (("", "rms_z1", "updates"),
                                    ("_tail", "rms_z1_tail", "updates_tail")):
                bound = float(ref[rkey]) * tol
                ok = [p for p in pts if math.isfinite(p.get(rkey, math.nan)) and p[rkey] <= bound]
                if ok:
                    best = min(ok, key=lambda p: (p[ukey], p[rkey]))
                    value = best["value"] if best is not s else getattr(
                        self.scenario_trigger(s), fname)
                    entry.update({f"updates{tag}": int(best[ukey]), f"rms_z1{tag}": best[rkey],
                                  f"threshold{tag}": float(value)})
                else:
                    entry.update({f"updates{tag}": None, f"rms_z1{tag}": None,
                                  f"threshold{tag}": None})
                entry[f"rms_z1{tag}_reference"] = float(ref[rkey])
                best_ref[tag] = int(ref[ukey])
            out.append(entry)
        # the reference's own best point is the base of the ratios
        own = next((e for e in out if e["name"] == ref["name"]), None)
        for e in out:
            for tag in ("", "_tail"):
                base = own[f"updates{tag}"] if own and own[f"updates{tag}"] else best_ref.get(tag)
                v = e[f"updates{tag}"]
                e[f"ratio{tag}"] = v / base if v is not None and base else math.nan
        return out

    def scenario_trigger(self, summary: dict[str, Any]) -> Any:
        """The trigger a compared pair ran with (rebuilt from the base, as :func:`build_specs`)."""
        return scenario_for(self.base, summary["controller"], summary["trigger"],
                            equal_terms=self.equal_terms).trigger


def run_compare(
    base: Config,
    pairs: Sequence[tuple[str, str]],
    *,
    workers: int | None = None,
    executor: Any = None,
    sweep_points: int = 5,
    frontier: bool = True,
    equal_terms: bool = True,
    rms_tolerance: float = 0.01,
    batch_size: int | None = None,
    progress: bool = True,
) -> CompareResult:
    """Run a comparison (module docstring) and return its results.

    Parameters
    ----------
    base : Config
        Base scenario.
    pairs : sequence of (str, str)
        Controller and trigger names (:func:`select_pairs`).
    workers : int, optional
        Worker processes of the :class:`~flexjoint.jobs.executor.LocalExecutor`
        made here (default: one per CPU, at most one per run; 1 runs
        everything in this process). Ignored when ``executor`` is given.
    executor : LocalExecutor or DaskExecutor, optional
        Where the batches run (the caller closes it).
    sweep_points : int
        Points per threshold sweep (0 or 1: no sweep).
    frontier : bool
        Whether to compute the reference frontier.
    equal_terms : bool
        Every rule with the base rule's guard and comparison signal
        (:func:`scenario_for`); ``False``: each rule's own defaults.
    rms_tolerance : float
        Relative tolerance of "equal rms" (:meth:`CompareResult.equal_rms`), >= 0.
    batch_size : int, optional
        Runs per executor task (default: about four tasks per worker).
    progress : bool
        Show a tqdm progress bar on stderr.

    Raises
    ------
    RuntimeError
        A batch was lost (a worker process died).
    """
    if not (isinstance(rms_tolerance, int | float) and 0.0 <= rms_tolerance < 1.0):
        raise ConfigError("--rms-tolerance", f"must be in [0, 1) (got {rms_tolerance!r})")
    specs = build_specs(base, pairs, sweep_points=sweep_points, frontier=frontier,
                        equal_terms=equal_terms)
    own = executor is None
    ex = executor if executor is not None else LocalExecutor(
        workers or max(1, min(default_workers(), len(specs))))
    out: list[tuple[dict[str, Any], Any] | None] = [None] * len(specs)
    if isinstance(ex, LocalExecutor) and ex.slots > 1 and specs:
        # compile (or load) the engine here once, so that the workers load numba's cache
        # instead of each compiling it on a cold cache
        _warm_up(specs[0].config)
    size = batch_size or auto_batch_size(len(specs), ex.slots)
    batches = chunks(list(range(len(specs))), size)
    tasks = [([specs[i] for i in b],) for b in batches]
    bar = tqdm(total=len(specs), desc="compare", unit="run", disable=not progress, file=sys.stderr)
    failed = True
    try:
        for k, result in ex.run(run_compare_batch, tasks):
            if isinstance(result, BaseException):
                raise RuntimeError(f"a batch of {len(batches[k])} compare runs was lost: "
                                   f"{type(result).__name__}: {result}") from result
            for i, item in zip(batches[k], result, strict=True):
                out[i] = item
            bar.set_postfix_str(specs[batches[k][-1]].name, refresh=False)
            bar.update(len(result))
        failed = False
    finally:
        bar.close()
        if own:
            ex.close(kill=failed)
    res = CompareResult(base=base, equal_terms=equal_terms, rms_tolerance=float(rms_tolerance))
    for spec, item in zip(specs, out, strict=True):
        assert item is not None
        summary, result = item
        if spec.role == "run":
            res.runs.append(summary)
            res.results.append(result)
        elif spec.role == "sweep":
            res.sweeps.append(summary)
        else:
            res.frontier.append(summary)
    return res


# ---------------------------------------------------------------------------
# reporting
# ---------------------------------------------------------------------------
def _f(v: Any, fmt: str = ".4g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    if isinstance(v, int | np.integer):
        return str(int(v))
    return format(float(v), fmt)


def _vs_text(value: float, how: str) -> str:
    if how == "interpolated":
        return f"{value:.0f}"
    if how == "below":
        return f"<= {value:.0f}"
    if how == "above":
        return f"> {value:.0f}"
    return "-"


def table_rows(res: CompareResult) -> list[list[str]]:
    """Rows of the comparison table (one per compared pair)."""
    rows = []
    for s in res.runs:
        fu, how = res.versus_frontier(s)
        ratio = s["updates"] / fu if how == "interpolated" and fu > 0 else math.nan
        fut, howt = res.versus_frontier(s, tail=True)
        ratio_t = s["updates_tail"] / fut if howt == "interpolated" and fut > 0 else math.nan
        status = s["status"] if s["status"] == "ok" else f"diverged t={s['t_end']:.3g}"
        rows.append([
            s["name"], status, _f(s.get("updates")), _f(s.get("rms_z1")), _vs_text(fu, how),
            _f(ratio, ".3g"), _f(s.get("updates_tail")), _f(s.get("rms_z1_tail")),
            _vs_text(fut, howt), _f(ratio_t, ".3g"), _f(s.get("min_inter_event_s")),
            _f(s.get("max_abs_uc")), _f(s.get("saturated_fraction"), ".3f"),
        ])
    return rows


TABLE_HEAD = [
    "run", "status", "updates", "rms_z1 (rad)", "frontier updates", "ratio",
    "tail updates", "tail rms_z1 (rad)", "frontier tail updates", "tail ratio",
    "min inter-event (s)", "max abs u_c (N m)", "saturated",
]


EQUAL_HEAD = ["run", "swept", "fewest updates at the reference's rms_z1", "threshold", "ratio",
              "tail: fewest updates at the reference's tail rms_z1", "threshold", "tail ratio"]


def equal_rows(res: CompareResult) -> list[list[str]]:
    """Rows of the equal-rms table (:meth:`CompareResult.equal_rms`)."""
    rows = []
    for e in res.equal_rms():
        row = [e["name"], e["param"]]
        for tag in ("", "_tail"):
            u = e[f"updates{tag}"]
            row += ["not reached" if u is None else f"{u} (rms {e[f'rms_z1{tag}']:.4g})",
                    _f(e[f"threshold{tag}"]), _f(e[f"ratio{tag}"], ".3g")]
        rows.append(row)
    return rows


def equal_rms_text(res: CompareResult) -> str:
    """The sentence that introduces the equal-rms table."""
    ref = res.reference_run()
    return (f"Each threshold rule at the accuracy of `{ref['name']}`: among the rule's run and "
            f"its threshold sweep, the fewest updates with rms z1 at most "
            f"{1 + res.rms_tolerance:g} x the reference's ({ref['rms_z1']:.4g} rad over the "
            f"whole horizon, {ref['rms_z1_tail']:.4g} rad over its second half), and the "
            "threshold that gives it. `ratio`: those updates / the reference rule's own fewest.")


def terms_text(res: CompareResult) -> str:
    """One paragraph: on which terms the rules were compared."""
    b = res.base
    shared = {k: getattr(b.trigger, k) for k in EQUAL_TERMS if hasattr(b.trigger, k)}
    period = f"every pair at the base's controller sample period T_s = {b.sim.sample_period:g} s"
    if not res.equal_terms:
        return ("**Unequal terms** (`--unequal`): each rule other than the base's runs with its "
                "own defaults (no guard, `compare = \"command\"`), so the base rule's options "
                f"are not shared; {period}.")
    if not shared:
        return (f"Equal terms: the base rule `{b.trigger.NAME}` has no guard or comparison "
                f"option to share; each rule uses its defaults; {period}.")
    opts = ", ".join(f"`{k} = {v!r}`" for k, v in shared.items())
    return (f"Equal terms: every rule runs with the base rule's {opts} (its guard and comparison "
            f"signal); {period}. `--unequal` gives each rule its own defaults instead.")


def _aligned(head: list[str], body: list[list[str]]) -> str:
    rows = [head, *body]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def format_table(res: CompareResult) -> str:
    """The comparison table as aligned plain text (for the terminal), and the equal-rms table."""
    text = _aligned(TABLE_HEAD, table_rows(res))
    eq = equal_rows(res)
    if eq:
        text += "\n\n" + textwrap.fill(equal_rms_text(res), 110) + "\n" + _aligned(EQUAL_HEAD, eq)
    return text


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _limits_text(u_max: Any) -> str:
    """``u_max`` as text: one number, or one per actuator (``(30, 15)``)."""
    if isinstance(u_max, list | tuple):
        return "(" + ", ".join(f"{v:g}" for v in u_max) + ")"
    return f"{u_max:g}"


def compare_markdown(res: CompareResult, command: str = "") -> str:
    """The text of ``COMPARE.md``."""
    b = res.base
    sim = b.sim
    lines = [
        f"# Comparison on scenario `{b.name}`",
        "",
        f"Plant backend `{b.backend}`, saturation `{b.saturation.kind}` "
        f"(u_max = {_limits_text(b.saturation.u_max)} N m), "
        f"h = {sim.h:g} s, T_s = {sim.sample_period:g} s, t_end = {sim.t_end:g} s, "
        f"x0_mode = `{sim.x0_mode}`, x0 = {list(sim.x0)}.",
        "",
    ]
    if command:
        lines += ["Produced by:", "", "```", command, "```", ""]
    if b.n_joints > 1:
        lines += [f"{b.n_joints} joints: one-joint laws run per joint (`decentralised`), single-actuator "
                  "rules per actuator (`per-actuator`, every actuator's threshold swept alike); "
                  "rms_z1 and updates are over all joints. No reference frontier and no overlay "
                  "figures (both are one-joint); per-joint figures: `flexjoint simulate --out`.", ""]
    lines += [terms_text(res), "", "## Runs",
        "",
        "`frontier updates`: the updates the reference frontier (exact feedforward sent by "
        "send-on-delta from the matching state, no saturation) needs for the same rms_z1, "
        "interpolated in log-log; `<= N` when the run's error is above the whole frontier "
        "(the frontier's fewest updates already do better), `> N` when it is below it. "
        "The closed-loop runs start from the scenario's initial state; their rms_z1 includes "
        "that start-up transient, the frontier's does not. `ratio`: updates / frontier updates. "
        "`tail`: the same comparison over the second half of the horizon (t >= t_end/2, "
        "updates and rms_z1 both counted there), after the start-up transient. "
        "`saturated`: share of samples with |u_c| > u_max.",
        "",
        _md_table(TABLE_HEAD, table_rows(res)),
        "",
    ]
    if res.equal_rms():
        lines += ["## Trigger rules at equal rms z1", "", equal_rms_text(res), "",
                  _md_table(EQUAL_HEAD, equal_rows(res)), ""]
    if res.sweeps:
        lines += ["## Threshold sweeps", ""]
        rows = []
        for s in res.sweeps:
            fu, how = res.versus_frontier(s)
            status = s["status"] if s["status"] == "ok" else f"diverged t={s['t_end']:.3g}"
            fut, howt = res.versus_frontier(s, tail=True)
            rows.append([s["group"], f"{s['param']} = {s['value']:.4g}", status,
                         _f(s.get("updates")), _f(s.get("rms_z1")), _vs_text(fu, how),
                         _f(s.get("updates_tail")), _f(s.get("rms_z1_tail")),
                         _vs_text(fut, howt)])
        lines += [_md_table(["pair", "threshold", "status", "updates", "rms_z1 (rad)",
                             "frontier updates", "tail updates", "tail rms_z1 (rad)",
                             "frontier tail updates"], rows), ""]
    if res.frontier:
        lines += ["## Reference frontier", ""]
        rows = [[f"{s['value']:.4g}", s["status"], _f(s.get("updates")), _f(s.get("rms_z1")),
                 _f(s.get("updates_tail")), _f(s.get("rms_z1_tail"))] for s in res.frontier]
        lines += [_md_table(["delta (N m)", "status", "updates", "rms_z1 (rad)", "tail updates",
                             "tail rms_z1 (rad)"], rows), ""]
    lines += [
        "## Files",
        "",
        "`metrics.json` (runs, sweeps, frontier), `pareto.png/svg` (updates vs rms_z1), "
        "`overlay*.png/svg` (q, z1, u, inter-event times), `config.toml` (the base scenario).",
        "",
    ]
    return "\n".join(lines)


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
           "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def pareto_figure(res: CompareResult):
    """Updates (x, log) vs rms_z1 (y, log): runs, sweep curves and the frontier.

    Left panel: rms_z1 over the whole horizon; middle panel: over its second
    half (``rms_z1_tail``), after the start-up transient; right panel: the
    threshold rules' sweeps over the second half, zoomed (linear axes), one colour per pair
    (filled marker: the rule's default threshold).
    """
    # heavy import (matplotlib): kept out of the CLI's start-up (cliargs)
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ctrls = list(dict.fromkeys(s["controller"] for s in res.runs))
    trigs = list(dict.fromkeys(s["trigger"] for s in res.runs))
    color = {c: _COLORS[i % len(_COLORS)] for i, c in enumerate(ctrls)}
    marker = {t: _MARKERS[i % len(_MARKERS)] for i, t in enumerate(trigs)}
    by_run = {s["name"]: s for s in res.runs}
    groups: dict[str, list[dict[str, Any]]] = {}
    for s in res.sweeps:
        groups.setdefault(s["group"], []).append(s)
    dropped = [s["name"] for s in res.runs if s["status"] != "ok"]
    with matplotlib.rc_context({"svg.fonttype": "none", "font.size": 9, "legend.fontsize": 7,
                                "axes.grid": True, "grid.alpha": 0.3}):
        fig = Figure(figsize=(16.0, 5.4), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, 3)
        for ax, tail, title in ((axes[0], False, "whole horizon"),
                                (axes[1], True, "second half of the horizon")):
            metric, ukey = ("rms_z1_tail", "updates_tail") if tail else ("rms_z1", "updates")
            fu, fr = res.frontier_curve(tail)
            if fu.size:
                ax.plot(fu, fr, "k--", lw=1.3, marker=".", ms=5,
                        label="frontier: feedforward+send_on_delta")
            for g, pts in groups.items():
                main = by_run.get(g)
                allp = [p for p in pts if p["status"] == "ok"]
                if main is not None and main["status"] == "ok":
                    allp.append(main)
                allp = [p for p in allp if p.get(metric, 0) > 0 and p.get(ukey, 0) > 0]
                allp.sort(key=lambda p: p[ukey])
                if len(allp) < 2 or main is None:
                    continue
                ax.plot([p[ukey] for p in allp], [p[metric] for p in allp], "-",
                        color=color[main["controller"]], lw=0.9, alpha=0.6,
                        marker=marker[main["trigger"]], ms=3, mfc="none",
                        label=f"{g}: {pts[0]['param']} x{SWEEP_RANGE[0]:g}..x{SWEEP_RANGE[1]:g}")
            for s in res.runs:
                if s["status"] != "ok" or not (s.get(metric, 0) > 0 and s.get(ukey, 0) > 0):
                    continue
                ax.plot([s[ukey]], [s[metric]], ls="none", marker=marker[s["trigger"]],
                        color=color[s["controller"]], ms=7, label=s["name"])
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set(xlabel=f"actuator updates over the {title}", ylabel="rms $z_1$ (rad)",
                   title=title)
        terms = "equal terms (same guard and compare)" if res.equal_terms \
            else "UNEQUAL terms (their own defaults)"
        fig.suptitle(f"Updates vs tracking error, scenario {res.base.name}, t_end = "
                     f"{res.base.sim.t_end:g} s\nevery pair at T_s = "
                     f"{res.base.sim.sample_period:g} s; trigger rules on {terms}")
        _rules_panel(axes[2], res, groups, by_run, marker)
        if dropped:
            note = textwrap.fill("not shown (diverged): " + ", ".join(dropped), 140)
            fig.supxlabel(note, fontsize=7, color="tab:red")
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside right upper")
    return fig


def _rules_panel(ax: Any, res: CompareResult, groups: dict[str, list[dict[str, Any]]],
                 by_run: dict[str, dict[str, Any]], marker: dict[str, str]) -> None:
    """The threshold sweeps over the second half, zoomed (linear rms axis), one colour per pair."""
    drawn = 0
    for i, (g, pts) in enumerate(groups.items()):
        main = by_run.get(g)
        if main is None or main["status"] != "ok":
            continue
        allp = sorted((p for p in [*pts, main] if p["status"] == "ok"
                       and p.get("updates_tail", 0) > 0), key=lambda p: p["updates_tail"])
        c = _COLORS[i % len(_COLORS)]
        ax.plot([p["updates_tail"] for p in allp], [1e3 * p["rms_z1_tail"] for p in allp],
                ls=("-", "--", "-.", ":")[i % 4], color=c, lw=1.2, marker=marker[main["trigger"]],
                ms=5, mfc="none",
                label=f"{g} ({pts[0]['param']} swept)")
        ax.plot([main["updates_tail"]], [1e3 * main["rms_z1_tail"]], ls="none",
                marker=marker[main["trigger"]], color=c, ms=8)
        drawn += 1
    ref = res.reference_run()
    title = "threshold rules, second half (zoom)"
    if ref is not None and drawn:
        bound = 1e3 * ref["rms_z1_tail"] * (1 + res.rms_tolerance)
        ax.axhline(bound, color="0.4", lw=0.8, ls=":",
                   label=f"{ref['name']} tail rms x {1 + res.rms_tolerance:g}")
        lows = [1e3 * p["rms_z1_tail"] for pts in groups.values() for p in pts
                if p["status"] == "ok" and p.get("rms_z1_tail", 0) > 0]
        lo = min([*lows, 1e3 * ref["rms_z1_tail"]])
        top = bound + 2.0 * (bound - lo)
        if lows and all(v > top for v in lows):
            # every sweep point far above the reference (e.g. an exact-model law updated every
            # sample): a zoom on the reference would be empty, so the panel shows the sweeps
            top = 1.1 * max(lows)
            title += "; reference far below"
        elif any(v > top for v in lows):
            title += "; higher points cut"
        ax.set_ylim(lo - (top - lo) / 30.0 - 1e-6, top + 1e-6)  # usually (bound - lo) / 10
    ax.set(xlabel="actuator updates over the second half",
           ylabel="rms $z_1$ over the second half (mrad)", title=title)
    if drawn:  # below the axes: inside, it would cover the points
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7)
    else:
        ax.text(0.5, 0.5, "no threshold sweeps", transform=ax.transAxes, ha="center")


def overlay_groups(res: CompareResult) -> dict[str, list[int]]:
    """Figure stem -> indices of the runs it overlays.

    ``overlay``: all runs; ``overlay_<trigger>``: the controllers with one
    rule, ``overlay_<controller>``: one controller with its rules (groups of
    at least two runs that are not already all of them).
    """
    n = len(res.runs)
    groups: dict[str, list[int]] = {"overlay": list(range(n))}
    for key in ("trigger", "controller"):
        vals: dict[str, list[int]] = {}
        for i, s in enumerate(res.runs):
            vals.setdefault(s[key], []).append(i)
        for v, idx in vals.items():
            if 2 <= len(idx) < n:
                groups[f"overlay_{v}"] = idx
    return groups


def write_compare(res: CompareResult, out: str | Path, command: str = "") -> Path:
    """Write the comparison folder (module docstring) atomically; returns its path."""
    from .plots import overview, save_figure  # heavy import (matplotlib): see pareto_figure

    with atomic_dir(out) as tmp:
        write_json_atomic(tmp / "metrics.json", {
            "scenario": res.base.name,
            "equal_terms": res.equal_terms,
            "rms_tolerance": res.rms_tolerance,
            "equal_rms": res.equal_rms(),
            "runs": res.runs,
            "sweeps": res.sweeps,
            "frontier": res.frontier,
        })
        write_text_atomic(tmp / "config.toml", dumps_config(res.base))
        write_text_atomic(tmp / "COMPARE.md", compare_markdown(res, command))
        save_figure(pareto_figure(res), tmp, "pareto")
        # the overlays are one-joint panels (several joints: per-joint figures of simulate --out)
        groups = overlay_groups(res) if res.base.n_joints == 1 else {}
        for stem, idx in groups.items():
            runs = [res.results[i] for i in idx]
            save_figure(overview(runs, labels=[res.runs[i]["name"] for i in idx]), tmp, stem)
    return Path(out)
