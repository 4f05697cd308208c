"""The Pareto figure of ``flexjoint compare``, drawn from made-up summaries (no simulation)."""

from __future__ import annotations

import matplotlib.pyplot as plt

import flexjoint as fj
from flexjoint.compare import CompareResult, pareto_figure


def _summary(name: str, controller: str, trigger: str, rms_tail: float, updates_tail: int,
             **extra) -> dict:
    return {"name": name, "controller": controller, "trigger": trigger, "status": "ok",
            "rms_z1": 2.0 * rms_tail, "updates": 2 * updates_tail, "rms_z1_tail": rms_tail,
            "updates_tail": updates_tail, **extra}


def test_zoom_panel_shows_the_sweeps_when_the_reference_is_far_below():
    # the two-link case of commit e694723: the exact-model law updated every sample tracks to
    # ~7e-6 rad, every threshold rule's sweep point lies orders of magnitude above it
    base = fj.load_preset("two-link-model")
    ref = _summary("model+vector", base.controller.NAME, base.trigger.NAME, 7e-6, 10_000)
    runs = [ref,
            _summary("etabtc+relative", "etabtc", "relative", 2.0e-3, 900),
            _summary("etabtc+send_on_delta", "etabtc", "send_on_delta", 3.0e-3, 600)]
    sweeps = [_summary(f"{g}@{p}={v:g}", "etabtc", trig, rms, upd, group=g, param=p, value=v)
              for g, trig, p, pts in (
                  ("etabtc+relative", "relative", "m1", ((0.5, 1.5e-3, 1500), (2.0, 4.0e-3, 400))),
                  ("etabtc+send_on_delta", "send_on_delta", "delta",
                   ((0.5, 2.0e-3, 1100), (2.0, 6.0e-3, 300))))
              for v, rms, upd in pts]
    frontier = [_summary(f"frontier@delta={d:g}", "feedforward", "send_on_delta", r, u,
                         param="delta", value=d)
                for d, r, u in ((1e-3, 1e-4, 3000), (1e-2, 1e-3, 800), (1e-1, 1e-2, 100))]
    res = CompareResult(base, runs=runs, sweeps=sweeps, frontier=frontier)
    fig = pareto_figure(res)
    zoom = fig.axes[2]
    lo, hi = zoom.get_ylim()
    mrad = [1e3 * s["rms_z1_tail"] for s in [*runs[1:], *sweeps]]
    assert lo < min(mrad) and max(mrad) < hi, (lo, hi, mrad)
    assert hi <= 1.2 * max(mrad)  # the panel zooms on the sweeps, not on a wider range
    assert lo <= 1e3 * ref["rms_z1_tail"]  # the reference's level stays in view below them
    assert "reference far below" in zoom.get_title()
    assert "higher points cut" not in zoom.get_title()
    plt.close(fig)
    # a point near the reference takes the other branch: the zoom stays at the reference and
    # the points above it are cut, so the note is not written
    near = _summary("etabtc+relative@m1=0.1", "etabtc", "relative", 7.02e-6, 20_000,
                    group="etabtc+relative", param="m1", value=0.1)
    fig = pareto_figure(CompareResult(base, runs=runs, sweeps=[*sweeps, near], frontier=frontier))
    zoom = fig.axes[2]
    assert "reference far below" not in zoom.get_title()
    assert "higher points cut" in zoom.get_title()
    assert zoom.get_ylim()[1] < min(mrad)
    plt.close(fig)
