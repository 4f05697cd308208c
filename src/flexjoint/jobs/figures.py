"""Figures of batch jobs (matplotlib, Agg backend; files only, never shown).

* sweeps: each metric against the varied parameter (one parameter), a heat
  map (two parameters on a grid; a coloured scatter otherwise), or one panel
  per parameter (more than two);
* Monte Carlo: histograms of ``rms_z1`` and ``updates`` and the trajectories
  of the worst run, re-simulated from its row (the worst is a diverged run if
  any, the earliest to diverge; else the largest ``rms_z1``);
* tuning: the search history (penalised value per evaluation and the best so
  far) and the Pareto front of ``updates`` against ``rms_z1`` over the
  feasible evaluations.

Each function returns the paths it wrote.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pandas.api.types import is_bool_dtype, is_numeric_dtype

from ..config import apply_overrides, config_from_dict
from ..plots import METRIC_LABELS, command_axis, metric_label, write_figure
from ..plots_multijoint import multijoint_figures
from ..sim import simulate

__all__ = [
    "sweep_figures",
    "montecarlo_figures",
    "tune_figures",
    "worst_row",
    "pareto_mask",
]

SWEEP_METRICS = ("rms_z1", "updates")


def _plt():
    # pyplot is imported here, after the Agg backend is chosen (matplotlib.use must come before
    # pyplot picks a backend); matplotlib itself is already loaded by ..plots
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    """Write a job figure (:func:`flexjoint.plots.write_figure`, 120 dpi, cropped) and close it."""
    try:
        return write_figure(fig, path, dpi=120, bbox_inches="tight")
    finally:
        _plt().close(fig)


def sweep_figures(
    df, params: Sequence[str], folder: str | Path, metrics: Sequence[str] = SWEEP_METRICS
) -> list[Path]:
    """Metric(s) against the swept parameter(s); see the module docstring."""
    plt = _plt()
    folder = Path(folder)
    out: list[Path] = []
    ok = df[df["status"] == "ok"]
    bad = df[df["status"] != "ok"]
    numeric = [
        p for p in params if p in df and is_numeric_dtype(df[p]) and not is_bool_dtype(df[p])
    ]
    for m in metrics:
        if len(params) == 2 and len(numeric) == 2:
            a, b = params
            fig, ax = plt.subplots(figsize=(6, 4.5))
            xs, ys = np.unique(df[a].to_numpy(float)), np.unique(df[b].to_numpy(float))
            pairs = df[[a, b]].drop_duplicates().shape[0]
            if xs.size * ys.size == pairs and pairs > 1:
                cells = ok.groupby([b, a])[m].mean()
                vals = np.full((ys.size, xs.size), np.nan)
                for (yv, xv), v in cells.items():
                    vals[np.searchsorted(ys, yv), np.searchsorted(xs, xv)] = v
                mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(vals))
            else:
                mesh = ax.scatter(ok[a], ok[b], c=ok[m], s=25)
            fig.colorbar(mesh, ax=ax, label=metric_label(m))
            if len(bad):
                ax.scatter(bad[a], bad[b], marker="x", c="k", label="diverged or failed")
                ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.15), fontsize=8)
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(f"{metric_label(m)}\n(mean over the runs that finished)")
        else:
            panels = [p for p in params if p in df]
            fig, axes = plt.subplots(
                1, len(panels), figsize=(4.5 * len(panels), 3.5), squeeze=False
            )
            for ax, p in zip(axes[0], panels, strict=True):
                srt = ok.sort_values(p)
                style = "o-" if len(params) == 1 else "o"
                ax.plot(srt[p].astype(str) if p not in numeric else srt[p], srt[m], style, ms=3)
                if len(bad):
                    ax.plot(
                        bad[p].astype(str) if p not in numeric else bad[p],
                        np.full(len(bad), np.nanmin(ok[m]) if len(ok) else 0.0),
                        "x",
                        c="r",
                        label="diverged or failed (drawn at the smallest value)",
                    )
                    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.18), fontsize=8)
                ax.set_xlabel(p)
                ax.set_ylabel(metric_label(m))
                ax.grid(True, alpha=0.3)
            fig.suptitle(f"Sweep of {', '.join(panels)}: {metric_label(m)}")
        out.append(_save(fig, folder / f"sweep_{m}.png"))
    return out


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres ``c``."""
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def worst_row(df) -> Any:
    """The worst row that ran (module docstring); ``None`` if every row is an error."""
    ran = df[df["status"] != "error"]
    if not len(ran):
        return None
    div = ran[ran["status"] == "diverged"]
    if len(div):
        return div.sort_values(["t_end", "run_id"]).iloc[0]
    return ran.sort_values(["rms_z1", "run_id"], ascending=[False, True]).iloc[0]


def montecarlo_figures(df, base: dict[str, Any], folder: str | Path) -> list[Path]:
    """Histograms of ``rms_z1`` and ``updates``; the worst run's trajectories.

    The worst run's figure shows the applied torque at the actuator's scale
    (+-u_max) and, in its own panel, the held command ``u_c`` on a
    symmetric-log axis, so a command far beyond ``u_max`` does not flatten
    the applied input to a line.
    """
    plt = _plt()
    folder = Path(folder)
    out: list[Path] = []
    ok = df[df["status"] == "ok"]
    n_div = int((df["status"] == "diverged").sum())
    n_err = int((df["status"] == "error").sum())
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, m in zip(axes, ("rms_z1", "updates"), strict=True):
        vals = ok[m].to_numpy(float)
        vals = vals[np.isfinite(vals)]
        if vals.size:
            ax.hist(vals, bins=min(40, max(5, vals.size // 5)), color="tab:blue", alpha=0.8)
            med = float(np.median(vals))
            ax.axvline(med, color="k", ls="--", lw=1.0, label=f"median {med:.3g}")
            ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel(metric_label(m))
        ax.set_ylabel("runs (count)")
        ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"Monte Carlo over the plant: {len(df)} runs, {len(ok)} finished, "
        f"{n_div} diverged, {n_err} failed"
    )
    fig.tight_layout()
    out.append(_save(fig, folder / "montecarlo_hist.png"))
    row = worst_row(df)
    if row is not None:
        overrides = json.loads(row["overrides"])
        cfg = config_from_dict(apply_overrides(base, overrides))
        res = simulate(cfg)
        if cfg.n_joints > 1:  # several joints: the per-joint figures of the worst run
            out += multijoint_figures(res, folder / "montecarlo_worst")
            return out
        u_max = float(cfg.saturation.u_max)
        saturating = cfg.saturation.kind != "none"
        fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
        axes[0].plot(res.t, res.yd[:, 0], "k--", lw=1.2, label="$y_d$ (reference)")
        axes[0].plot(res.t, res.x[:, 0], color="tab:blue", lw=1.2, label="$q$")
        axes[0].set_ylabel("link angle (rad)")
        axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        axes[1].plot(res.t, res.z1, color="tab:blue", lw=1.0)
        axes[1].set_ylabel("tracking error\n$z_1 = q - y_d$ (rad)")
        axes[2].plot(res.t, res.u, color="tab:green", lw=1.0, label="$u$ (applied)")
        axes[3].plot(res.t, res.u_c, color="tab:blue", lw=1.0, label="$u_c$ (held command)")
        if saturating:
            for ax in (axes[2], axes[3]):
                ax.axhline(u_max, color="tab:red", ls="--", lw=0.8, label=rf"$\pm u_{{max}}$ = {u_max:g} N m")
                ax.axhline(-u_max, color="tab:red", ls="--", lw=0.8)
            axes[2].set_ylim(-1.15 * u_max, 1.15 * u_max)
        peak_uc = float(np.max(np.abs(res.u_c))) if res.u_c.size else 0.0
        if saturating and command_axis(axes[3], [res.u_c], u_max):
            axes[3].set_ylabel("held command (N m;\nlog beyond $\\pm u_{max}$)")
        else:
            axes[3].set_ylabel("held command (N m)")
        axes[2].set_ylabel("applied torque (N m)")
        for ax in (axes[2], axes[3]):
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        axes[3].set_xlabel("time $t$ (s)")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        what = (
            f"diverged at t = {res.t_end:.4g} s ({res.diverged_signal})"
            if res.status != "ok"
            else f"RMS $z_1$ = {res.metrics['rms_z1']:.4g} rad"
        )
        drawn = ", ".join(
            f"{k.split('.', 1)[1]} = {v:.4g}" if isinstance(v, float) else f"{k.split('.', 1)[1]} = {v}"
            for k, v in overrides.items()
            if k.startswith("plant.")
        )
        fig.suptitle(
            f"Worst run {int(row['run_id'])}: {what}; largest held command $|u_c|$ = {peak_uc:.3g} N m"
            + (f"\nits plant: {drawn}" if drawn else "")
        )
        fig.tight_layout()
        out.append(_save(fig, folder / "montecarlo_worst.png"))
    return out


def pareto_mask(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points not dominated when both ``a`` and ``b`` are minimised."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    keep = np.zeros(a.size, dtype=bool)
    for i in range(a.size):
        if not (np.isfinite(a[i]) and np.isfinite(b[i])):
            continue
        dom = (a <= a[i]) & (b <= b[i]) & ((a < a[i]) | (b < b[i]))
        keep[i] = not dom.any()
    return keep


def _objective_name(history) -> str | None:
    """The metric the tuning minimised: the column equal to ``objective`` on every feasible row."""
    fe = history[history["feasible"].astype(bool)]
    if not len(fe) or "objective" not in fe:
        return None
    obj = fe["objective"].to_numpy(float)
    for name in METRIC_LABELS:
        if name in fe and np.allclose(fe[name].to_numpy(float), obj, rtol=1e-12, atol=0.0, equal_nan=True):
            return name
    return None


def tune_figures(history, folder: str | Path) -> list[Path]:
    """Search history and Pareto front (``updates`` vs ``rms_z1``, feasible evaluations)."""
    plt = _plt()
    folder = Path(folder)
    out: list[Path] = []
    h = history
    fig, ax = plt.subplots(figsize=(7, 3.8))
    F = h["F"].to_numpy(float)
    feas = h["feasible"].to_numpy(bool)
    ax.semilogy(h["eval_id"][feas], F[feas], "o", ms=3, label="feasible")
    ax.semilogy(h["eval_id"][~feas], F[~feas], "x", ms=3, c="r", label="penalised")
    ax.semilogy(h["eval_id"], np.minimum.accumulate(F), "k-", label="best so far")
    ax.set_xlabel("evaluation number")
    obj = _objective_name(h)
    ax.set_ylabel(f"F: {metric_label(obj)},\nor a penalty" if obj else "F: objective, or a penalty")
    ax.set_title("Search history (infeasible evaluations are penalised above all feasible ones)", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(True, alpha=0.3)
    out.append(_save(fig, folder / "tune_history.png"))
    fig, ax = plt.subplots(figsize=(6, 4.5))
    fe = h[feas]
    if len(fe):
        a, b = fe["updates"].to_numpy(float), fe["rms_z1"].to_numpy(float)
        mask = pareto_mask(a, b)
        ax.plot(a, b, "o", ms=3, alpha=0.5, label="feasible")
        order = np.argsort(a[mask])
        ax.plot(a[mask][order], b[mask][order], "r.-", label="Pareto front")
        ax.legend(loc="best", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no feasible evaluation", transform=ax.transAxes, ha="center", color="0.4")
    ax.set_xlabel(metric_label("updates"))
    ax.set_ylabel(metric_label("rms_z1"))
    ax.set_title("Feasible evaluations: updates against tracking error", fontsize=10)
    ax.grid(True, alpha=0.3)
    out.append(_save(fig, folder / "tune_pareto.png"))
    return out
