"""CLI of the batch jobs: ``flexjoint compare``, ``sweep``, ``montecarlo``, ``tune``.

Registered by :func:`add_cli` into the top-level parser of
:mod:`flexjoint.cli`. Every input is validated before anything runs or is
written (bad input: :class:`~flexjoint.errors.ConfigError`, one line, exit 2).
Exit codes: 0 done (rows of diverged or crashed runs are results, not
failures), 1 some batches were lost (rerun with ``--resume``), 2 bad input,
130 interrupted (finished batches are kept; ``--resume`` continues).
``compare``: 0 every pair reached its horizon, 3 one diverged.
See ``docs/scale.md`` and ``docs/compare.md``.
"""

from __future__ import annotations

import argparse
import math
import shlex
from pathlib import Path
from typing import Any

from .. import compare
from ..cliargs import (
    EXIT_DIVERGED,
    EXIT_OK,
    CLIError,
    add_out_arg,
    add_scenario_args,
    add_set_arg,
    check_out_dir,
    writing_out,
)
from ..config import config_to_dict
from ..controllers import CONTROLLERS
from ..errors import ConfigError
from ..io import atomic_dir
from ..scenario import load_scenario
from ..triggers import TRIGGERS
from .design import config_leaves
from .executor import default_workers, execute, make_executor
from .montecarlo import montecarlo_job, parse_dist, with_default_dists
from .store import ResultStore
from .sweep import sweep_job
from .tune import tune, write_tune

__all__ = ["add_cli", "add_executor_args", "job_source"]


def add_executor_args(p: argparse.ArgumentParser, *, batch_size: bool = True) -> None:
    """``--workers``, ``--threads``, ``--scheduler``, ``--connect-timeout`` (read by
    :func:`_executor`) and, with ``batch_size``, ``--batch-size``: the batch jobs',
    ``flexjoint suite``'s and ``flexjoint compare``'s."""
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="W",
        help="run on W local worker processes instead of threads (1 runs in-process)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        metavar="T",
        help="run T batches at once on threads of this one process (the default, one per core: "
             "the compiled engine releases the GIL, so one start and one compilation)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run on a dask.distributed scheduler, e.g. tcp://host:8786",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=5.0,
        metavar="SECONDS",
        help="how long to wait for the scheduler (default 5 s)",
    )
    if batch_size:
        p.add_argument(
            "--batch-size",
            type=int,
            default=None,
            metavar="RUNS",
            help="runs per task (default: about 4 tasks per worker, at most 50 runs)",
        )


def _add_common(p: argparse.ArgumentParser, *, resumable: bool = True) -> None:
    add_scenario_args(p)
    p.add_argument(
        "--seed",
        type=int,
        required=True,
        metavar="S",
        help="seed of the job (random designs, Monte Carlo draws, the search)",
    )
    add_out_arg(p)
    add_executor_args(p)
    if resumable:
        p.add_argument(
            "--resume",
            action="store_true",
            help="continue the job in --out: finished runs are not redone",
        )
        p.add_argument(
            "--max-runs",
            type=int,
            default=None,
            metavar="M",
            help="run at most M unfinished runs, then stop (continue with --resume)",
        )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")


def add_cli(subparsers: Any) -> None:
    """Add the ``compare``, ``sweep``, ``montecarlo`` and ``tune`` subcommands to ``subparsers``."""
    _add_compare(subparsers)
    p = subparsers.add_parser(
        "sweep",
        help="run a config over a grid, random or Latin hypercube design",
        description="Vary config keys (dotted names as in show-config) over a design; each run's "
        "metrics become one row of DIR/results.parquet. SPEC is lo:hi:n (grid), "
        "lo:hi (random, lhs; grid with --n points per axis) or v1,v2,...",
    )
    _add_common(p)
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        required=True,
        help="a varied key, e.g. controller.kp=1:20:5 (repeatable)",
    )
    p.add_argument(
        "--design",
        choices=("grid", "random", "lhs"),
        default="grid",
        help="design of experiments (default grid)",
    )
    p.add_argument(
        "--n",
        type=int,
        default=None,
        metavar="N",
        help="runs of a random or lhs design; points per lo:hi axis of a grid",
    )
    p.set_defaults(handler=_cmd_sweep)

    p = subparsers.add_parser(
        "montecarlo",
        help="N runs with plant parameters drawn from their uncertainty",
        description="N runs with plant parameters drawn from stated distributions (default "
        "K, J, B, M uniform within +-spread), optional measurement noise and "
        "initial-state spread. Each row keeps its seed, its exact overrides and "
        "a 'replay' command for flexjoint simulate.",
    )
    _add_common(p)
    p.add_argument("--n", type=int, required=True, metavar="N", help="number of runs")
    p.add_argument(
        "--spread",
        type=float,
        default=0.2,
        metavar="F",
        help="relative half-width of the default K, J, B, M draws (default 0.2; 0: off)",
    )
    p.add_argument(
        "--dist",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="a drawn key: rel:f, uniform:lo:hi or normal:mu:sd (repeatable; replaces a default)",
    )
    p.add_argument(
        "--noise-std",
        default=None,
        metavar="S[,S,S,S]",
        help="measurement noise std of [q, q_dot, q_m, q_m_dot] (one value: all; on n joints one value "
             "or 4 n, one per state)",
    )
    p.add_argument(
        "--x0-spread",
        default=None,
        metavar="S[,S,S,S]",
        help="uniform initial-state offsets in [-s, s] per state (one value: all; on n joints 4 values "
        "are q, q_dot, theta, theta_dot of every joint, or give 4 n)",
    )
    p.set_defaults(handler=_cmd_montecarlo)

    p = subparsers.add_parser(
        "tune",
        help="search gains and trigger parameters (differential evolution)",
        description="Minimise a metric over box bounds with scipy's differential evolution; "
        "constraints by penalty (diverged runs, max_abs_u <= u_max, --constraint). "
        "Writes DIR/best.toml (a complete preset), history.parquet/csv, tune.json.",
    )
    _add_common(p, resumable=False)
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=lo:hi",
        required=True,
        help="a tuned key and its bounds (repeatable)",
    )
    p.add_argument(
        "--objective",
        default=None,
        metavar="METRIC",
        help="metric to minimise: updates, rms_z1, ... (default rms_z1)",
    )
    p.add_argument(
        "--constraint",
        action="append",
        default=[],
        metavar="'METRIC<=VALUE'",
        help="a metric bound, e.g. 'rms_z1<=0.02' (repeatable)",
    )
    p.add_argument(
        "--budget",
        type=int,
        default=200,
        metavar="N",
        help="candidate evaluations of the search (default 200)",
    )
    p.add_argument(
        "--robust",
        type=int,
        default=0,
        metavar="N",
        help="evaluate each candidate on N Monte Carlo plant draws (default 0)",
    )
    p.add_argument(
        "--spread",
        type=float,
        default=None,
        metavar="F",
        help="relative half-width of the robust K, J, B, M draws (default 0.2)",
    )
    p.add_argument(
        "--suite-plants",
        type=int,
        default=0,
        metavar="N",
        help="tune one parameter set over N random plants of the suite (fjr-suite-v1): "
        "minimise the number of plants missing the suite's targets (default 0: off)",
    )
    p.add_argument(
        "--suite-seed",
        type=int,
        default=None,
        metavar="S",
        help="seed of those plants (default 1; the suite report's plants are seed 0)",
    )
    p.add_argument(
        "--popsize",
        type=int,
        default=None,
        metavar="P",
        help="population size (default max(5, min(15 d, budget // 5)))",
    )
    p.set_defaults(handler=_cmd_tune)


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def job_source(args: argparse.Namespace, sets: list[str]) -> dict[str, Any]:
    """How the scenario was given, for the replay commands of the rows."""
    if args.preset is not None:
        return {"preset": args.preset, "set": sets}
    p = Path(args.config) if args.config else None
    if p is not None and p.is_file():
        return {"config": str(p.resolve()), "set": sets}
    return {"preset": args.config, "set": sets}


def _vector(text: str | None, flag: str) -> list[float] | None:
    if text is None:
        return None
    parts = [s.strip() for s in str(text).split(",")]
    if len(parts) != 1 and len(parts) % 4:  # 4 n on n joints: the scenario checks n
        raise ConfigError(flag, f"needs 1 or 4 comma-separated values (4 n, one per state, on n joints; "
                          f"got {text!r})")
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise ConfigError(flag, f"values must be numbers (got {text!r})") from None
    if any(not math.isfinite(v) or v < 0 for v in vals):
        raise ConfigError(flag, f"values must be finite and >= 0 (got {text!r})")
    return vals * 4 if len(vals) == 1 else vals


def _scenario(args: argparse.Namespace, extra_sets: list[str] = ()):
    sets = list(args.overrides) + list(extra_sets)
    cfg = load_scenario(args.config, args.preset, sets)
    return cfg, job_source(args, sets)


def _executor(args: argparse.Namespace, slots: int | None = None):
    """The executor of ``--threads`` / ``--workers`` / ``--scheduler``.

    Neither ``--threads`` nor ``--workers``: threads, ``slots`` of them when
    given (compare: no more than its runs), else one per core
    (:func:`~flexjoint.jobs.executor.make_executor`).
    """
    if args.connect_timeout is None or not args.connect_timeout > 0:
        raise ConfigError("--connect-timeout", f"must be > 0 (got {args.connect_timeout!r})")
    if args.scheduler is not None and not args.scheduler.strip():
        raise ConfigError("--scheduler", "must be an address like tcp://host:8786")
    threads = args.threads
    if threads is None and args.workers is None and slots is not None and not args.scheduler:
        threads = slots
    return make_executor(args.workers, args.scheduler, connect_timeout=args.connect_timeout,
                         threads=threads)


def _run_job(args: argparse.Namespace, job) -> tuple[int, Any]:
    out = check_out_dir(args.out, kind="job")
    with _executor(args) as ex, writing_out(out):
        where = ex.describe()
        report = execute(
            job,
            out,
            ex,
            resume=args.resume,
            max_runs=args.max_runs,
            batch_size=args.batch_size,
            progress=not args.no_progress,
        )
    rate = report.ran / report.wall_s if report.wall_s > 0 else float("nan")
    done = report.ok + report.diverged + report.error
    print(
        f"{job.kind}: {done}/{report.n_runs} runs done ({report.ran} now, "
        f"{report.done_before} before) on {where}: ok {report.ok}, diverged "
        f"{report.diverged}, error {report.error}; {report.wall_s:.1f} s, {rate:.3g} runs/s"
    )
    for msg in report.messages[:5]:
        print(f"  {msg}")
    print(f"wrote {out / 'results.parquet'}" + (" and results.csv" if report.complete else ""))
    if report.lost:
        print(f"{report.lost} runs were lost; run the same command with --resume")
        return 1, report
    if not report.complete:
        print("not complete; run the same command with --resume to continue")
    return 0, report


# ---------------------------------------------------------------------------
# handlers
# ---------------------------------------------------------------------------
def _cmd_sweep(args: argparse.Namespace) -> int:
    cfg, source = _scenario(args)
    job = sweep_job(cfg, source, args.param, args.design, args.n, args.seed)
    code, report = _run_job(args, job)
    if report.complete and not args.no_figures:
        from . import figures  # heavy import (matplotlib): only when figures are drawn

        out = check_out_dir(args.out, kind="job")
        paths = figures.sweep_figures(
            ResultStore(out).load(), [c.key for c in job.columns], out / "figures"
        )
        print(f"figures: {', '.join(p.name for p in paths)}")
    return code


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    noise = _vector(args.noise_std, "--noise-std")
    x0 = _vector(args.x0_spread, "--x0-spread")
    extra = [f"noise.std=[{', '.join(repr(v) for v in noise)}]"] if noise is not None else []
    cfg, source = _scenario(args, extra)
    data = config_to_dict(cfg)
    given = [parse_dist(t, data) for t in args.dist]
    dists = with_default_dists(given, args.spread, config_leaves(data))
    job = montecarlo_job(cfg, source, args.n, args.seed, dists, x0)
    code, report = _run_job(args, job)
    if report.complete:
        out = check_out_dir(args.out, kind="job")
        df = ResultStore(out).load()
        ok = df[df["status"] == "ok"]
        if len(ok):
            q = ok["rms_z1"].quantile([0.5, 0.95]).to_list()
            print(
                f"rms_z1 (ok runs): median {q[0]:.4g} rad, p95 {q[1]:.4g} rad, "
                f"max {ok['rms_z1'].max():.4g} rad; updates median "
                f"{ok['updates'].median():.6g}, max {ok['updates'].max():.6g}"
            )
        if not args.no_figures:
            from . import figures  # heavy import (matplotlib): only when figures are drawn

            paths = figures.montecarlo_figures(df, job.base, out / "figures")
            print(f"figures: {', '.join(p.name for p in paths)}")
    return code


def _suite_flags(args: argparse.Namespace) -> None:
    """The flags that do not go with ``--suite-plants`` (or only with it): one-line errors."""
    if args.suite_plants:
        if args.objective is not None:
            raise ConfigError("--objective", "does not apply with --suite-plants (it minimises the plants "
                                             "missing the suite's targets)")
        if args.spread is not None:
            raise ConfigError("--spread", "does not apply with --suite-plants (the suite's plants are drawn "
                                          "from its family; --spread sets --robust draws)")
    elif args.suite_seed is not None:
        raise ConfigError("--suite-seed", "sets the plants of --suite-plants; give --suite-plants N too")


def _cmd_tune(args: argparse.Namespace) -> int:
    cfg, _ = _scenario(args)
    out = check_out_dir(args.out, kind="tune")
    _suite_flags(args)  # before any worker starts
    with _executor(args) as ex:
        where = ex.describe()
        try:
            res = tune(
                cfg,
                args.param,
                ex,
                objective=args.objective,
                constraints=args.constraint,
                budget=args.budget,
                robust=args.robust,
                spread=0.2 if args.spread is None else args.spread,
                seed=args.seed,
                popsize=args.popsize,
                batch_size=args.batch_size,
                progress=not args.no_progress,
                suite_plants=args.suite_plants,
                suite_seed=1 if args.suite_seed is None else args.suite_seed,
            )
        except RuntimeError as exc:  # a worker was lost: not bad input
            raise CLIError("tune", str(exc)) from None
    with writing_out(out), atomic_dir(out) as tmp:
        write_tune(res, tmp)
        if not args.no_figures:
            from . import figures  # heavy import (matplotlib): only when figures are drawn

            figures.tune_figures(res.history, tmp / "figures")
    keys = list(res.best)
    s, b = res.start_eval, res.best_eval

    def show(row: dict[str, Any]) -> str:
        vals = ", ".join(f"{k}={row[k]:.6g}" for k in keys)
        if "n_meets" in row:
            return (f"{vals}: F={row['F']:.6g} ({row['n_meets']} of {row['n_draws']} plants meet the "
                    f"suite's targets, {row['n_diverged']} diverged)")
        return (
            f"{vals}: F={row['F']:.6g} ({row['status']}, feasible {row['feasible']}, "
            f"rms_z1 {row['rms_z1']:.4g} rad, updates {row['updates']:.6g})"
        )

    print(f"tune: {res.n_evaluations} evaluations, {res.n_simulations} simulations on {where}")
    print(f"start  {show(s)}")
    print(f"best   {show(b)}")
    print(f"wrote {out / 'best.toml'} (run it: flexjoint simulate {out / 'best.toml'} --out DIR)")
    if not b["feasible"]:
        if "n_meets" in b:
            print(f"no parameter set met the targets on all {b['n_draws']} plants; best.toml misses "
                  "on the fewest")
        else:
            print("no feasible configuration was found; best.toml is the least infeasible")
        return 1
    return 0


# ---------------------------------------------------------------------------
# compare (flexjoint.compare, docs/compare.md)
# ---------------------------------------------------------------------------
def _names(text: str | None, flag: str) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise ConfigError(flag, f"must be a comma-separated list of names (got {text!r})")
    return names


def _add_compare(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "compare", help="run several controller/trigger pairs on one scenario (Pareto figure)",
        description="Run (controller, trigger) pairs on one base scenario and write "
                    "metrics.json, COMPARE.md, overlay figures and pareto.png (updates vs "
                    "rms_z1, with threshold sweeps and the feedforward+send-on-delta "
                    "reference frontier). Default: every controller with the periodic "
                    "rule, and ETABTC with every rule, all at the base's sample period, every "
                    "rule with the base rule's guard and comparison signal, and each rule's "
                    "updates read at the base pair's rms_z1 off its threshold sweep. Exit 0 "
                    "when every pair reached its horizon, 3 when one diverged, 2 on bad input.")
    p.add_argument("config", nargs="?", metavar="CONFIG.toml",
                   help="base scenario file (TOML); default: --preset")
    p.add_argument("--preset", metavar="NAME", default=None,
                   help=f"base scenario preset (default: {compare.DEFAULT_PRESET})")
    add_set_arg(p)
    p.add_argument("--controllers", metavar="A,B,...",
                   help=f"controllers (default: {','.join(compare.COMPARE_CONTROLLERS)}); "
                        f"available: {','.join(CONTROLLERS)}")
    p.add_argument("--triggers", metavar="X,Y,...",
                   help=f"trigger rules (default: {','.join(compare.COMPARE_TRIGGERS)}); "
                        f"available: {','.join(TRIGGERS)}")
    p.add_argument("--t-end", type=float, metavar="T", help="horizon, s (default: the scenario's)")
    add_executor_args(p, batch_size=False)  # threads by default: one per CPU, at most one per run
    p.add_argument("--sweep-points", type=int, default=5, metavar="N",
                   help="points per threshold sweep, 1/4 to 4 times the threshold (0: none; "
                        "default 5)")
    p.add_argument("--unequal", action="store_true",
                   help="give every rule its own defaults (no guard, compare = command) instead "
                        "of the base rule's guard and comparison signal; labelled in COMPARE.md")
    p.add_argument("--rms-tolerance", type=float, default=0.01, metavar="F",
                   help="relative tolerance of 'equal rms' when rules are compared at the base "
                        "pair's accuracy (default 0.01)")
    p.add_argument("--no-frontier", action="store_true", help="skip the reference frontier")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_out_arg(p)
    p.set_defaults(handler=_cmd_compare)


def _compare_command_line(args: Any, preset: str | None) -> str:
    """The equivalent command line (for COMPARE.md)."""
    parts = ["flexjoint", "compare"]
    if args.config is not None:
        parts.append(args.config)
    if preset is not None and args.config is None:
        parts += ["--preset", preset]
    for item in args.overrides:
        parts += ["--set", item]
    for flag, v in (("--controllers", args.controllers), ("--triggers", args.triggers),
                    ("--t-end", args.t_end), ("--workers", args.workers),
                    ("--threads", args.threads), ("--scheduler", args.scheduler)):
        if v is not None:
            parts += [flag, f"{v:g}" if isinstance(v, float) else str(v)]
    if args.sweep_points != 5:
        parts += ["--sweep-points", str(args.sweep_points)]
    if args.unequal:
        parts.append("--unequal")
    if args.rms_tolerance != 0.01:
        parts += ["--rms-tolerance", f"{args.rms_tolerance:g}"]
    if args.no_frontier:
        parts.append("--no-frontier")
    parts += ["--out", str(args.out)]
    return shlex.join(parts)


def _cmd_compare(args: Any) -> int:
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", f"must be >= 1 (got {args.workers})")
    if args.sweep_points < 0 or args.sweep_points > 50:
        raise ConfigError("--sweep-points", f"must be in [0, 50] (got {args.sweep_points})")
    if not (math.isfinite(args.rms_tolerance) and 0.0 <= args.rms_tolerance < 1.0):
        raise ConfigError("--rms-tolerance", f"must be in [0, 1) (got {args.rms_tolerance})")
    overrides = list(args.overrides)
    if args.t_end is not None:
        if not (math.isfinite(args.t_end) and args.t_end > 0):
            raise ConfigError("--t-end", f"must be a number > 0 (got {args.t_end})")
        overrides.append(f"sim.t_end={args.t_end!r}")
    preset = args.preset if (args.preset is not None or args.config is not None) \
        else compare.DEFAULT_PRESET
    base = load_scenario(args.config, preset if args.config is None else args.preset, overrides)
    if base.backend != "analytic":
        raise ConfigError("plant.backend", "compare runs the analytic plant only")
    pairs = compare.select_pairs(_names(args.controllers, "--controllers"),
                                 _names(args.triggers, "--triggers"))
    # build every scenario now, so that a bad combination fails before anything runs
    compare.build_specs(base, pairs, sweep_points=args.sweep_points,
                        frontier=not args.no_frontier, equal_terms=not args.unequal)
    out = check_out_dir(args.out)
    n_runs = len(compare.build_specs(base, pairs, sweep_points=args.sweep_points,
                                     frontier=not args.no_frontier))
    try:
        with _executor(args, max(1, min(default_workers(), n_runs))) as ex:
            res = compare.run_compare(base, pairs, executor=ex, sweep_points=args.sweep_points,
                                      frontier=not args.no_frontier, equal_terms=not args.unequal,
                                      rms_tolerance=args.rms_tolerance,
                                      progress=not args.no_progress)
    except RuntimeError as exc:  # a worker was lost: not bad input
        raise CLIError("compare", str(exc)) from None
    with writing_out(out):
        compare.write_compare(res, out, _compare_command_line(args, preset))
    print(compare.format_table(res))
    print(f"wrote {out}")
    return EXIT_OK if all(s["status"] == "ok" for s in res.runs) else EXIT_DIVERGED
