"""A suite of single-link flexible-joint plants and designs run on all of them (``flexjoint suite``).

The suite definition (``suites/fjr-suite-v1.toml`` in the package, docs/robot.md)
holds published parameter sets, each with its source, and the bounds of a
seeded random family. A random plant is drawn log-uniformly: link inertia
``M L^2`` (with ``L = 1`` m), spring frequency ``sqrt(K/(M L^2))``, inertia
ratio ``J/(M L^2)``, rotor time constant ``J/B``; gravity on with the given
probability; no link friction. Its ``u_max`` is ``u_max_factor`` times the
peak exact inverse-dynamics torque along the reference, so every random plant
is feasible by construction (:mod:`flexjoint.feasibility`).

Designs (``--design``): a preset id run unchanged on each plant (only the
plant and ``u_max`` change), or a knowledge level of
:func:`flexjoint.robot_design.design` (``none``, ``rough``, ``exact``),
optionally with ``+freeze`` or ``+auxiliary`` (its ``antiwindup`` option) and
``+noadapt`` (sigma_1..3 negligible) or ``+adapt`` (the anchor's sigma_1..3). For
``rough`` the rule sees each of ``M L^2``, ``K``, ``J``, ``B`` multiplied by a
factor drawn uniformly in ``1 +- rough_spread`` (seeded per plant), while the
simulated plant keeps the true values.

Every (plant, design) pair is one run of a batch :class:`~flexjoint.jobs.Job`
whose overrides carry the whole plant, controller and trigger, so the jobs
machinery (local pool or Dask, Parquet, ``--resume``) runs it unchanged.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config, config_to_dict
from .errors import ConfigError
from .jobs.cli import add_executor_args
from .plant_suite import (
    DEFAULT_SUITE,
    TARGETS,
    SuitePlant,
    load_suite,
    meets_targets,
    published_plants,
    random_plants,
    suite_plants,
)

__all__ = [
    "SuitePlant",
    "load_suite",
    "published_plants",
    "random_plants",
    "suite_plants",
    "suite_job",
    "meets_targets",
    "TARGETS",
    "write_report",
]

KNOWLEDGE_DESIGNS = ("none", "rough", "exact")
#: ``+option`` suffixes of a knowledge design: anti-windup, and the adaptive-term ablations.
DESIGN_OPTIONS = ("freeze", "auxiliary", "noadapt", "adapt")


_DESIGN_CACHE: dict[tuple, Config] = {}


def _design_config(design: str, sp: SuitePlant, t_end: float) -> Config:
    from .presets import list_presets, load_preset
    from .robot_design import design as rule

    level, *opts = design.split("+")
    if level in KNOWLEDGE_DESIGNS:
        bad = [o for o in opts if o not in DESIGN_OPTIONS]
        if bad or len(set(opts)) != len(opts):
            raise ConfigError("--design", f"bad option {'+'.join(bad or opts)!r} in {design!r}; "
                                          f"allowed: {', '.join('+' + o for o in DESIGN_OPTIONS)}")
        aw = next((o for o in opts if o in ("freeze", "auxiliary")), "")
        base = sp.scenario(load_preset("paper-tuned-v1", [f"sim.t_end={t_end}"]), saturation_kind="hard")
        nominal = sp.nominal if level == "rough" else None
        key = (level, aw, sp.id, sp.plant, sp.nominal, sp.u_max, t_end)
        if key not in _DESIGN_CACHE:  # +noadapt/+adapt variants share the rule's loop choice
            _DESIGN_CACHE[key] = rule(base, level, nominal=nominal, antiwindup=aw or "none")[0]
        cfg = _DESIGN_CACHE[key]
        if "noadapt" in opts:  # ablation: (28), (43), (52) without their adaptive terms
            cfg = cfg.with_overrides({f"controller.sigma{i}": 1e-9 for i in (1, 2, 3)})
        if "adapt" in opts:  # ablation: the anchor's adaptive constants (29), (44), (53)
            a = base.controller
            cfg = cfg.with_overrides({"controller.sigma1": a.sigma1, "controller.sigma2": a.sigma2,
                                      "controller.sigma3": a.sigma3})
        return cfg
    if design not in list_presets():
        raise ConfigError("--design", f"unknown design {design!r}; use a preset id or one of "
                                      f"{', '.join(KNOWLEDGE_DESIGNS)}")
    return sp.scenario(load_preset(design, [f"sim.t_end={t_end}"]))


def suite_job(designs: list[str], plants: list[SuitePlant], t_end: float = 20.0, info: dict | None = None):
    """The batch job: run ``p * len(designs) + d`` is plant ``p`` under design ``d``."""
    from .jobs.design import RunSpec
    from .jobs.executor import Job

    if not designs:
        raise ConfigError("--design", "give at least one design")
    if len(set(designs)) != len(designs):
        raise ConfigError("--design", "designs must be distinct")
    base = config_to_dict(_design_config(designs[0], plants[0], t_end)) if plants else {}
    specs = []
    for p, sp in enumerate(plants):
        for d, name in enumerate(designs):
            data = config_to_dict(_design_config(name, sp, t_end))
            ov = {k: data[k] for k in ("plant", "saturation", "reference", "controller", "trigger", "sim")}
            specs.append(RunSpec(p * len(designs) + d, int(data["sim"]["seed"]), ov))
    return Job("suite", base, {"preset": "paper-tuned-v1", "set": []}, tuple(specs),
               info={"designs": designs, **(info or {})})


def _outcome(row: dict[str, Any], u_max: float) -> str:
    if meets_targets(row, u_max):
        return "meets"
    return {"ok": "ok, misses targets", "diverged": "diverged"}.get(row.get("status"), "error")


def write_report(out: Path, designs: list[str], plants: list[SuitePlant], rows: list[dict],
                 command: str, figures: bool = True) -> dict[str, dict[str, float]]:
    """Write ``SUITE.md``, ``summary.json`` and ``suite.png``; return the summary per design."""
    from .feasibility import check
    from .io import write_text_atomic

    by_id = {int(r["run_id"]): r for r in rows}
    nd = len(designs)
    summary: dict[str, dict[str, float]] = {}
    for d, name in enumerate(designs):
        rs = [(by_id.get(p * nd + d), sp) for p, sp in enumerate(plants)]
        n = len(rs)
        ok = sum(1 for r, _ in rs if r and r["status"] == "ok")
        meets = sum(1 for r, sp in rs if r and meets_targets(r, sp.u_max))
        pub = [(r, sp) for r, sp in rs if not sp.id.startswith("r")]
        summary[name] = {"plants": n, "ok": ok / n if n else math.nan, "meets": meets / n if n else math.nan,
                         "diverged": sum(1 for r, _ in rs if r and r["status"] == "diverged"),
                         "published_meets": sum(1 for r, sp in pub if r and meets_targets(r, sp.u_max))}
    lines = [f"# Plant suite: {len(plants)} plants x {nd} designs", "", f"Command: `{command}`", "",
             "Targets per run: status ok, rms_z1 <= 0.05 rad, max_abs_z1_tail <= 0.02 rad, updates <= 500, "
             "max|u| <= u_max.", "", "## Summary", "",
             "| design | plants | ok | meets targets | diverged | published sets meeting |",
             "|---|---|---|---|---|---|"]
    for name, s in summary.items():
        lines.append(f"| {name} | {s['plants']} | {100 * s['ok']:.1f}% | {100 * s['meets']:.1f}% | "
                     f"{s['diverged']} | {s['published_meets']} |")
    lines += ["", "## Plants", "",
              "| plant | source | M L^2 | sqrt(K/ML^2) | J/ML^2 | J/B | g | u_max | feasible | "
              + " | ".join(f"{n}: status, rms_z1, tail, updates, max u" for n in designs) + " |",
              "|" + "---|" * (9 + nd)]
    for p, sp in enumerate(plants):
        cfg = Config(plant=sp.plant).with_overrides({"saturation.u_max": sp.u_max,
                                                     "reference.amplitudes": [0.5 * sp.reference_scale] * 2})
        feas = check(cfg)
        cells = []
        for d in range(nd):
            r = by_id.get(p * nd + d)
            if r is None:
                cells.append("not run")
                continue

            def f(v):
                return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"

            cells.append(f"{r['status']}{' *' if meets_targets(r, sp.u_max) else ''}, {f(r['rms_z1'])}, "
                         f"{f(r['max_abs_z1_tail'])}, {r['updates']}, {f(r['max_abs_u'])}")
        tr = sp.plant.J / sp.plant.B if sp.plant.B > 0 else math.inf
        lines.append(f"| {sp.id} | {sp.source} | {sp.link_inertia:.3g} | {sp.spring_frequency:.3g} | "
                     f"{sp.inertia_ratio:.3g} | {tr:.3g} | {sp.plant.g:g} | {sp.u_max:.3g} | "
                     f"{'yes' if feas.feasible else 'NO'} ({100 * feas.torque_margin:.0f}%) | "
                     + " | ".join(cells) + " |")
    lines += ["", "`*`: meets the targets."]
    write_text_atomic(out / "SUITE.md", "\n".join(lines) + "\n")
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    table = [{"id": sp.id, "source": sp.source, "plant": sp.plant.as_dict(), "u_max": sp.u_max,
              "reference_scale": sp.reference_scale, "nominal": sp.nominal.as_dict()} for sp in plants]
    write_text_atomic(out / "plants.json", json.dumps(table, indent=1) + "\n")
    if figures:
        _figure(out / "suite.png", designs, plants, by_id)
    return summary


def _figure(path: Path, designs: list[str], plants: list[SuitePlant], by_id: dict[int, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import write_figure

    colors = {"meets": "tab:green", "ok, misses targets": "tab:orange", "diverged": "tab:red", "error": "0.5"}
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    nd = len(designs)
    ncol = min(nd, 4)
    nrow = -(-nd // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.3 * ncol, 4.4 * nrow), sharex=True, sharey=True,
                             squeeze=False)
    x = np.array([sp.inertia_ratio for sp in plants])
    y = np.array([sp.spring_frequency for sp in plants])
    pub = np.array([not sp.id.startswith("r") for sp in plants])
    flat = axes.ravel()
    for ax in flat[nd:]:
        ax.set_visible(False)
    for d, (ax, name) in enumerate(zip(flat[:nd], designs, strict=True)):
        outc = [_outcome(by_id.get(p * nd + d) or {}, sp.u_max) for p, sp in enumerate(plants)]
        for label, col in colors.items():
            m = np.array([o == label for o in outc])
            n = int(m.sum())
            if n:
                ax.scatter(x[m & ~pub], y[m & ~pub], s=18, c=col, label=f"{label} ({n})", alpha=0.8)
                ax.scatter(x[m & pub], y[m & pub], s=140, c=col, marker="*", edgecolors="k")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(FixedLocator([2, 3, 5, 10, 20, 30, 50]))
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        if d // ncol == nrow - 1 or d + ncol >= nd:
            ax.set_xlabel("inertia ratio J/(M L^2)")
            ax.xaxis.set_tick_params(labelbottom=True)
        if d % ncol == 0:
            ax.set_ylabel("sqrt(K/(M L^2)), rad/s")
        ax.set_title(f"design {name}", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)
    fig.suptitle("ETABTC on the plant suite (star: published set)", fontsize=11)
    fig.tight_layout()
    try:
        write_figure(fig, path)
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------------
# CLI: flexjoint suite
# ---------------------------------------------------------------------------
def add_cli(subparsers: Any) -> None:
    """Register ``flexjoint suite``."""
    p = subparsers.add_parser(
        "suite", help="run designs on the plant suite (docs/robot.md)",
        description="Run each --design (a preset id, or none/rough/exact of 'flexjoint design') on the "
                    "published plant sets and N seeded random plants, through the batch-job machinery; "
                    "write results.parquet, SUITE.md, summary.json and suite.png to --out.")
    p.add_argument("--design", action="append", required=True, metavar="NAME",
                   help="preset id or none|rough|exact (repeatable)")
    p.add_argument("--n-random", type=int, default=200, metavar="N", help="random plants (default 200)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the random family (default 0)")
    p.add_argument("--suite", default=DEFAULT_SUITE, metavar="NAME",
                   help=f"suite id (default {DEFAULT_SUITE})")
    p.add_argument("--t-end", type=float, default=None, metavar="S", help="horizon, s (default: the suite's)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_executor_args(p)
    p.add_argument("--resume", action="store_true", help="continue the suite in --out")
    p.add_argument("--max-runs", type=int, default=None, metavar="M")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(handler=_cmd_suite)


def _cmd_suite(args: Any) -> int:
    import shlex
    import sys

    from .cliargs import check_out_dir
    from .jobs.cli import _run_job
    from .jobs.store import ResultStore

    spec = load_suite(args.suite)
    t_end = float(args.t_end if args.t_end is not None else spec.get("t_end", 20.0))
    if not (math.isfinite(t_end) and t_end > 0):
        raise ConfigError("--t-end", f"must be > 0 (got {args.t_end!r})")
    plants = suite_plants(args.n_random, args.seed, spec)
    job = suite_job(list(args.design), plants, t_end,
                    info={"suite": spec.get("name"), "n_random": args.n_random, "seed": args.seed})
    code, report = _run_job(args, job)
    if report.complete:
        out = check_out_dir(args.out, kind="job")
        rows = ResultStore(out).load().to_dict("records")
        cmd = "flexjoint " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        summary = write_report(out, list(args.design), plants, rows, cmd, figures=not args.no_figures)
        for name, s in summary.items():
            print(f"{name}: ok {100 * s['ok']:.1f}%, meets targets {100 * s['meets']:.1f}% "
                  f"({s['plants']} plants, {s['diverged']} diverged)")
        print(f"wrote {out / 'SUITE.md'}")
    return code
