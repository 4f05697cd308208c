"""Figures of simulation results (matplotlib, Agg canvas, no pyplot state).

Every function builds :class:`matplotlib.figure.Figure` objects on an Agg
canvas directly: nothing is registered with ``pyplot``, no window opens and
``plt.show()`` is never called, so the module is safe in scripts, tests,
worker processes and notebooks alike. Functions that write files save each
figure in the file types asked for (:data:`FIGURE_TYPES`) and return the figures.

* :func:`plot_run` -- one run's trajectory figures (``tracking``, ``error``,
  ``input``, ``updates``), written by :meth:`SimResult.save` (PNG by default;
  fixed margins instead of a layout engine, which is most of what it saves).
* :func:`overview` -- a four-panel overlay of several runs.
* :func:`paper_figures` -- the paper's Figs. 1-5 (Section IV) for a set of runs.

Long series are thinned for display to at most :data:`MAX_POINTS` points per
line, keeping each bucket's minimum and maximum so that peaks stay visible.
A run that diverged is drawn up to where it stopped, marked with an ``x``, a
dotted vertical line and the note ``diverged at t=..., <signal>``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from .io import atomic_file
from .triggers.base import CAUSES

__all__ = [
    "MAX_POINTS",
    "METRIC_LABELS",
    "metric_label",
    "command_axis",
    "CAUSE_COLORS",
    "FIGURE_TYPES",
    "plot_run",
    "overview",
    "paper_figures",
    "thin",
    "save_figure",
    "write_figure",
]

#: Axis labels of the scalar metrics (``flexjoint.metrics``), for people, with units.
METRIC_LABELS = {
    "rms_z1": "RMS tracking error $z_1$ (rad)",
    "max_abs_z1": "largest tracking error $|z_1|$ (rad)",
    "max_abs_z1_tail": "largest $|z_1|$ over the second half (rad)",
    "iae_z1": "integral of $|z_1|$ (rad s)",
    "updates": "actuator updates (count)",
    "min_inter_event_s": "shortest time between updates (s)",
    "mean_inter_event_s": "mean time between updates (s)",
    "max_abs_u": "largest applied torque $|u|$ (N m)",
    "max_abs_uc": "largest held command $|u_c|$ (N m)",
    "saturated_fraction": "share of samples with $|u_c| > u_{max}$ (-)",
}


def metric_label(name: str) -> str:
    """Axis label of metric ``name`` (the name itself for an unknown one)."""
    return METRIC_LABELS.get(name, name)


#: Most points drawn per line (min/max envelope beyond that).
MAX_POINTS = 5000
#: Most update markers drawn per run.
MAX_EVENTS = 4000
#: Colour of each update cause (index = cause code of ``triggers.CAUSES``).
CAUSE_COLORS = {
    "initial": "black",
    "periodic": "tab:gray",
    "internal": "tab:blue",
    "external": "tab:orange",
    "both": "tab:red",
}
_RUN_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
               "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
#: Line styles of the runs in the paper's figures (with the colours: tellable apart in grey print).
_RUN_STYLES = ("-", "--", "-.", ":")
_RC = {"svg.fonttype": "none", "path.simplify": True, "font.size": 9, "axes.titlesize": 10,
       "legend.fontsize": 8, "axes.grid": True, "grid.alpha": 0.3}
_DPI = 110
#: File types the figures can be written as.
FIGURE_TYPES = ("png", "svg")
#: Marker collections larger than this are embedded as bitmaps in the SVG files.
_RASTER_ABOVE = 300


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def thin(n: int, y: np.ndarray | None = None, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ~``max_points`` rows that keep ``y``'s min/max envelope.

    Parameters
    ----------
    n : int
        Number of rows.
    y : ndarray, shape (n,), optional
        Series whose per-bucket minimum and maximum are kept; without it the
        rows are taken evenly.
    max_points : int
        Target number of rows (>= 4).

    Returns
    -------
    ndarray of int
        Sorted unique row indices, always including the first and last row.
    """
    if n <= max_points:
        return np.arange(n)
    nb = max(max_points // 2, 2)
    if y is None:
        return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))
    b = -(-n // nb)  # bucket size (ceil)
    pad = nb * b - n
    yy = np.asarray(y, dtype=float)
    yy = np.where(np.isfinite(yy), yy, 0.0)
    if pad:
        yy = np.concatenate([yy, np.full(pad, yy[-1])])
    blocks = yy.reshape(nb, b)
    off = np.arange(nb) * b
    idx = np.concatenate([off + blocks.argmin(axis=1), off + blocks.argmax(axis=1), [0, n - 1]])
    return np.unique(np.minimum(idx, n - 1))


def _line(ax, t: np.ndarray, y: np.ndarray, **kw: Any):
    i = thin(len(t), y)
    return ax.plot(t[i], y[i], **kw)[0]


#: Margins of the single-run figures (inches): left, right, top, bottom, gap between panels.
#: Fixed instead of a layout engine: its text measuring cost more than drawing the figure.
_MARGINS_IN = (0.95, 0.25, 0.40, 0.55, 0.22)


def _new_figure(nrows: int = 1, ncols: int = 1, *, height: float = 3.0, width: float = 7.0,
                sharex: bool = True, fixed: bool = False) -> tuple[Figure, np.ndarray]:
    """A figure on its own Agg canvas; ``fixed`` margins (:data:`_MARGINS_IN`) or constrained layout."""
    h = height * nrows
    fig = Figure(figsize=(width, h), layout=None if fixed else "constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    if fixed:
        left, right, top, bottom, gap = _MARGINS_IN
        panel = (h - top - bottom - gap * (nrows - 1)) / nrows
        fig.subplots_adjust(left=left / width, right=1.0 - right / width, top=1.0 - top / h,
                            bottom=bottom / h, hspace=gap / panel)
    return fig, axes


def _check_types(formats: Sequence[str]) -> tuple[str, ...]:
    """``formats`` as a tuple, or ``ValueError`` unless it is a non-empty subset of :data:`FIGURE_TYPES`."""
    types = (formats,) if isinstance(formats, str) else tuple(formats)
    if not types or any(f not in FIGURE_TYPES for f in types):
        raise ValueError(f"figure formats must be some of {', '.join(FIGURE_TYPES)} (got {formats!r})")
    return types


def write_figure(fig: Figure, path: str | Path, *, dpi: int = _DPI,
                 bbox_inches: str | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically and durably; the file type is the suffix.

    The one figure writer of the package (run figures, job figures, the suite's and the
    network study's): :func:`flexjoint.io.atomic_file` (a reader never sees half a file,
    an interrupted write leaves the old one). ``dpi`` in dots per inch; ``bbox_inches``
    as :meth:`matplotlib.figure.Figure.savefig` takes it (``"tight"`` crops to the drawn
    content). The suffix must be one of :data:`FIGURE_TYPES` (``ValueError`` otherwise).
    The same figure written twice gives the same bytes (SVG included).
    """
    path = Path(path)
    (ext,) = _check_types((path.suffix[1:],))
    # the same figure gives the same bytes: no date in the SVG metadata, and its element ids
    # drawn from a fixed salt instead of a random one
    rc = {"svg.fonttype": "none", "path.simplify": True, "svg.hashsalt": "flexjoint"}
    metadata = {"Date": None} if ext == "svg" else None
    with matplotlib.rc_context(rc), atomic_file(path) as tmp:
        fig.savefig(tmp, format=ext, dpi=dpi, bbox_inches=bbox_inches, metadata=metadata)
    return path


def save_figure(fig: Figure, folder: str | Path, stem: str,
                formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Write ``fig`` as ``<folder>/<stem>.<ext>`` for each of ``formats``; return the paths.

    ``formats`` holds file types of :data:`FIGURE_TYPES`; an unknown one is a ``ValueError``.
    Each file is written by :func:`write_figure`.
    """
    formats = _check_types(formats)
    paths = []
    for ext in formats:
        paths.append(write_figure(fig, Path(folder) / f"{stem}.{ext}"))
        # the layout is computed once: keep the axes where the first save put them
        fig.set_layout_engine("none")
    return paths


def _label(res: Any) -> str:
    return str(res.info.get("run_name", res.config.name)) if hasattr(res, "info") else "run"


def _horizon(results: Sequence[Any]) -> float:
    return max(float(r.config.sim.t_end) for r in results)


def _diverged_note(res: Any) -> str:
    sig = f", {res.diverged_signal}" if res.diverged_signal else ""
    return f"diverged at t={res.t_end:.4g} s{sig}"


def _run_label(res: Any, label: str) -> str:
    return f"{label} ({_diverged_note(res)})" if res.status == "diverged" else label


def _mark_end(ax, res: Any, t: np.ndarray, y: np.ndarray, color: str, slot: int = 0,
              text: bool = True, xmax: float | None = None) -> None:
    """Mark where a diverged run stopped: an x, a dotted line, and a note.

    ``xmax`` is the right end of the time axis (default: the configured horizon).
    """
    if res.status != "diverged":
        return
    if len(t):
        ax.plot(t[-1], y[-1], marker="x", color=color, ms=8, mew=2, ls="none", zorder=5)
    ax.axvline(res.t_end, color=color, ls=":", lw=1.0)
    if text:
        right = res.t_end > 0.6 * (float(res.config.sim.t_end) if xmax is None else xmax)
        note = f"{_diverged_note(res)} " if right else f" {_diverged_note(res)}"
        ax.text(res.t_end, 0.96 - 0.09 * slot, note, transform=ax.get_xaxis_transform(),
                ha="right" if right else "left", va="top", color=color, fontsize=8)


def _keep_ylim(ax, arrays: Sequence[np.ndarray], pad: float = 0.08) -> None:
    """Limit the y range to ``arrays`` (the finished runs) when others blew up."""
    vals = [np.asarray(a)[np.isfinite(a)] for a in arrays if len(a)]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    lo = min(float(v.min()) for v in vals)
    hi = max(float(v.max()) for v in vals)
    span = hi - lo if hi > lo else max(abs(hi), 1e-12)
    cur_lo, cur_hi = ax.get_ylim()
    if (cur_hi - cur_lo) > 3.0 * span * (1 + 2 * pad):
        ax.set_ylim(lo - pad * span, hi + pad * span)


def _saturating(res: Any) -> bool:
    return getattr(res.config.saturation, "kind", "none") != "none"


def _event_data(res: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Update instants (s), inter-event times (s, NaN for the first), cause codes."""
    idx = np.flatnonzero(res.cause)
    te = res.t[idx]
    dt = np.full(te.shape, np.nan)
    if te.size > 1:
        # whole numbers of samples times T_s: no rounding noise between equal gaps
        dt[1:] = np.diff(idx) * float(res.config.sim.sample_period)
    return te, dt, res.cause[idx].astype(np.int64)


def _event_panel(ax, res: Any, *, by_cause: bool = True, color: str = "tab:blue",
                 label: str | None = None, marker: str = "o") -> bool:
    """Inter-event time at each update instant; returns whether anything was drawn."""
    te, dt, cz = _event_data(res)
    ok = np.isfinite(dt)
    if not ok.any():
        return False
    te, dt, cz = te[ok], dt[ok], cz[ok]
    keep = thin(len(te), dt, MAX_EVENTS)
    thinned = len(keep) < len(te)
    te, dt, cz = te[keep], dt[keep], cz[keep]
    if by_cause:
        for code in np.unique(cz):
            name = CAUSES[int(code)]
            m = cz == code
            n_all = int(np.count_nonzero(res.cause == code))
            ax.scatter(te[m], dt[m], s=9, color=CAUSE_COLORS.get(name, "tab:gray"),
                       label=f"{name} ({n_all})", marker=marker, linewidths=0,
                       rasterized=bool(m.sum() > _RASTER_ABOVE))
    else:
        ax.scatter(te, dt, s=9, color=color, label=label, marker=marker, linewidths=0,
                   rasterized=len(te) > _RASTER_ABOVE)
    if dt.size and dt.min() > 0 and dt.max() / dt.min() > 50:
        ax.set_yscale("log")
    if thinned:
        # above the panel's right end, beside the title: never over the data (once per panel)
        note = "markers thinned for display"
        if not any(t.get_text() == note for t in ax.texts):
            ax.text(1.0, 1.01, note, transform=ax.transAxes, ha="right", va="bottom", fontsize=7,
                    color="0.4")
    return True


def _empty_note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _plural(n: int, word: str) -> str:
    """``"1 update"``, ``"2 updates"``."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _legend_outside(ax, **kw: Any) -> None:
    """Legend to the right of the axes, where it cannot cover the data."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kw)


def _figure_legend(fig: Figure, axes: Sequence[Any], ncols: int = 2) -> None:
    """One legend above all panels for the labelled lines of ``axes`` (first label wins)."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside upper center",
                   ncols=max(1, min(ncols, len(seen))))


def _reference_curve(res: Any, horizon: float, n: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    """``y_d`` over the whole horizon from the run's reference (also when the run stopped early)."""
    t = np.linspace(0.0, horizon, n)
    return t, np.array([float(res.config.reference(float(ti))[0]) for ti in t])


def _tick_text(v: float, _pos: Any = None) -> str:
    """``10``, ``1000``, ``1e5``: plain numbers, powers of ten beyond 1e4."""
    if abs(v) >= 1e5:
        return f"{v:.0e}".replace("e+0", "e").replace("e+", "e")
    return f"{v:g}"


def command_axis(ax, values: Sequence[np.ndarray], u_max: float) -> bool:
    """Symmetric-log y axis for commands (linear within +-u_max) when one is far beyond ``u_max``.

    Parameters
    ----------
    ax : Axes
        The panel.
    values : sequence of ndarray
        The command series drawn in it, N m.
    u_max : float
        Actuator limit, N m.

    Returns
    -------
    bool
        Whether the axis was switched to the symmetric-log scale.
    """
    peaks = [float(np.max(np.abs(v[np.isfinite(v)]))) for v in values if np.isfinite(v).any()]
    if not peaks or max(peaks) <= 20.0 * u_max:
        return False
    ax.set_yscale("symlog", linthresh=u_max, linscale=1.0)
    top = int(np.ceil(np.log10(max(peaks))))
    lo = int(np.floor(np.log10(u_max))) + 1
    step = 1 if top - lo < 4 else 2
    decades = [10.0**k for k in range(top, lo - 1, -step)][::-1]  # the top decade is a tick
    ax.set_yticks([-d for d in decades[::-1]] + [0.0] + decades)
    ax.set_ylim(-(10.0**top), 10.0**top)  # the whole peak in view
    ax.yaxis.set_major_formatter(FuncFormatter(_tick_text))
    return True


# ---------------------------------------------------------------------------
# one run
# ---------------------------------------------------------------------------
def plot_run(result: Any, folder: str | Path, formats: Sequence[str] = ("png",)) -> dict[str, Figure]:
    """Write one run's trajectory figures into ``folder`` (PNG by default).

    Figures: ``tracking`` (q and y_d, rad), ``error`` (z1, rad), ``input``
    (u_hat and u_c, then the applied u with +-u_max under a saturating
    actuator, N m) and ``updates`` (update instants by cause, inter-event
    times, s). The margins are fixed (no layout engine): the legends sit
    inside the panels, where they cover the fewest points.

    Parameters
    ----------
    result : SimResult
        The run.
    folder : str or Path
        Existing or new folder to write into.
    formats : sequence of str
        File types to write, some of :data:`FIGURE_TYPES` (default ``("png",)``;
        ``("png", "svg")`` for both). SVG roughly doubles the time.

    Returns
    -------
    dict of str to Figure
        The figures by file stem.
    """
    formats = _check_types(formats)  # before drawing anything
    folder = Path(folder)
    res = result
    label = _label(res)
    t = res.t
    horizon = float(res.config.sim.t_end)
    title = f"{label}: {res.status}"
    if res.status == "diverged":
        title += f" ({_diverged_note(res)})"
        if 0.0 < res.t_end < 0.2 * horizon:  # an early stop: show what there is, not an empty axis
            horizon = 1.25 * float(res.t_end)
    figs: dict[str, Figure] = {}
    with matplotlib.rc_context(_RC):
        # tracking
        fig, ax = _new_figure(1, 1, fixed=True)
        a = ax[0, 0]
        _line(a, t, res.yd[:, 0], color="k", ls="--", lw=1.2, label="$y_d$")
        _line(a, t, res.x[:, 0], color="tab:blue", lw=1.2, label="$q$")
        if len(t):
            _mark_end(a, res, t, res.x[:, 0], "tab:red", xmax=horizon)
        a.set(xlabel="time $t$ (s)", ylabel="link angle (rad)", title=f"Tracking -- {title}",
              xlim=(0, horizon))
        a.legend(loc="best")
        figs["tracking"] = fig

        # error
        fig, ax = _new_figure(1, 1, fixed=True)
        a = ax[0, 0]
        z1 = res.z1
        _line(a, t, z1, color="tab:blue", lw=1.0, label="$z_1 = q - y_d$")
        _mark_end(a, res, t, z1, "tab:red", xmax=horizon)
        a.set(xlabel="time $t$ (s)", ylabel="tracking error $z_1$ (rad)",
              title=f"Tracking error -- {title}", xlim=(0, horizon))
        a.legend(loc="best")
        figs["error"] = fig

        # input
        fig, ax = _new_figure(2, 1, height=2.6, fixed=True)
        a0, a1 = ax[0, 0], ax[1, 0]
        _line(a0, t, res.u_hat, color="tab:gray", lw=0.8, label=r"$\hat u_c$ (control law)")
        _line(a0, t, res.u_c, color="tab:blue", lw=1.0, label="$u_c$ (held command)")
        _line(a1, t, res.u, color="tab:green", lw=1.0, label="$u$ (applied)")
        if _saturating(res):
            umax = float(res.config.saturation.u_max)
            for a_ in (a0, a1):
                a_.axhline(umax, color="tab:red", ls="--", lw=0.8, label=r"$\pm u_{max}$")
                a_.axhline(-umax, color="tab:red", ls="--", lw=0.8)
        _mark_end(a0, res, t, res.u_hat, "tab:red", xmax=horizon)
        _mark_end(a1, res, t, res.u, "tab:red", text=False, xmax=horizon)
        ylab = "command (N m)"
        if _saturating(res) and command_axis(a0, [res.u_hat, res.u_c], float(res.config.saturation.u_max)):
            ylab = "command (N m;\nlog beyond $\\pm u_{max}$)"
        a0.set(ylabel=ylab, title=f"Control input -- {title}", xlim=(0, horizon))
        a1.set(xlabel="time $t$ (s)", ylabel="applied torque $u$ (N m)")
        a0.legend(loc="best")
        a1.legend(loc="best")
        figs["input"] = fig

        # updates
        fig, ax = _new_figure(2, 1, height=2.4, fixed=True)
        a0, a1 = ax[0, 0], ax[1, 0]
        te, _, cz = _event_data(res)
        present = [int(c) for c in np.unique(cz)]
        for row, code in enumerate(present):
            name = CAUSES[code]
            tt = te[cz == code]
            keep = thin(len(tt), None, MAX_EVENTS)
            a0.vlines(tt[keep], row + 0.6, row + 1.4, color=CAUSE_COLORS.get(name, "tab:gray"),
                      lw=0.8, label=f"{name} ({tt.size})", rasterized=len(keep) > _RASTER_ABOVE)
        a0.set_yticks(range(1, len(present) + 1), [CAUSES[c] for c in present])
        a0.set_ylim(0.3, len(present) + 0.7)
        a0.grid(False, axis="y")
        a0.set(ylabel="cause", xlim=(-0.01 * horizon, horizon),
               title=f"Actuator updates -- {label}: {_plural(te.size, 'update')}")
        if present:
            a0.legend(loc="upper right", ncols=min(len(present), 5))
        if not _event_panel(a1, res):
            _empty_note(a1, "fewer than two updates")
        else:
            a1.legend(loc="best")
        _mark_end(a1, res, np.array([]), np.array([]), "tab:red", xmax=horizon)
        a1.set(xlabel="time $t$ (s)", ylabel="inter-event time (s)")
        figs["updates"] = fig

        for stem, f in figs.items():
            save_figure(f, folder, stem, formats)
    return figs


# ---------------------------------------------------------------------------
# several runs
# ---------------------------------------------------------------------------
def _as_list(results: Any) -> list[Any]:
    if hasattr(results, "t") and hasattr(results, "config"):
        return [results]
    if isinstance(results, Mapping):
        return list(results.values())
    return list(results)


def overview(results: Any, labels: Sequence[str] | None = None) -> Figure:
    """Four-panel overlay of several runs: q and y_d, z1, applied u, inter-event times.

    One legend, to the right of the panels (it never covers the data).

    Parameters
    ----------
    results : SimResult or sequence of SimResult (or a dict label -> SimResult)
        The runs to overlay.
    labels : sequence of str, optional
        Legend labels (default: the run names, or the dict's keys).

    Returns
    -------
    Figure
    """
    if isinstance(results, Mapping) and labels is None:
        labels = [str(k) for k in results]
    runs = _as_list(results)
    if not runs:
        raise ValueError("overview needs at least one result")
    if labels is None:
        labels = [_label(r) for r in runs]
    if len(labels) != len(runs):
        raise ValueError(f"got {len(labels)} labels for {len(runs)} results")
    horizon = _horizon(runs)
    ok_runs = [r for r in runs if r.status == "ok"]
    with matplotlib.rc_context(_RC):
        fig, ax = _new_figure(4, 1, height=2.2, width=10.0)
        aq, az, au, ae = ax[:, 0]
        ref = max(runs, key=lambda r: len(r.t))
        t_ref, yd_ref = _reference_curve(ref, horizon)
        _line(aq, t_ref, yd_ref, color="k", ls="--", lw=1.2, label="$y_d$ (reference)")
        slot = 0
        any_events = False
        for i, (r, lab) in enumerate(zip(runs, labels, strict=True)):
            c = _RUN_COLORS[i % len(_RUN_COLORS)]
            rl = _run_label(r, lab)
            _line(aq, r.t, r.x[:, 0], color=c, lw=1.0, label=rl)
            _line(az, r.t, r.z1, color=c, lw=1.0)
            _line(au, r.t, r.u, color=c, lw=1.0)
            any_events |= _event_panel(ae, r, by_cause=False, color=c)
            if r.status == "diverged":
                _mark_end(aq, r, r.t, r.x[:, 0], c, slot, text=False)
                _mark_end(az, r, r.t, r.z1, c, slot, text=False)
                _mark_end(au, r, r.t, r.u, c, slot, text=False)
                slot += 1
        umaxes = sorted({float(r.config.saturation.u_max) for r in runs if _saturating(r)})
        for um in umaxes:
            au.axhline(um, color="tab:red", ls="--", lw=0.8, label=rf"$\pm u_{{max}}$ = {um:g} N m")
            au.axhline(-um, color="tab:red", ls="--", lw=0.8)
        if ok_runs and len(ok_runs) < len(runs):
            _keep_ylim(aq, [yd_ref] + [r.x[:, 0] for r in ok_runs])
            _keep_ylim(az, [r.z1 for r in ok_runs])
            _keep_ylim(au, [r.u for r in ok_runs] + [np.array(umaxes + [-u for u in umaxes])])
        aq.set(ylabel="link angle $q$ (rad)", title="Tracking", xlim=(0, horizon))
        az.set(ylabel="$z_1 = q - y_d$ (rad)", title="Tracking error")
        au.set(ylabel="applied $u$ (N m)", title="Control input")
        ae.set(xlabel="time $t$ (s)", ylabel="inter-event time (s)", title="Actuator updates")
        if not any_events:
            _empty_note(ae, "fewer than two updates")
        handles, names = aq.get_legend_handles_labels()
        h_u, n_u = au.get_legend_handles_labels()
        fig.legend(handles + h_u, names + n_u, loc="outside right upper")
    return fig


def _estimate_names() -> tuple[str, ...]:
    return ("rho1_hat", "rho2_hat", "rho3_hat")


def _is_event_triggered(res: Any) -> bool:
    return getattr(res.config.trigger, "NAME", "periodic") != "periodic"


def _rms_label(res: Any, label: str) -> str:
    if res.status != "ok":
        return _run_label(res, label)
    m = res.metrics
    t_half = 0.5 * float(res.config.sim.t_end)
    return (f"{label}: RMS {m['rms_z1']:.3g} rad; max $|z_1|$ {m['max_abs_z1_tail']:.3g} rad "
            f"for t ≥ {t_half:g} s")


def paper_figures(runs: Mapping[str, Any], folder: str | Path, u_max: float,
                  baseline: str | None = None) -> dict[str, Figure]:
    """The paper's Figs. 1-5 (Section IV) for a set of runs, as PNG and SVG.

    ``fig1_tracking`` (q per run and y_d; below it, each run's difference from
    the ``baseline`` run), ``fig2_error`` (z1 per run with its RMS; below it,
    the second half of the run at its own scale), ``fig3_input`` (applied u per
    run, +-u_max marked; below it, a 10% window of the second half where held
    and continuous commands can be told apart), ``fig4_estimates`` (rho1_hat,
    rho2_hat, rho3_hat, one panel each, runs that have them), ``fig5_triggers``
    (update instants and inter-event times of each event-triggered run, by
    cause; every run if none is event-triggered). Legends sit to the right of
    the panels.

    Parameters
    ----------
    runs : dict of str to SimResult
        Runs by legend label, e.g. ``{"ETABTC (54)": r1, "time-triggered": r2}``.
    folder : str or Path
        Folder to write into.
    u_max : float
        Actuator limit drawn in Fig. 3, N m.
    baseline : str, optional
        Label (a key of ``runs``) of the run the difference panel of Fig. 1
        refers to, e.g. the time-triggered run. Without it (or when that run
        did not finish) Fig. 1 has one panel.

    Returns
    -------
    dict of str to Figure
        The figures by file stem.
    """
    if not runs:
        raise ValueError("paper_figures needs at least one run")
    if baseline is not None and baseline not in runs:
        raise ValueError(f"baseline {baseline!r} is not one of the runs ({', '.join(map(str, runs))})")
    folder = Path(folder)
    labels = [str(k) for k in runs]
    rs = list(runs.values())
    horizon = _horizon(rs)
    ok_runs = [r for r in rs if r.status == "ok"]
    ok_pairs = [(r, lab, i) for i, (r, lab) in enumerate(zip(rs, labels, strict=True)) if r.status == "ok"]
    mixed = bool(ok_runs) and len(ok_runs) < len(rs)
    colors = [_RUN_COLORS[i % len(_RUN_COLORS)] for i in range(len(rs))]
    styles = [_RUN_STYLES[i % len(_RUN_STYLES)] for i in range(len(rs))]
    t_ref, yd_ref = _reference_curve(rs[0], horizon)
    figs: dict[str, Figure] = {}

    def overlay(ax, get, label=_run_label):
        slot = 0
        for r, lab, c, ls in zip(rs, labels, colors, styles, strict=True):
            y = get(r)
            _line(ax, r.t, y, color=c, ls=ls, lw=1.2, label=label(r, lab))
            if r.status == "diverged":
                _mark_end(ax, r, r.t, y, c, slot, text=False)
                slot += 1

    with matplotlib.rc_context(_RC):
        # Fig. 1
        base = runs[baseline] if baseline is not None else None
        # the runs of the baseline's own controller (e.g. event- against time-triggered)
        same = getattr(base.config.controller, "NAME", None) if base is not None else None
        others = [(r, lab, i) for r, lab, i in ok_pairs
                  if lab != baseline and getattr(r.config.controller, "NAME", None) == same]
        diff = base is not None and base.status == "ok" and bool(others)
        fig, ax = _new_figure(2 if diff else 1, 1, height=2.6 if diff else 3.2, width=9.0)
        a = ax[0, 0]
        _line(a, t_ref, yd_ref, color="k", ls="--", lw=1.4, label="$y_d$ (reference)")
        overlay(a, lambda r: r.x[:, 0])
        if mixed:
            _keep_ylim(a, [yd_ref] + [r.x[:, 0] for r in ok_runs])
        a.set(ylabel="link angle (rad)", xlim=(0, horizon),
              title="Fig. 1: link position $q$ and reference $y_d$")
        if diff:
            b = ax[1, 0]
            for r, _lab, i in others:
                d = r.x[:, 0] - np.interp(r.t, base.t, base.x[:, 0])
                _line(b, r.t, d, color=colors[i], ls=styles[i], lw=1.0)
            b.axhline(0.0, color=colors[labels.index(baseline)], ls=styles[labels.index(baseline)], lw=1.0)
            b.set(ylabel=f"$q - q$({baseline}) (rad)",
                  title=f"difference from the {baseline} run (same controller; the curves above coincide)")
        _figure_legend(fig, [a])
        ax[-1, 0].set_xlabel("time $t$ (s)")
        figs["fig1_tracking"] = fig

        # Fig. 2
        zoom = bool(ok_pairs)
        fig, ax = _new_figure(2 if zoom else 1, 1, height=2.6 if zoom else 3.2, width=9.0, sharex=False)
        a = ax[0, 0]
        overlay(a, lambda r: r.z1, label=_rms_label)
        if mixed:
            _keep_ylim(a, [r.z1 for r in ok_runs])
        a.set(xlabel="time $t$ (s)", ylabel="tracking error $z_1$ (rad)", xlim=(0, horizon),
              title="Fig. 2: tracking error $z_1 = q - y_d$")
        if zoom:
            b = ax[1, 0]
            t_half = 0.5 * horizon
            for r, _lab, i in ok_pairs:
                m = r.t >= t_half
                _line(b, r.t[m], r.z1[m], color=colors[i], ls=styles[i], lw=1.2)
            b.set(xlabel="time $t$ (s)", ylabel="$z_1$ (rad)", xlim=(t_half, horizon),
                  title=f"second half, t ≥ {t_half:g} s, at its own scale (after the start-up transient)")
        _figure_legend(fig, [a], ncols=1)
        figs["fig2_error"] = fig

        # Fig. 3
        fig, ax = _new_figure(2 if zoom else 1, 1, height=2.6 if zoom else 3.2, width=9.0, sharex=False)
        a = ax[0, 0]
        overlay(a, lambda r: r.u)
        a.axhline(u_max, color="tab:red", ls="--", lw=0.9,
                  label=rf"$\pm u_{{max}}$ = {u_max:g} N m")
        a.axhline(-u_max, color="tab:red", ls="--", lw=0.9)
        if mixed:
            _keep_ylim(a, [r.u for r in ok_runs] + [np.array([u_max, -u_max])])
        a.set(xlabel="time $t$ (s)", ylabel="control input $u$ (N m)", xlim=(0, horizon),
              title="Fig. 3: applied control input $u$")
        if zoom:
            b = ax[1, 0]
            w0, w1 = 0.6 * horizon, 0.7 * horizon
            for r, _lab, i in ok_pairs:
                m = (r.t >= w0) & (r.t <= w1)
                b.plot(r.t[m], r.u[m], color=colors[i], ls=styles[i], lw=1.2, drawstyle="steps-post")
            b.set(xlabel="time $t$ (s)", ylabel="$u$ (N m)", xlim=(w0, w1),
                  title=f"detail, {w0:g} s ≤ t ≤ {w1:g} s: a held command is a staircase")
        _figure_legend(fig, [a])
        figs["fig3_input"] = fig

        # Fig. 4
        names = _estimate_names()
        fig, ax = _new_figure(len(names), 1, height=2.2, width=9.0)
        for j, nm in enumerate(names):
            a = ax[j, 0]
            drawn = []
            slot = 0
            for r, lab, c, ls in zip(rs, labels, colors, styles, strict=True):
                if nm not in r.xc_names:
                    continue
                y = r.xc[:, list(r.xc_names).index(nm)]
                _line(a, r.t, y, color=c, ls=ls, lw=1.2, label=_run_label(r, lab))
                if r.status == "diverged":
                    _mark_end(a, r, r.t, y, c, slot, text=False)
                    slot += 1
                drawn.append(r)
            tex = rf"$\hat\varrho_{j + 1}$"
            a.set(ylabel=f"{tex} (-)", title=f"Fig. 4: estimate {tex}", xlim=(0, horizon))
            if not drawn:
                _empty_note(a, f"no run has {nm}")
            elif all(r.status == "diverged" for r in drawn):
                t_stop = max(float(r.t_end) for r in drawn)
                _empty_note(a, f"diverged by t = {t_stop:.3g} s: nothing to draw after that")
        _figure_legend(fig, list(ax[:, 0]))
        ax[-1, 0].set_xlabel("time $t$ (s)")
        figs["fig4_estimates"] = fig

        # Fig. 5
        et = [(r, lab) for r, lab in zip(rs, labels, strict=True) if _is_event_triggered(r)]
        if not et:
            et = list(zip(rs, labels, strict=True))
        fig, ax = _new_figure(len(et), 1, height=2.4, width=9.0)
        for j, (r, lab) in enumerate(et):
            a = ax[j, 0]
            te, dt, _ = _event_data(r)
            gaps = dt[np.isfinite(dt)]
            mn = f", min inter-event {gaps.min():.3g} s" if gaps.size else ""
            if _event_panel(a, r):
                _legend_outside(a, title="cause (count)")
            else:
                _empty_note(a, f"{_plural(te.size, 'update')}: no inter-event time")
            _mark_end(a, r, np.array([]), np.array([]), "tab:red")
            a.set(ylabel="inter-event time (s)", xlim=(0, horizon),
                  title=f"Fig. 5: {lab} -- {_plural(te.size, 'update')}{mn}")
        ax[-1, 0].set_xlabel("triggering instant $t_j$ (s)")
        figs["fig5_triggers"] = fig

        for stem, f in figs.items():
            save_figure(f, folder, stem)
    return figs
