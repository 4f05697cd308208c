"""Figures of a run with several joints (matplotlib, Agg canvas, no pyplot state).

:func:`multijoint_figures` writes four figures, one panel per joint (actuator):

* ``joints_tracking`` -- link angle ``q_i`` and reference ``y_d,i``;
* ``joints_error`` -- tracking error ``z1_i = q_i - y_d,i``, with the joint's RMS
  and largest error over the second half in the panel title;
* ``joints_input`` -- held command ``u_c,i`` and applied torque ``u_i``, with the
  saturation limits ``+-u_max,i`` dashed;
* ``joints_updates`` -- the update instants of every actuator (one row of
  ticks each, coloured by cause, with its count), and their inter-event times.

:meth:`flexjoint.sim.result.SimResult.save` calls it for runs of more than one
joint. Long series are thinned for display (:func:`flexjoint.plots.thin`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from .plots import (
    _RC,
    CAUSE_COLORS,
    MAX_EVENTS,
    _check_types,
    _line,
    _mark_end,
    _new_figure,
    _plural,
    save_figure,
    thin,
)
from .triggers.base import CAUSES

__all__ = ["multijoint_figures", "FIGURE_STEMS"]

#: File stems of the figures, in the order written.
FIGURE_STEMS = ("joints_tracking", "joints_error", "joints_input", "joints_updates")


def _limits(res: Any, n: int) -> np.ndarray | None:
    sat = res.config.saturation
    if getattr(sat, "kind", "none") == "none":
        return None
    if hasattr(sat, "limits"):
        return np.asarray(sat.limits(n), dtype=float)
    return np.full(n, float(sat.u_max))


def _tail_metrics(t: np.ndarray, z: np.ndarray, t_end: float) -> tuple[float, float]:
    """RMS of ``z`` over the run and its largest magnitude over the second half."""
    if not len(z):
        return float("nan"), float("nan")
    tail = t >= 0.5 * t_end
    rms = float(np.sqrt(np.mean(z * z)))
    mx = float(np.max(np.abs(z[tail]))) if tail.any() else float("nan")
    return rms, mx


def _joint_panels(res: Any, n: int, title: str, draw: Callable[[Any, int], tuple[np.ndarray, str]],
                  legend_cols: int = 0) -> Any:
    """One panel per joint, stacked over a shared time axis.

    ``draw(ax, i)`` draws joint ``i``'s curves in ``ax`` and returns the series
    whose last point marks where a diverged run stopped, and the panel's y
    label. ``legend_cols``: the first panel's legend above it in that many
    columns (0: none). ``title`` follows the run's name in the figure title.
    """
    fig, axes = _new_figure(n, 1, height=1.7 if n > 3 else 2.2, width=7.5)
    for i in range(n):
        ax = axes[i, 0]
        y, ylabel = draw(ax, i)
        _mark_end(ax, res, res.t, y, "tab:red", text=i == 0, xmax=_xmax(res))
        ax.set_ylabel(ylabel)
    if legend_cols:
        axes[0, 0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncols=legend_cols, frameon=False)
    fig.suptitle(f"{_name(res)}: {title}", fontsize=10)
    axes[-1, 0].set_xlabel("time (s)")
    return fig


def _tracking(res: Any, n: int) -> Any:
    t = res.t

    def draw(ax: Any, i: int) -> tuple[np.ndarray, str]:
        _line(ax, t, res.yd[:, i, 0], color="0.45", lw=1.6, ls="--", label="reference $y_{d}$")
        _line(ax, t, res.x[:, i], color="tab:blue", lw=1.0, label="link angle $q$")
        return res.x[:, i], f"$q_{{{i + 1}}}$ (rad)"

    return _joint_panels(res, n, "joint tracking", draw, legend_cols=2)


def _error(res: Any, n: int) -> Any:
    t = res.t
    z = res.z1
    t_end = float(res.config.sim.t_end)

    def draw(ax: Any, i: int) -> tuple[np.ndarray, str]:
        _line(ax, t, z[:, i], color="tab:blue", lw=1.0)
        ax.axhline(0.0, color="0.5", lw=0.6)
        rms, tail = _tail_metrics(t, z[:, i], t_end)
        ax.set_title(f"joint {i + 1}: RMS {rms:.3g} rad, largest over the second half {tail:.3g} rad",
                     fontsize=8, loc="left")
        return z[:, i], f"$z_{{1,{i + 1}}}$ (rad)"

    return _joint_panels(res, n, "tracking errors $z_1 = q - y_d$", draw)


def _input(res: Any, n: int) -> Any:
    t = res.t
    lim = _limits(res, n)

    def draw(ax: Any, i: int) -> tuple[np.ndarray, str]:
        _line(ax, t, res.u_c[:, i], color="tab:orange", lw=1.0, label="held command $u_c$")
        _line(ax, t, res.u[:, i], color="tab:blue", lw=0.9, label="applied $u$")
        if lim is not None:
            for s in (1.0, -1.0):
                ax.axhline(s * lim[i], color="tab:red", lw=0.9, ls="--",
                           label="limit $\\pm u_{max}$" if s > 0 else None)
            # keep the limits in view, but do not let a wild command flatten the panel
            finite = res.u[:, i][np.isfinite(res.u[:, i])]
            top = max(lim[i], float(np.max(np.abs(finite))) if finite.size else lim[i]) * 1.15
            ax.set_ylim(-top, top)
        return res.u[:, i], f"$u_{{{i + 1}}}$ (N m)"

    return _joint_panels(res, n, "actuator torques", draw, legend_cols=3)


def _updates(res: Any, n: int) -> Any:
    fig, axes = _new_figure(2, 1, height=2.6, width=7.5)
    ax, ax2 = axes[0, 0], axes[1, 0]
    t = res.t
    cause = res.cause
    seen: set[str] = set()
    total = 0
    Ts = float(res.config.sim.sample_period)
    for i in range(n):
        idx = np.flatnonzero(cause[:, i])
        total += idx.size
        if idx.size:
            keep = thin(idx.size, None, MAX_EVENTS)
            ii = idx[keep]
            for code in np.unique(cause[ii, i]):
                name = CAUSES[int(code)]
                m = cause[ii, i] == code
                ax.scatter(t[ii[m]], np.full(m.sum(), i + 1), marker="|", s=60, linewidths=0.8,
                           color=CAUSE_COLORS.get(name, "tab:gray"),
                           label=name if name not in seen else None, rasterized=bool(m.sum() > 300))
                seen.add(name)
            if idx.size > 1:
                dt = np.diff(idx) * Ts * float(getattr(res.config.sim, "record_every", 1))
                k = thin(dt.size, dt, MAX_EVENTS)
                ax2.scatter(t[idx[1:]][k], dt[k], s=7, linewidths=0, label=f"actuator {i + 1}",
                            rasterized=bool(k.size > 300))
        ax.text(1.005, i + 1, _plural(int(idx.size), "update"), transform=ax.get_yaxis_transform(),
                va="center", fontsize=8)
    ax.set_yticks(range(1, n + 1))
    ax.set_ylim(0.4, n + 0.6)
    ax.set_ylabel("actuator")
    sent = res.metrics.get("updates") if isinstance(getattr(res, "metrics", None), dict) else None
    both = f", {sent} transmissions" if sent is not None and sent != total else ""
    ax.set_title(f"{_name(res)}: actuator updates ({total} in all{both})", loc="left")
    if seen:
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), ncols=len(seen), fontsize=7, frameon=False)
    ax2.set_ylabel("time since the\nprevious update (s)")
    ax2.set_xlabel("time (s)")
    if ax2.collections:
        vals = np.concatenate([c.get_offsets()[:, 1] for c in ax2.collections])
        if vals.size and vals.min() > 0 and vals.max() / vals.min() > 50:
            ax2.set_yscale("log")
        ax2.legend(loc="upper right", ncols=min(n, 3), fontsize=7)
    else:
        ax2.text(0.5, 0.5, "fewer than two updates per actuator", transform=ax2.transAxes, ha="center",
                 va="center", color="0.4")
    return fig


def _xmax(res: Any) -> float:
    """Right end of the time axis: the horizon, or where a diverged run stopped."""
    return float(res.t_end) if res.status == "diverged" else float(res.config.sim.t_end)


def _name(res: Any) -> str:
    return str(res.info.get("run_name", res.config.name))


def multijoint_figures(result: Any, outdir: str | Path, fmt: Sequence[str] | str = ("png",)) -> list[Path]:
    """Write the figures of a run of several joints (module docstring); return the file paths.

    Parameters
    ----------
    result : SimResult
        A run with ``n > 1`` joints (per-joint arrays).
    outdir : str or Path
        Folder (created if needed).
    fmt : sequence of {"png", "svg"}
        File types.
    """
    types = _check_types(fmt)
    n = int(result.u_hat.shape[1]) if result.u_hat.ndim == 2 else 1
    if n < 2:
        raise ValueError("multijoint_figures needs a run of several joints (use flexjoint.plots.plot_run)")
    paths: list[Path] = []
    with matplotlib.rc_context(_RC):
        for stem, make in zip(FIGURE_STEMS, (_tracking, _error, _input, _updates), strict=True):
            fig = make(result, n)
            paths += save_figure(fig, outdir, stem, types)
    return paths
