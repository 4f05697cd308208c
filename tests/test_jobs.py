"""Batch jobs: designs, execution (1 worker, 2 workers, Dask), rows, resume, bad input."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import flexjoint as fj
from flexjoint.cli import main
from flexjoint.config import config_to_dict
from flexjoint.errors import ConfigError
from flexjoint.jobs import (
    LocalExecutor,
    ResultStore,
    design_points,
    execute,
    parse_param,
    run_seed,
    sweep_job,
)
from flexjoint.metrics import METRIC_NAMES

SHORT = ["sim.t_end=0.5", "sim.sample_period=1e-3"]
SRC = {"preset": "pd-v1", "set": SHORT}


def base_cfg():
    return fj.load_preset("pd-v1", SHORT)


def base_dict():
    return config_to_dict(base_cfg())


def frame(out: Path) -> pd.DataFrame:
    """All rows read with pandas (the documented way), sorted, without the wall time."""
    df = pd.read_parquet(Path(out) / "results.parquet")
    return df.sort_values("run_id").drop(columns=["wall_s"]).reset_index(drop=True)


def mixed_job():
    """A sweep with ok rows, error rows (kp < 0) and diverged rows (printed ETABTC)."""
    return sweep_job(
        base_cfg(), SRC,
        ["controller.kind=pd_gravity,etabtc", "plant.K=1.5:2.5:3"],
        "grid",
    )


# ---------------------------------------------------------------------------
# designs and seeds
# ---------------------------------------------------------------------------
def test_grid_is_linspace_product_last_fastest():
    b = base_dict()
    ps = [parse_param("plant.K=1:3:3", b), parse_param("controller.kp=2,7", b)]
    pts = design_points(ps, "grid", None, 0)
    want = [(k, kp) for k in np.linspace(1, 3, 3) for kp in (2.0, 7.0)]
    assert [(p["plant.K"], p["controller.kp"]) for p in pts] == want
    assert all(isinstance(p["controller.kp"], float) for p in pts)  # a float key stays float


def test_grid_with_n_per_open_axis():
    b = base_dict()
    pts = design_points([parse_param("plant.K=1:2", b)], "grid", 5, 0)
    assert [p["plant.K"] for p in pts] == list(np.linspace(1, 2, 5))


def test_integer_key_gets_integers():
    b = config_to_dict(fj.load_preset("pd-v1"))
    ps = [parse_param("trigger.every=1:4:4", b)]
    assert [p["trigger.every"] for p in design_points(ps, "grid", None, 0)] == [1, 2, 3, 4]
    vals = [p["trigger.every"] for p in design_points(
        [parse_param("trigger.every=1:4", b)], "random", 200, 3)]
    assert all(isinstance(v, int) for v in vals) and set(vals) == {1, 2, 3, 4}


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 60), d=st.integers(1, 3), seed=st.integers(0, 2**32))
def test_lhs_has_one_point_per_stratum(n, d, seed):
    b = base_dict()
    keys = ["plant.K", "plant.M", "controller.kp"][:d]
    ps = [parse_param(f"{k}=0:1", b) for k in keys]
    pts = design_points(ps, "lhs", n, seed)
    for k in keys:
        strata = np.floor(np.array([p[k] for p in pts]) * n).astype(int)
        assert sorted(strata) == list(range(n))  # Latin property, per dimension


def test_random_points_do_not_depend_on_n():
    b = base_dict()
    ps = [parse_param("plant.K=1:3", b), parse_param("controller.kd=0:1", b)]
    short = design_points(ps, "random", 5, 11)
    long = design_points(ps, "random", 40, 11)
    assert short == long[:5]
    assert design_points(ps, "random", 5, 12) != short
    ks = np.array([p["plant.K"] for p in long])
    assert ks.min() >= 1 and ks.max() <= 3


def test_run_seed_is_the_spawned_child():
    kids = np.random.SeedSequence(123).spawn(10)
    for i, kid in enumerate(kids):
        assert run_seed(123, i) == int(kid.generate_state(1, np.uint64)[0] >> np.uint64(1))
    assert len({run_seed(5, i) for i in range(1000)}) == 1000


@pytest.mark.parametrize(
    "spec, field",
    [
        ("plant.KK=1:2:3", "--param plant.KK"),     # unknown key
        ("plant.K=2:1:3", "--param plant.K"),       # empty range
        ("plant.K=1:1:3", "--param plant.K"),
        ("plant.K=1:2:0", "--param plant.K"),       # no points
        ("plant.K=1:2:x", "--param plant.K"),
        ("plant.K=", "--param plant.K"),
        ("noequals", "--param"),
        ("saturation.kind=0:1:2", "--param saturation.kind"),  # not numeric
    ],
)
def test_bad_param_specs(spec, field):
    with pytest.raises(ConfigError) as ei:
        parse_param(spec, base_dict())
    assert ei.value.field == field


def test_bad_designs():
    b = base_dict()
    ps = [parse_param("plant.K=1:2", b)]
    for n in (0, -3):
        with pytest.raises(ConfigError, match="--n"):
            design_points(ps, "random", n, 0)
    with pytest.raises(ConfigError, match="--param"):
        design_points(ps, "grid", None, 0)  # lo:hi on a grid needs --n
    with pytest.raises(ConfigError, match="grid"):
        design_points([parse_param("plant.K=1:2:3", b)], "lhs", 4, 0)


# ---------------------------------------------------------------------------
# rows
# ---------------------------------------------------------------------------
def test_rows_have_status_metrics_and_params(tmp_path):
    job = sweep_job(base_cfg(), SRC, ["controller.kp=-1,5", "controller.kind=pd_gravity,etabtc"])
    rep = execute(job, tmp_path / "o", LocalExecutor(1), progress=False)
    assert rep.complete and (rep.ok, rep.diverged, rep.error) == (1, 2, 1)
    df = ResultStore(tmp_path / "o").load()
    assert list(df.columns[:4]) == ["run_id", "seed", "status", "t_end"]
    assert set(METRIC_NAMES) <= set(df.columns)
    assert {"controller.kp", "controller.kind", "diverged_signal", "error", "wall_s",
            "replay", "overrides"} <= set(df.columns)
    by = {(r["controller.kp"], r["controller.kind"]): r for _, r in df.iterrows()}
    err = by[(-1.0, "pd_gravity")]
    assert err["status"] == "error" and "controller.kp" in err["error"]
    assert math.isnan(err["rms_z1"])
    for kp in (-1.0, 5.0):  # switching the kind drops the old kind's keys: etabtc diverges
        div = by[(kp, "etabtc")]
        assert div["status"] == "diverged" and div["diverged_signal"]
        assert div["t_end"] < 0.5
    ok = by[(5.0, "pd_gravity")]
    ref = fj.simulate(base_cfg().with_overrides({"controller.kp": 5.0}))
    assert ok["status"] == "ok" and ok["t_end"] == 0.5
    for m in METRIC_NAMES:
        assert ok[m] == ref.metrics[m] or (math.isnan(ok[m]) and math.isnan(ref.metrics[m]))
    assert (tmp_path / "o" / "results.csv").is_file()
    assert (tmp_path / "o" / "base.toml").is_file()


# ---------------------------------------------------------------------------
# same rows whatever executes them
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dask_cluster():
    import distributed  # a test dependency (make test installs it): no skip

    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, host="127.0.0.1", protocol="tcp",
        dashboard_address=":0",
    )
    yield cluster
    cluster.close()


def test_same_rows_with_1_and_2_workers_threads_and_dask(tmp_path, dask_cluster):
    from flexjoint.jobs import DaskExecutor

    job = mixed_job()
    ref = None
    runs = [("w1", LocalExecutor(1), 4), ("w2", LocalExecutor(2), 1),
            ("t2", LocalExecutor(2, threads=True), 1),
            ("dask", DaskExecutor(dask_cluster.scheduler_address, timeout=5), 2)]
    for name, ex, bs in runs:
        with ex:
            rep = execute(job, tmp_path / name, ex, batch_size=bs, progress=False)
        assert rep.complete and rep.n_runs == 6
        df = frame(tmp_path / name)
        assert set(df["status"]) == {"ok", "diverged"}
        if ref is None:
            ref = df
        else:  # bit for bit, NaN in the same places
            pd.testing.assert_frame_equal(df, ref, check_exact=True)


def test_mujoco_runs_on_threads_give_the_rows_of_one_process(tmp_path):
    """MuJoCo's passive-force callback is process-wide and no model compiles while it is
    installed, so MuJoCo runs on threads take turns (plants.mujoco_state.MUJOCO_LOCK); without
    that, about half of these runs were stored as error rows, at random."""
    sets = [*SHORT, "plant.backend=mujoco"]
    job = sweep_job(fj.load_preset("pd-v1", sets), {"preset": "pd-v1", "set": sets},
                    ["controller.kp=1:30:8"])
    rows = {}
    for name, ex in (("w1", LocalExecutor(1)), ("t2", LocalExecutor(2, threads=True))):
        with ex:
            rep = execute(job, tmp_path / name, ex, batch_size=1, progress=False)
        assert rep.complete and rep.n_runs == 8
        rows[name] = frame(tmp_path / name)
    assert set(rows["t2"]["status"]) == {"ok"}, rows["t2"][["status", "error"]]
    pd.testing.assert_frame_equal(rows["t2"], rows["w1"], check_exact=True)


def test_the_engine_lets_other_threads_run_while_it_runs():
    """run_kernel releases the GIL: this thread keeps running Python while a run goes on in another.

    With the GIL held for the whole compiled call (the engine before ``nogil``) the loop below
    stops for the length of the run; here its longest pause stays a small part of it.
    """
    import threading

    cfg = fj.load_preset("paper-tuned-v1", {"sim.t_end": 60.0})
    fj.simulate(fj.load_preset("paper-tuned-v1", {"sim.t_end": 0.01}))  # compiled (or loaded) first
    span = {}

    def run() -> None:
        t0 = time.perf_counter()
        fj.simulate(cfg)
        span["run"] = (t0, time.perf_counter())

    th = threading.Thread(target=run)
    stamps = []
    th.start()
    while th.is_alive():
        stamps.append(time.perf_counter())
    th.join()
    t0, t1 = span["run"]
    inside = np.array([t for t in stamps if t0 <= t <= t1])
    assert t1 - t0 > 0.05 and inside.size > 10
    gaps = np.diff(np.concatenate([[t0], inside, [t1]]))
    assert gaps.max() < 0.25 * (t1 - t0), (gaps.max(), t1 - t0)


def test_cli_runs_on_a_dask_scheduler(tmp_path, dask_cluster, capsys):
    rc = main(["sweep", "--preset", "pd-v1", *sum((["--set", s] for s in SHORT), []),
               "--param", "controller.kp=3,6", "--seed", "0", "--out", str(tmp_path / "d"),
               "--scheduler", dask_cluster.scheduler_address, "--no-progress", "--no-figures"])
    assert rc == 0
    assert "dask scheduler" in capsys.readouterr().out
    assert frame(tmp_path / "d")["status"].tolist() == ["ok", "ok"]


# ---------------------------------------------------------------------------
# resume
# ---------------------------------------------------------------------------
def test_interrupted_job_resumes_every_run_exactly_once(tmp_path):
    job = sweep_job(base_cfg(), SRC, ["controller.kp=1:20:9"])
    with LocalExecutor(1) as ex:
        execute(job, tmp_path / "ref", ex, progress=False)
        rep = execute(job, tmp_path / "o", ex, max_runs=4, batch_size=3, progress=False)
        assert (rep.ran, rep.complete) == (4, False)
        assert not (tmp_path / "o" / "results.csv").exists()
        # a half-written part of the interruption is ignored and cleaned up
        junk = tmp_path / "o" / "results.parquet" / ".part-dead.tmp"
        junk.write_bytes(b"PAR1 half")
        assert len(pd.read_parquet(tmp_path / "o" / "results.parquet")) == 4
        with pytest.raises(ConfigError, match="--resume"):
            execute(job, tmp_path / "o", ex, progress=False)  # without --resume: refused
        rep = execute(job, tmp_path / "o", ex, resume=True, progress=False)
        assert (rep.done_before, rep.ran, rep.complete) == (4, 5, True)
        assert not junk.exists()
        rep = execute(job, tmp_path / "o", ex, resume=True, progress=False)
        assert rep.ran == 0  # nothing redone
    df = frame(tmp_path / "o")
    assert df["run_id"].tolist() == list(range(9))
    pd.testing.assert_frame_equal(df, frame(tmp_path / "ref"), check_exact=True)


def test_resume_refuses_a_different_job(tmp_path):
    out = tmp_path / "o"
    with LocalExecutor(1) as ex:
        execute(sweep_job(base_cfg(), SRC, ["controller.kp=1,2"]), out, ex, progress=False)
        with pytest.raises(ConfigError, match="different job"):
            execute(sweep_job(base_cfg(), SRC, ["controller.kp=1,3"]), out, ex, resume=True,
                    progress=False)


def _parts(out: Path) -> list[Path]:
    d = out / "results.parquet"
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def test_killed_cli_job_resumes(tmp_path):
    out = tmp_path / "k"
    args = ["sweep", "--preset", "pd-v1", "--set", "sim.t_end=2.0", "--param",
            "controller.kp=1:30:60", "--seed", "0", "--out", str(out), "--workers", "1",
            "--batch-size", "2", "--no-progress", "--no-figures"]
    proc = subprocess.Popen([sys.executable, "-m", "flexjoint", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not _parts(out) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    before = len(pd.read_parquet(out / "results.parquet"))
    assert 2 <= before < 60, before  # killed part way, with whole batches written
    assert main([*args, "--resume"]) == 0
    df = frame(out)
    assert df["run_id"].tolist() == list(range(60))  # every run exactly once
    again = sweep_job(fj.load_preset("pd-v1", ["sim.t_end=2.0"]), {"preset": "pd-v1"},
                      ["controller.kp=1:30:60"])
    row = json.loads(df.loc[37, "overrides"])
    assert row == again.specs[37].overrides


def test_interrupted_threads_end_the_command_at_once_and_the_job_resumes(tmp_path):
    """Ctrl-C with the default executor (threads): the command ends at once, not after the runs
    in progress (compiled, so a thread cannot leave one; the command ends the process once it
    has unwound); whole batches are kept and --resume runs the rest once. Run 0 is 100 times
    longer than the others and is still going when the first part (a short run) appears:
    waiting for it would take most of its time."""
    out = tmp_path / "t"
    args = ["sweep", "--preset", "pd-v1", "--param", "sim.t_end=2000,20,20,20", "--seed", "0",
            "--set", "sim.record_every=100", "--out", str(out), "--threads", "2",
            "--batch-size", "1", "--no-progress", "--no-figures"]
    proc = subprocess.Popen([sys.executable, "-m", "flexjoint", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not _parts(out) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read()
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=60)
        took = time.monotonic() - t0
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    # one line (after the compile notice of an empty cache), no traceback
    assert rc == 130 and err.strip().splitlines()[-1] == "flexjoint: interrupted", err
    assert "Traceback" not in err, err
    kept = pd.read_parquet(out / "results.parquet")
    assert 1 <= len(kept) < 4 and 0 not in set(kept["run_id"]), kept  # the long run was going
    assert main([*args, "--resume"]) == 0
    df = pd.read_parquet(out / "results.parquet").sort_values("run_id")
    assert df["run_id"].tolist() == list(range(4))
    long_run = float(df["wall_s"].iloc[0])
    assert took < 0.3 * long_run + 0.3 < long_run, (took, long_run)  # not after the long run


def test_run_batch_on_a_stopped_thread_runs_nothing():
    import threading

    from flexjoint.compare import build_specs, run_compare_batch
    from flexjoint.jobs.executor import _THREAD_STATE, BatchStopped, run_batch

    job = mixed_job()
    specs = build_specs(base_cfg(), [("pd_gravity", "fixed")], sweep_points=5, frontier=False)[:1]
    stop = threading.Event()
    stop.set()
    _THREAD_STATE.stop = stop
    try:
        with pytest.raises(BatchStopped):
            run_batch(job.base, job.specs, job.columns, job.source)
        with pytest.raises(BatchStopped):  # compare's batches too
            run_compare_batch(specs)
    finally:
        del _THREAD_STATE.stop
    assert len(run_batch(job.base, job.specs[:1], job.columns, job.source)) == 1
    assert len(run_compare_batch(specs)) == 1


# ---------------------------------------------------------------------------
# bad input on the command line
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "extra, needle",
    [
        (["sweep", "--param", "plant.nope=1:2:3"], "plant.nope"),
        (["sweep", "--param", "plant.K=3:1:4"], "empty range"),
        (["sweep", "--param", "plant.K=1:3", "--design", "random", "--n", "0"], "--n"),
        (["montecarlo", "--n", "0"], "--n"),
        (["montecarlo", "--n", "-4"], "--n"),
        (["montecarlo", "--n", "3", "--dist", "plant.K=uniform:3:1"], "empty range"),
        (["montecarlo", "--n", "3", "--workers", "0"], "--workers"),
        (["montecarlo", "--n", "3", "--threads", "0"], "--threads"),
        (["montecarlo", "--n", "3", "--threads", "2", "--workers", "2"], "--threads"),
        (["sweep", "--param", "plant.K=1,2", "--threads", "2", "--scheduler", "tcp://127.0.0.1:1"],
         "--threads"),
        (["sweep", "--param", "plant.K=1,2", "--scheduler", "tcp://127.0.0.1:1",
          "--connect-timeout", "0.5"], "cannot reach a dask scheduler"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, needle):
    out = tmp_path / "o"
    argv = [extra[0], "--preset", "pd-v1", "--seed", "0", "--out", str(out), *extra[1:]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("flexjoint: error:")
    assert needle in err
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("extra", [["--threads", "0"], ["--threads", "2", "--workers", "2"]])
def test_suite_takes_the_jobs_executor_flags(tmp_path, capsys, extra):
    out = tmp_path / "o"
    assert main(["suite", "--design", "paper-tuned-v1", "--n-random", "1", "--out", str(out),
                 *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("flexjoint: error: --threads")
    assert not out.exists()


def test_unreachable_scheduler_exit_code_from_a_process(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "flexjoint", "montecarlo", "--preset", "pd-v1", "--n", "2",
         "--seed", "0", "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1",
         "--connect-timeout", "1"],
        capture_output=True, text=True, timeout=60,
    )
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "--scheduler" in p.stderr


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------
def test_sweep_figures_for_grid_string_and_list_parameters(tmp_path):
    from flexjoint.jobs.figures import sweep_figures

    jobs = {
        "grid2": sweep_job(base_cfg(), SRC, ["controller.kp=2:8:3", "controller.kd=0.2,0.6"]),
        "kind": sweep_job(base_cfg(), SRC, ["controller.kind=pd_gravity,etabtc", "plant.K=1,2"]),
        "x0": sweep_job(base_cfg(), SRC, ["sim.x0=[0, 0, 0, 0],[0.1, 0, 0.1, 0]"]),
    }
    assert [s.overrides["sim.x0"] for s in jobs["x0"].specs] == [[0, 0, 0, 0], [0.1, 0, 0.1, 0]]
    with LocalExecutor(1) as ex:
        for name, job in jobs.items():
            execute(job, tmp_path / name, ex, progress=False)
            df = ResultStore(tmp_path / name).load()
            paths = sweep_figures(df, [c.key for c in job.columns], tmp_path / name / "fig")
            assert [p.name for p in paths] == ["sweep_rms_z1.png", "sweep_updates.png"]
            assert all(p.stat().st_size > 1000 for p in paths)
    assert ResultStore(tmp_path / "x0").load()["sim.x0"].tolist() == [
        "[0, 0, 0, 0]", "[0.1, 0, 0.1, 0]"]
