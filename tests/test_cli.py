"""The command-line interface, end to end: ``main([...])`` and a real subprocess."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flexjoint import cli
from flexjoint.cli import main
from flexjoint.config import config_from_dict
from flexjoint.plant import inverse_dynamics
from flexjoint.presets import list_presets, load_preset

REQUIRED_COLUMNS = ("t", "q", "q_dot", "q_m", "q_m_dot", "y_d", "z1", "u_hat", "u_c", "u")


def _yd_paper(t: np.ndarray) -> np.ndarray:
    """Paper's reference y_d = 0.5 (sin t + sin 0.5 t) and its 4 derivatives (closed form)."""
    return np.stack([
        0.5 * (np.sin(t) + np.sin(0.5 * t)),
        0.5 * (np.cos(t) + 0.5 * np.cos(0.5 * t)),
        0.5 * (-np.sin(t) - 0.25 * np.sin(0.5 * t)),
        0.5 * (-np.cos(t) - 0.125 * np.cos(0.5 * t)),
        0.5 * (np.sin(t) + 0.0625 * np.sin(0.5 * t)),
    ], axis=-1)


def _one_error_line(err: str) -> str:
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1, f"expected exactly one stderr line, got {lines!r}"
    assert lines[0].startswith("flexjoint: error: ")
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------------------
# presets / show-config
# ---------------------------------------------------------------------------
def test_presets_lists_ids_with_descriptions(capsys):
    assert main(["presets"]) == 0
    out = capsys.readouterr().out.splitlines()
    listed = {line.split()[0]: line.split(None, 1)[1] for line in out}
    for name in ("paper-v1", "feedforward-v1", "pd-v1"):
        assert name in listed
    assert listed == {k: v for k, v in list_presets().items()}


@pytest.mark.parametrize("name", sorted(list_presets()))
def test_show_config_round_trips(name, capsys):
    assert main(["show-config", name]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    sections = {"plant", "saturation", "reference", "controller", "trigger", "sim", "noise"}
    assert sections <= set(data)
    assert config_from_dict(data) == load_preset(name)


def test_show_config_with_overrides_and_kind_switch(capsys):
    args = ["show-config", "paper-v1", "--set", "plant.K=2.5",
            "--set", "controller.kind=pd_gravity", "--set", "controller.kp=7",
            "--set", "name=custom-x"]
    assert main(args) == 0
    data = tomllib.loads(capsys.readouterr().out)
    cfg = config_from_dict(data)
    assert cfg == load_preset("paper-v1", ["plant.K=2.5", "controller.kind=pd_gravity",
                                           "controller.kp=7", "name=custom-x"])
    assert cfg.plant.K == 2.5 and cfg.controller.kp == 7.0 and cfg.name == "custom-x"
    assert "k1" not in data["controller"]  # the old kind's keys were dropped


def test_show_config_of_a_toml_file(tmp_path, capsys):
    f = tmp_path / "scenario.toml"
    f.write_text('[plant]\nK = 3.0\n[controller]\nkind = "pd_gravity"\nkp = 4.0\n')
    assert main(["show-config", str(f)]) == 0
    cfg = config_from_dict(tomllib.loads(capsys.readouterr().out))
    assert cfg.name == "scenario"  # file stem when the file names none
    assert cfg.plant.K == 3.0 and cfg.controller.kp == 4.0
    assert cfg.plant.J == load_preset("paper-v1").plant.J  # untouched default


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------
def test_simulate_feedforward_writes_folder(tmp_path, capsys):
    out = tmp_path / "ff"
    rc = main(["simulate", "--preset", "feedforward-v1", "--set", "sim.t_end=0.5",
               "--out", str(out)])
    stdout = capsys.readouterr().out
    assert rc == 0
    runs = json.loads((out / "metrics.json").read_text())["runs"]
    assert len(runs) == 1
    run = runs[0]
    assert {"name", "status", "t_end", "rms_z1", "max_abs_z1", "updates"} <= set(run)
    assert run["name"] == "feedforward-v1" and run["status"] == "ok" and run["t_end"] == 0.5
    assert run["max_abs_z1"] <= 1e-4

    df = pd.read_parquet(out / "trajectory.parquet")  # the default format
    assert set(REQUIRED_COLUMNS) <= set(df.columns)
    assert len(df) == 5001  # 0.5 s / 1e-4 s samples, both ends
    t = df["t"].to_numpy()
    np.testing.assert_allclose(t, np.arange(5001) * 1e-4, atol=1e-12)
    # the recorded reference is the paper's y_d, evaluated independently here
    np.testing.assert_allclose(df["y_d"], _yd_paper(t)[:, 0], atol=1e-9)
    np.testing.assert_allclose(df["z1"], df["q"] - df["y_d"], atol=1e-9)
    # metrics.json agrees with the trajectory it was written with
    assert run["max_abs_z1"] == pytest.approx(np.abs(df["z1"]).max(), rel=1e-6)
    assert run["rms_z1"] == pytest.approx(np.sqrt(np.mean(df["z1"] ** 2)), rel=1e-6)
    # one update per sample interval; the final row (t = t_end) records, it does not update
    assert run["updates"] == int(df["update"].sum()) == 5000

    saved = config_from_dict(tomllib.loads((out / "config.toml").read_text()))
    assert saved == load_preset("feedforward-v1", ["sim.t_end=0.5"])
    for stem in ("tracking", "error", "input", "updates"):
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob("*.svg"))  # PNG only by default
    assert "status" in stdout and " ok" in stdout and str(out) in stdout
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp leftovers


@pytest.mark.parametrize(("choice", "types"), [("both", {"png", "svg"}), ("svg", {"svg"}), ("png", {"png"})])
def test_simulate_figure_format(tmp_path, capsys, choice, types):
    out = tmp_path / "run"
    rc = main(["simulate", "--preset", "pd-v1", "--set", "sim.t_end=0.1", "--out", str(out),
               "--figure-format", choice])
    err = capsys.readouterr().err
    assert rc == 0
    stems = ("tracking", "error", "input", "updates")
    figs = {p.name for p in out.iterdir() if p.suffix in (".png", ".svg")}
    assert figs == {f"{s}.{t}" for s in stems for t in types}
    for stem in stems:
        if "svg" in types:
            assert ET.parse(out / f"{stem}.svg").getroot().tag.endswith("svg")
        if "png" in types:
            assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {len(figs)} figure files" in err


def test_no_figures_does_not_import_matplotlib(tmp_path):
    out = tmp_path / "run"
    code = ("import sys; from flexjoint.cli import main; "
            f"rc = main(['simulate', '--preset', 'pd-v1', '--set', 'sim.t_end=0.05', '--out', {str(out)!r}, "
            "'--no-figures']); print(rc, 'matplotlib' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.stdout.split()[-2:] == ["0", "False"], proc.stderr
    assert (out / "metrics.json").exists() and not list(out.glob("*.png"))


def test_simulate_parquet_no_figures_and_replace(tmp_path, capsys):
    out = tmp_path / "pd"
    assert main(["simulate", "--preset", "pd-v1", "--set", "sim.t_end=0.3", "--out", str(out)]) == 0
    assert (out / "tracking.png").exists()
    # a second run replaces the earlier output folder as a whole
    rc = main(["simulate", "--preset", "pd-v1", "--set", "sim.t_end=0.2", "--out", str(out),
               "--no-figures", "--format", "both"])
    assert rc == 0
    assert not list(out.glob("*.png")) and not list(out.glob("*.svg"))
    csv = pd.read_csv(out / "trajectory.csv")
    pq = pd.read_parquet(out / "trajectory.parquet")
    assert list(pq.columns) == list(csv.columns)
    assert len(pq) == 201  # 0.2 s at 1 ms
    np.testing.assert_allclose(pq["q"], csv["q"], rtol=1e-9, atol=1e-12)
    assert json.loads((out / "metrics.json").read_text())["runs"][0]["t_end"] == 0.2
    capsys.readouterr()


def test_simulate_diverged_writes_partial_results_exit_3(tmp_path, capsys):
    # the exact feedforward torque peaks above 2 N m before t = 1 s: a bound of 2
    # stops the run at the first sample where it does
    out = tmp_path / "div"
    rc = main(["simulate", "--preset", "feedforward-v1", "--set", "sim.t_end=1.0",
               "--set", "sim.divergence_bound=2.0", "--out", str(out), "--no-figures"])
    stdout = capsys.readouterr().out
    assert rc == cli.EXIT_DIVERGED == 3
    run = json.loads((out / "metrics.json").read_text())["runs"][0]
    assert run["status"] == "diverged" and run["diverged_signal"] == "u_hat"
    df = pd.read_parquet(out / "trajectory.parquet")
    assert 0 < len(df) < 10001
    assert np.abs(df["u_hat"]).max() <= 2.0
    # independent check of where it stopped: first grid time with |u_ff(t)| > 2
    p = load_preset("feedforward-v1").plant.record()
    tg = np.arange(10001) * 1e-4
    yd = _yd_paper(tg)
    u_ff = np.array([inverse_dynamics(p, yd[i])[0] for i in range(len(tg))])
    first = int(np.flatnonzero(np.abs(u_ff) > 2.0)[0])
    assert run["t_end"] == pytest.approx(tg[first], abs=1e-9)
    assert len(df) == first
    assert f"diverged at t={run['t_end']:.6g} s (signal u_hat)" in stdout


# ---------------------------------------------------------------------------
# bad input: one stderr line, exit 2, nothing written
# ---------------------------------------------------------------------------
BAD_SETS = [
    ("plant.foo=1", "plant.foo"),
    ("plant.K=\"abc\"", "plant.K"),
    ("plant.K=abc", "plant.K"),
    ("plant.M=0", "plant.M"),
    ("plant.J=-1", "plant.J"),
    ("saturation.u_max=0", "saturation.u_max"),
    ("sim.h=0", "sim.h"),
    ("sim.sample_period=1.5e-4", "sim.sample_period"),
    ("sim.t_end=0.55555", "sim.t_end"),
    ("plant.K=nan", "plant.K"),
    ("plant.K=inf", "plant.K"),
    ("sim.x0=[0,0,0]", "sim.x0"),
    ("sim.seed=1.5", "sim.seed"),
    ("controller.kind=nope", "controller.kind"),
    ("trigger.every=0", "trigger.every"),
    ("plant.J", "--set"),
    ("=3", "--set"),
    ("plant..K=1", "--set"),
]


@pytest.mark.parametrize(("setting", "field"), BAD_SETS)
def test_simulate_bad_set_is_one_line_exit_2(tmp_path, capsys, setting, field):
    out = tmp_path / "o"
    rc = main(["simulate", "--preset", "feedforward-v1", "--set", setting, "--out", str(out)])
    assert rc == 2
    line = _one_error_line(capsys.readouterr().err)
    assert f"error: {field}:" in line
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_error_messages_name_the_allowed_range(capsys):
    assert main(["show-config", "feedforward-v1", "--set", "plant.J=-1"]) == 2
    assert "must be > 0" in _one_error_line(capsys.readouterr().err)
    assert main(["show-config", "feedforward-v1", "--set", "plant.foo=1"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "allowed:" in line and "J" in line


def _bad_cases(tmp_path: Path) -> list[tuple[list[str], str]]:
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[plant\nK = 1\n")
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("mine")
    o = str(tmp_path / "o")
    return [
        (["simulate", str(tmp_path / "missing.toml"), "--out", o], "missing.toml"),
        (["simulate", str(bad_toml), "--out", o], "bad.toml"),
        (["simulate", "--preset", "no-such-preset", "--out", o], "preset"),
        (["simulate", "--preset", "pd-v1", str(bad_toml), "--out", o], "--preset"),
        (["simulate", "--out", o], "--preset"),
        (["simulate", "--preset", "pd-v1", "--out", str(a_file)], "out"),
        (["simulate", "--preset", "pd-v1", "--out", str(a_file / "sub")], "out"),
        (["simulate", "--preset", "pd-v1", "--out", str(foreign)], "out"),
        (["simulate", "--preset", "pd-v1"], "simulate"),  # argparse: --out required
        (["simulate", "--preset", "pd-v1", "--out", o, "--frobnicate"], "usage"),
        (["simulate", "--preset", "pd-v1", "--out", o, "--figure-format", "pdf"], "--figure-format"),
        (["frobnicate"], "usage"),
        ([], "usage"),
        (["show-config", "no-such-preset"], "preset"),
        (["show-config", str(bad_toml)], "bad.toml"),
        (["reproduce", "--out", str(a_file)], "out"),
    ]


def test_bad_inputs_one_line_exit_2_nothing_written(tmp_path, capsys):
    cases = _bad_cases(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv, field in cases:
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2, (argv, err)
        line = _one_error_line(err)
        assert field in line, (argv, line)
        assert sorted(p.name for p in tmp_path.iterdir()) == before, argv
    assert (tmp_path / "foreign" / "keep.txt").read_text() == "mine"
    assert (tmp_path / "a_file.txt").read_text() == "x"


def test_subprocess_bad_input(tmp_path):
    out = tmp_path / "DIR"
    proc = subprocess.run(
        [sys.executable, "-m", "flexjoint", "simulate", "--preset", "feedforward-v1",
         "--set", "plant.J=-1", "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    line = _one_error_line(proc.stderr)
    assert "plant.J" in line
    assert proc.stdout == ""
    assert not out.exists()


def test_subprocess_console_script_presets():
    exe = Path(sys.executable).with_name("flexjoint")
    if not exe.exists():
        pytest.skip("console script not installed next to this interpreter")
    proc = subprocess.run([str(exe), "presets"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "paper-v1" in proc.stdout and proc.stderr == ""


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for cmd in ("presets", "show-config", "simulate", "reproduce"):
        assert cmd in text
    assert main(["--version"]) == 0
    from flexjoint import __version__

    assert __version__ in capsys.readouterr().out


def test_only_the_command_itself_freezes_the_collector(capsys, monkeypatch):
    """``main()`` as the process's command freezes the GC's objects (fast exit); ``main([...])`` does not."""
    import gc

    gc.unfreeze()
    try:
        assert main(["--version"]) == 0
        assert gc.get_freeze_count() == 0  # a call from Python: the caller's process goes on
        monkeypatch.setattr(sys, "argv", ["flexjoint", "--version"])
        assert main() == 0
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()


def test_the_command_still_finalises_its_recent_garbage(tmp_path):
    """Cyclic garbage left by the command's last steps runs its finaliser before the freeze."""
    flag = tmp_path / "finalised"
    code = (
        "import sys\n"
        "from flexjoint.cli import main\n"
        "class Cycle:\n"
        "    def __del__(self):\n"
        f"        open({str(flag)!r}, 'w').close()\n"
        "c = Cycle(); c.me = c; del c\n"
        "sys.argv = ['flexjoint', '--version']\n"
        "sys.exit(main())\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert flag.exists()


def test_keyboard_interrupt_exit_130(tmp_path, capsys, monkeypatch):
    import flexjoint.sim

    def interrupted(cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr(flexjoint.sim, "simulate", interrupted)
    out = tmp_path / "o"
    assert main(["simulate", "--preset", "pd-v1", "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["flexjoint: interrupted"]
    assert not out.exists()


# ---------------------------------------------------------------------------
# reproduce (contract with flexjoint.reproduce) and extension mechanism
# ---------------------------------------------------------------------------
def test_reproduce_calls_run_reproduce(tmp_path, monkeypatch, capsys):
    calls = []
    fake = types.ModuleType("flexjoint.reproduce")
    fake.run_reproduce = lambda **kw: calls.append(kw) or {}
    monkeypatch.setitem(sys.modules, "flexjoint.reproduce", fake)
    monkeypatch.setattr(cli.importlib.util, "find_spec", lambda name: object())
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--quick"]) == 0
    assert calls == [{"out": (tmp_path / "r").resolve(), "quick": True, "progress": True}]


def test_reproduce_unavailable_is_one_line(tmp_path, monkeypatch, capsys):
    real = cli.importlib.util.find_spec
    monkeypatch.setattr(cli.importlib.util, "find_spec",
                        lambda name: None if name == "flexjoint.reproduce" else real(name))
    assert main(["reproduce", "--out", str(tmp_path / "r")]) == 1
    assert "reproduce" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "r").exists()


def test_subcommand_registry_is_extensible(monkeypatch, capsys):
    seen = {}

    def _add_echo(subparsers):
        p = subparsers.add_parser("echo-test", help="test only")
        p.add_argument("--n", type=int, required=True)
        p.set_defaults(handler=lambda args: seen.setdefault("n", args.n) and 0)

    monkeypatch.setattr(cli, "SUBCOMMANDS", [*cli.SUBCOMMANDS, _add_echo])
    assert main(["echo-test", "--n", "5"]) == 0 and seen == {"n": 5}
    assert main(["echo-test", "--n", "x"]) == 2
    assert "echo-test" in _one_error_line(capsys.readouterr().err)


def test_summary_formats_nan_and_units():
    res = types.SimpleNamespace(
        info={"run_name": "r", "wall_time_s": 0.5},
        config=load_preset("pd-v1"),
        status="ok", t_end=1.0, diverged_signal=None,
        metrics={"rms_z1": 0.25, "min_inter_event_s": math.nan, "updates": 3},
        cause_counts=lambda: {"initial": 1, "periodic": 2},
    )
    text = cli.format_summary(res)
    assert "rms_z1" in text and "0.25 rad" in text
    assert "min_inter_event_s" in text and "nan" in text
    assert "3 (initial 1, periodic 2)" in text


def test_output_files_follow_the_umask(tmp_path):
    import os
    import stat

    from flexjoint.io import atomic_dir, write_text_atomic

    old = os.umask(0o022)
    try:
        with atomic_dir(tmp_path / "out") as d:
            write_text_atomic(d / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755
    assert stat.S_IMODE((tmp_path / "out" / "a.txt").stat().st_mode) == 0o644
