"""What the channel does to the triggers: loss and delay sweeps per trigger rule, and the figure.

Runs ``flexjoint sweep`` jobs (through :mod:`flexjoint.jobs`) on a base
preset for every trigger rule (each with its default parameters, the mixed
rule (54) with the preset's): command loss at zero delay (several channel
seeds per point), one-way delay at zero loss, and, for the mixed rule, the
timeout policies under loss. Each job is a normal sweep folder under
``--out``; the figure ``network_sweep.png`` plots the tracking error and the
transmissions against loss and against delay, one curve per rule.

Usage::

    python -m flexjoint.network.study --out results/network-study [--preset paper-tuned-v1]
        [--workers W] [--seeds 3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["run_study", "plot_study", "LOSSES", "DELAYS", "RULES"]

LOSSES = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
DELAYS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02)
RULES = ("periodic", "mixed", "fixed", "relative", "switching", "send_on_delta")
#: Timeout policies compared on the mixed rule under loss. Its inter-event times reach 0.7 s
#: on an ideal channel, so a timeout must be longer than that to leave normal operation alone.
POLICY_SETS = {
    "hold (no timeout)": [],
    "zero after 1 s": ["network.timeout=1.0", "network.policy=zero"],
    "decay after 1 s (tau 0.2 s)": ["network.timeout=1.0", "network.policy=decay", "network.decay_tau=0.2"],
}


def _sweep(preset: str, sets: list[str], params: list[str], out: Path, workers: int):
    # heavy import: the jobs machinery (pandas, pyarrow) only when a study runs
    from ..jobs import LocalExecutor, execute, sweep_job
    from ..jobs.store import ResultStore
    from ..presets import load_preset

    base = load_preset(preset, sets)
    job = sweep_job(base, {"preset": preset, "set": sets}, params, "grid", None, 0)
    with LocalExecutor(workers) as ex:
        execute(job, out, ex, resume=(out / "job.json").is_file(), progress=False)
    return ResultStore(out).load()


def run_study(out: str | Path, *, preset: str = "paper-tuned-v1", workers: int = 1,
              seeds: int = 3) -> dict[str, Any]:
    """Run (or resume) every sweep of the study under ``out``; return their rows by name."""
    if seeds < 1:
        raise ConfigError("--seeds", f"must be >= 1 (got {seeds})")
    out = Path(out)
    seed_list = ",".join(str(s) for s in range(seeds))
    rows: dict[str, Any] = {}
    for rule in RULES:
        sets = ["network.enabled=true"] + ([] if rule == "mixed" else [f"trigger.kind={rule}"])
        rows[f"loss/{rule}"] = _sweep(
            preset, sets, ["network.loss=" + ",".join(map(str, LOSSES)), f"network.seed={seed_list}"],
            out / f"loss-{rule}", workers)
        rows[f"delay/{rule}"] = _sweep(
            preset, sets, ["network.delay=" + ",".join(map(str, DELAYS))], out / f"delay-{rule}", workers)
    for i, (label, extra) in enumerate(POLICY_SETS.items()):
        rows[f"policy/{label}"] = _sweep(
            preset, ["network.enabled=true", *extra],
            ["network.loss=" + ",".join(map(str, LOSSES)), f"network.seed={seed_list}"],
            out / f"policy-1s-{i}", workers)
    return rows


def _curve(df, key: str, metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x values, median of ``metric`` over the runs that stayed ok (NaN if none), diverged share."""
    xs = np.array(sorted(df[key].unique()), dtype=float)
    med, div = [], []
    for x in xs:
        g = df[df[key] == x]
        ok = g[g["status"] == "ok"]
        med.append(float(np.median(ok[metric])) if len(ok) else np.nan)
        div.append(float((g["status"] != "ok").mean()))
    return xs, np.array(med), np.array(div)


def _draw(ax, xs, med, div, n_seeds, **kw) -> None:
    """One curve; a point where some seeds diverged gets a cross and its count, all diverged: a
    cross at the top of the panel."""
    ax.plot(xs, med, marker="o", ms=4, **kw)
    color = kw.get("color")
    for x, m, d in zip(xs, med, div, strict=True):
        if d <= 0:
            continue
        k = int(round(d * n_seeds))
        if np.isfinite(m):
            ax.plot([x], [m], ls="none", marker="x", ms=10, mew=2, color=color)
            ax.annotate(f"{k}/{n_seeds}", (x, m), textcoords="offset points", xytext=(4, 4), fontsize=7,
                        color=color)
        else:
            ax.plot([x], [0.97], ls="none", marker="x", ms=10, mew=2, color=color,
                    transform=ax.get_xaxis_transform(), clip_on=False)


def plot_study(rows: dict[str, Any], path: str | Path) -> Path:
    """The study figure: rms tracking error and transmissions against loss and delay."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import write_figure

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    colors = dict(zip(RULES, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    panels = (("loss", "network.loss", 100.0), ("delay", "network.delay", 1e3))
    for col, (kind, key, scale) in enumerate(panels):
        for rule in RULES:
            df = rows[f"{kind}/{rule}"]
            n_seeds = int(df["network.seed"].nunique()) if "network.seed" in df else 1
            for row, metric in enumerate(("rms_z1", "updates")):
                xs, med, div = _curve(df, key, metric)
                _draw(axes[row, col], xs * scale, med, div, n_seeds, color=colors[rule], label=rule)
    for label, ls in zip(POLICY_SETS, ("-", "--", ":"), strict=True):
        df = rows[f"policy/{label}"]
        n_seeds = int(df["network.seed"].nunique())
        for row, metric in enumerate(("rms_z1", "updates")):
            xs, med, div = _curve(df, "network.loss", metric)
            _draw(axes[row, 2], xs * 100, med, div, n_seeds, ls=ls, color=colors["mixed"],
                  label=f"mixed (54), {label}")
    titles = ("tracking error vs command loss", "tracking error vs command delay",
              "mixed rule (54): actuator timeout policy vs loss")
    xlabels = ("command loss probability, % (delay 0)", "one-way command delay, ms (no loss)",
               "command loss probability, % (delay 0)")
    for col in range(3):
        axes[0, col].set_title(titles[col])
        axes[0, col].set_ylabel("rms z1, rad (median of the runs that stayed ok)")
        axes[1, col].set_yscale("log")
        axes[1, col].set_ylabel("transmissions (updates) in 20 s")
        axes[1, col].set_xlabel(xlabels[col])
        for r in range(2):
            axes[r, col].grid(True, which="both", alpha=0.3)
    axes[0, 1].legend(title="trigger rule (fixed and send_on_delta coincide)", fontsize=8,
                      loc="upper left", ncols=2)
    axes[0, 2].legend(fontsize=8, loc="center right")
    fig.suptitle("The controller-actuator channel and each trigger rule, preset paper-tuned-v1 "
                 "(x: k of n channel seeds diverged; at the top: all of them)")
    try:
        return write_figure(fig, path)
    finally:
        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Command line: run the study and draw its figure."""
    ap = argparse.ArgumentParser(prog="python -m flexjoint.network.study")
    ap.add_argument("--out", required=True)
    ap.add_argument("--preset", default="paper-tuned-v1")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--figure", default=None, help="figure path (default OUT/network_sweep.png)")
    a = ap.parse_args(argv)
    try:
        rows = run_study(a.out, preset=a.preset, workers=a.workers, seeds=a.seeds)
    except ConfigError as exc:
        print(f"flexjoint: error: {exc}", file=sys.stderr)
        return 2
    fig = plot_study(rows, a.figure or Path(a.out) / "network_sweep.png")
    print(f"wrote {fig}")
    for key, df in rows.items():
        print(key, "diverged:", int((df["status"] != "ok").sum()), "of", len(df))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
