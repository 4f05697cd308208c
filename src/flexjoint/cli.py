"""Command-line interface: ``flexjoint <command> ...`` (also ``python -m flexjoint``).

The CLI is thin: it parses arguments, validates every input before it writes
anything, calls the library and prints a short summary. Commands::

    flexjoint presets
    flexjoint show-config PRESET_OR_TOML [--set KEY=VALUE ...]
    flexjoint simulate (--preset NAME | CONFIG.toml) [--set KEY=VALUE ...] --out DIR
                       [--no-figures] [--figure-format png|svg|both] [--format parquet|csv|both] [--every N]
    flexjoint reproduce [--out DIR] [--quick]

Exit codes (:data:`EXIT_OK` ...):

====  =====================================================================
0     success (``simulate``: the run reached its horizon)
1     failure that is not bad input (I/O error, a command not available)
2     bad input: one line ``flexjoint: error: <field>: <message>`` on stderr,
      nothing written; argparse usage errors too
3     ``simulate``: the run diverged (its folder is written, partial results)
130   interrupted (Ctrl-C); nothing half-written
143   terminated (SIGTERM), handled like Ctrl-C
====  =====================================================================

See ``docs/cli.md`` for examples.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from . import __version__, sim
from .cliargs import (
    EXIT_DIVERGED,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    EXIT_USAGE,
    PROG,
    CLIError,
    Parser,
    add_out_arg,
    add_scenario_args,
    add_set_arg,
    check_out_dir,
    scenario_from_args,
    writing_out,
)
from .config import Config, dumps_config
from .errors import ConfigError
from .jobs import cli as jobs_cli
from .jobs.executor import RUN_THREAD_PREFIX
from .presets import list_presets
from .scenario import load_scenario

__all__ = [
    "main",
    "build_parser",
    "CLIError",
    "EXIT_OK",
    "EXIT_FAILURE",
    "EXIT_USAGE",
    "EXIT_DIVERGED",
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "SUBCOMMANDS",
    "add_scenario_args",
    "add_set_arg",
    "scenario_from_args",
    "load_scenario",
    "add_out_arg",
    "check_out_dir",
    "format_summary",
]


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _print_error(field: str, message: str) -> None:
    head = f"{field}: " if field else ""
    print(f"{PROG}: error: {_one_line(head + message)}", file=sys.stderr)


def _check_backend(cfg: Config) -> None:
    """Fail early (as bad input) when the configured plant backend cannot run here."""
    if cfg.backend == "mujoco":
        if importlib.util.find_spec("mujoco") is None:
            raise ConfigError("plant.backend",
                              "'mujoco' needs the mujoco package "
                              "(pip install 'flexjoint[mujoco]'); or use 'analytic'")
        if importlib.util.find_spec("flexjoint.plants.mujoco_backend") is None:
            raise ConfigError("plant.backend",
                              "'mujoco' is not available in this installation; use 'analytic'")


def _fmt(v: Any, unit: str = "") -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, int):
        s = str(v)
    elif isinstance(v, float):
        s = "nan" if v != v else f"{v:.6g}"
    else:
        s = str(v)
    return f"{s} {unit}".rstrip() if s != "nan" else s


_SUMMARY_UNITS = {
    "rms_z1": "rad", "max_abs_z1": "rad", "max_abs_z1_tail": "rad", "iae_z1": "rad s",
    "min_inter_event_s": "s", "mean_inter_event_s": "s", "max_abs_u": "N m",
    "max_abs_uc": "N m", "saturated_fraction": "",
}


def format_summary(result: Any, out: Path | None = None) -> str:
    """A short multi-line summary of one :class:`~flexjoint.SimResult`."""
    rows: list[tuple[str, str]] = [("run", str(result.info.get("run_name", result.config.name)))]
    rows.append(("controller", f"{result.config.controller.NAME}, trigger "
                               f"{result.config.trigger.NAME}, saturation "
                               f"{result.config.saturation.kind}"))
    if result.status == "diverged":
        rows.append(("status", f"diverged at t={result.t_end:.6g} s "
                               f"(signal {result.diverged_signal})"))
    else:
        rows.append(("status", "ok"))
    rows.append(("t_end", _fmt(float(result.t_end), "s")))
    m = result.metrics
    for key in ("rms_z1", "max_abs_z1", "max_abs_z1_tail"):
        if key in m:
            rows.append((key, _fmt(m[key], _SUMMARY_UNITS[key])))
    if "updates" in m:
        causes = ", ".join(f"{k} {v}" for k, v in result.cause_counts().items())
        rows.append(("updates", f"{m['updates']}" + (f" ({causes})" if causes else "")))
    for key in ("min_inter_event_s", "mean_inter_event_s", "max_abs_u", "max_abs_uc",
                "saturated_fraction"):
        if key in m:
            rows.append((key, _fmt(m[key], _SUMMARY_UNITS[key])))
    if "wall_time_s" in result.info:
        rows.append(("wall_time", _fmt(float(result.info["wall_time_s"]), "s")))
    if out is not None:
        rows.append(("wrote", str(out)))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def _emit(text: str, stream: TextIO | None = None) -> None:
    print(text, file=stream or sys.stdout)


# ===========================================================================
# Subcommands
#
# HOW TO ADD A SUBCOMMAND (compare, sweep, montecarlo, tune, ...)
#
# 1. Write ``_add_<name>(subparsers)``: create the parser with
#        p = subparsers.add_parser("<name>", help="one line", description="...")
#    add its arguments (reuse add_scenario_args / add_set_arg / add_out_arg),
#    and end with ``p.set_defaults(handler=_cmd_<name>)``.
# 2. Write ``_cmd_<name>(args) -> int``:
#    * validate EVERYTHING first (configs via scenario_from_args/load_scenario,
#      the output folder via check_out_dir(kind=...), numeric flags), before
#      computing or writing anything;
#    * import library modules at the top of the module (inside a function only with
#      the reason written beside it: an optional part or dependency);
#    * write only through flexjoint.io atomic writes (atomic_dir, ...);
#    * print a short summary on stdout and return an EXIT_* code.
#    Bad input: raise ConfigError(field, message) -> one stderr line, exit 2.
#    Other one-line failures: raise CLIError(field, message, code).
#    KeyboardInterrupt and OSError are handled by main().
# 3. Append ``_add_<name>`` to SUBCOMMANDS (bottom of this section).
# 4. Document it in docs/cli.md (example + exit codes); test it in tests/test_cli.py.
# ===========================================================================
def _add_presets(subparsers: Any) -> None:
    p = subparsers.add_parser("presets", help="list the scenario presets",
                              description="List the preset ids with their descriptions.")
    p.set_defaults(handler=_cmd_presets)


def _cmd_presets(args: argparse.Namespace) -> int:
    items = list_presets()
    width = max((len(k) for k in items), default=0)
    for name, desc in items.items():
        _emit(f"{name:<{width}}  {desc}")
    return EXIT_OK


def _add_show_config(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "show-config", help="print a scenario's complete TOML",
        description="Print the complete, validated scenario (every field, defaults included) "
                    "as TOML: a preset id or a TOML file, with optional --set overrides.")
    p.add_argument("source", metavar="PRESET_OR_TOML", help="preset id or path to a .toml file")
    add_set_arg(p)
    p.set_defaults(handler=_cmd_show_config)


def _cmd_show_config(args: argparse.Namespace) -> int:
    cfg = load_scenario(args.source, None, args.overrides)
    sys.stdout.write(dumps_config(cfg))
    return EXIT_OK


def _add_simulate(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "simulate", help="run one scenario and write its results folder",
        description="Run one scenario (a preset or a TOML file, with --set overrides) and "
                    "write metrics.json, trajectory.parquet, config.toml, result.json and figures "
                    "to --out (atomically; one line per file on stderr; flexjoint.load_result "
                    "reads it back). Exit 0 when the run reached its horizon, 3 when it "
                    "diverged (the folder still holds the partial results), 2 on bad input.")
    add_scenario_args(p)
    add_out_arg(p)
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures (the slow part)")
    p.add_argument("--figure-format", choices=("png", "svg", "both"), default="png",
                   help="file type of the figures (default png; both = PNG and SVG, about twice the time)")
    p.add_argument("--format", dest="fmt", choices=("parquet", "csv", "both"), default="parquet",
                   help="trajectory file format (default parquet)")
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="keep every N-th sample in the trajectory file, plus each update and the "
                        "last sample (default 1: all)")
    p.add_argument("--parquet", action="store_true", help=argparse.SUPPRESS)  # old flag: the default now
    p.set_defaults(handler=_cmd_simulate)


def _cmd_simulate(args: argparse.Namespace) -> int:
    cfg = scenario_from_args(args)
    _check_backend(cfg)
    out = check_out_dir(args.out)
    if args.every < 1:
        raise ConfigError("--every", f"must be an integer >= 1 (got {args.every})")
    from .feasibility import warning_line

    warn = warning_line(cfg)
    if warn:
        print(f"{PROG}: {warn}", file=sys.stderr)
    res = sim.simulate(cfg)
    with writing_out(out):
        res.save(out, figures=not args.no_figures, fmt=args.fmt, every=args.every,
                 log=lambda line: _emit(line, sys.stderr), figure_format=args.figure_format)
    _emit(format_summary(res, out))
    return EXIT_OK if res.status == "ok" else EXIT_DIVERGED


def _add_reproduce(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "reproduce", help="reproduce the paper's Section IV (figures and report)",
        description="Run the paper's scenarios and write the five figures, metrics and a "
                    "report to --out. --quick uses a short horizon (a smoke test).")
    add_out_arg(p, required=False, default="results/reproduce")
    p.add_argument("--quick", action="store_true", help="short horizon, for a quick check")
    p.set_defaults(handler=_cmd_reproduce)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    if importlib.util.find_spec("flexjoint.reproduce") is None:
        raise CLIError("reproduce", "flexjoint.reproduce is not available in this installation")
    out = check_out_dir(args.out)
    # reproduce is the one part an installation may leave out (the find_spec check above)
    from .reproduce import run_reproduce

    with writing_out(out):
        rv = run_reproduce(out=out, quick=bool(args.quick), progress=True)
    if isinstance(rv, int) and not isinstance(rv, bool):
        return rv
    return EXIT_OK


def _add_check(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "check", help="feasibility and time scales of a scenario (docs/robot.md)",
        description="Print the peak exact inverse-dynamics torque along y_d against u_max, the "
                    "peak link and rotor speeds, the plant's time scales, the RK4 step limit and "
                    "a verdict. Exit 0 when feasible, 3 when not, 2 on bad input.")
    add_scenario_args(p)
    p.set_defaults(handler=_cmd_check)


def _cmd_check(args: argparse.Namespace) -> int:
    from .feasibility import check

    rep = check(scenario_from_args(args))
    _emit(rep.format())
    return EXIT_OK if rep.feasible else EXIT_DIVERGED


def _add_robot(subparsers: Any) -> None:
    """``design`` and ``suite``: your plant (flexjoint.robot_design, flexjoint.suite, docs/robot.md)."""
    from .joint_design import add_cli_dispatch as add_joint_design
    from .robot_design import add_cli as add_design
    from .suite import add_cli as add_suite

    add_design(subparsers)
    add_joint_design(subparsers)  # design on a robot of several joints: per joint (docs/multijoint.md)
    add_suite(subparsers)


def _add_jobs(subparsers: Any) -> None:
    """``compare``, ``sweep``, ``montecarlo``, ``tune``: batch jobs (flexjoint.jobs.cli)."""
    jobs_cli.add_cli(subparsers)


def _add_hil(subparsers: Any) -> None:
    """``hil``: controller and plant in two processes over UDP (flexjoint.network.hil, docs/network.md)."""
    from .network.hil import add_cli

    add_cli(subparsers)


#: Parser builders, one per subcommand, in ``--help`` order (see HOW TO above).
SUBCOMMANDS: list[Callable[[Any], None]] = [
    _add_presets,
    _add_show_config,
    _add_simulate,
    _add_check,
    _add_reproduce,
    _add_jobs,
    _add_robot,
    _add_hil,
]


# ===========================================================================
# Entry point
# ===========================================================================
def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand of :data:`SUBCOMMANDS`."""
    parser = Parser(
        prog=PROG,
        description="Event-triggered adaptive neural tracking control of flexible-joint "
                    "robots: simulate, reproduce and inspect scenarios.",
        epilog="Exit codes: 0 ok, 1 failure, 2 bad input, 3 simulation diverged, "
               "130 interrupted, 143 terminated. See docs/cli.md.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C (temporaries removed)."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Bad input (:class:`ConfigError`, argparse usage errors) prints one line
    ``flexjoint: error: <field>: <message>`` on stderr and returns 2. Ctrl-C
    (SIGINT) and SIGTERM unwind the command (temporary files and folders are
    removed, worker processes stopped, finished job batches kept), print one
    line and return 130 and 143 (the command, :func:`console_main`, then
    ends at once if runs are still going on threads).

    Run as the command itself (``argv`` None: the ``flexjoint`` script, ``python -m
    flexjoint``), it freezes the garbage collector's objects when the command is done
    (:func:`gc.freeze`), since the process ends next: the interpreter's exit then skips
    collecting them (0.25-0.4 s of a 1.9 s cached ``flexjoint simulate``, most of the
    objects numba's). The young generations are collected first (``gc.collect(1)``: a few
    ms), so garbage of the command's last steps still runs its finalisers. The contract for
    the commands: every file is closed, every temporary removed and every worker stopped
    explicitly (context managers, ``finally``), never by the collector. A long-lived
    process that calls ``main()`` without arguments (IPython's ``%run -m flexjoint``) keeps
    its objects frozen afterwards; call ``main(sys.argv[1:])`` there.
    """
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        code = _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if argv is None:  # the process's command, not a call from Python (docstring)
            gc.collect(1)
            gc.freeze()
    return code


def console_main() -> int:
    """The ``flexjoint`` command and ``python -m flexjoint``: :func:`main`, then the process's end.

    After an interruption (130, 143) with runs still going on threads of the
    jobs' executor (compiled code, which cannot be interrupted), it ends the
    process at once (:func:`os._exit`) instead of waiting for those runs.
    A session that calls :func:`main` (IPython's ``%run -m flexjoint``, tests)
    is never ended this way.
    """
    code = main()
    if code in (EXIT_INTERRUPTED, EXIT_TERMINATED) and _runs_on_threads():
        _exit_now(code)
    return code


def _runs_on_threads() -> bool:
    """Whether threads of the jobs' executor are still in a run (compiled code: not interruptible)."""
    return any(t.name.startswith(RUN_THREAD_PREFIX) and t.is_alive() for t in threading.enumerate())


def _exit_now(code: int) -> None:
    """End the interrupted command now, not after the runs in progress on threads.

    Python would wait at exit for each thread's current run (minutes for a
    long horizon), and a second Ctrl-C in that wait prints a traceback. By
    now the command has unwound: finished batches are written (atomically),
    temporaries removed, files closed; the runs in progress are discarded,
    as a killed worker process's are, and ``--resume`` reruns them.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _main(argv: Sequence[str] | None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(None if argv is None else list(argv))
        return int(args.handler(args))
    except ConfigError as exc:
        _print_error(exc.field, exc.message)
        return EXIT_USAGE
    except CLIError as exc:
        _print_error(exc.field, exc.message)
        return exc.code
    except Terminated:
        print(f"{PROG}: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as exc:  # --help, --version
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_FAILURE)
    except BrokenPipeError:
        # output piped into a command that stopped reading (e.g. `| head`)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:
        _print_error(str(exc.filename or "io"), exc.strerror or str(exc))
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
