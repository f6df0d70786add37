"""The ``mobman-pin`` command line: simulate, reproduce the paper, sweep parameters, inspect robots."""

from __future__ import annotations

import argparse
import ast
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path

from .errors import ConfigError, MobmanError, MobmanWarning
from .files import LOCK_NAME, MANIFEST, FolderLock, finish_run_folder, remove_temporaries
from .model.registry import robot_names
from .settings import Limits, Setting
from .sim.engine import ENGINES
from .sim.scenario import SETTINGS
from .studies.builtin import STUDIES
from .version import __version__

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and the exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    #: The subcommands' parsers, by name (the top-level parser's).
    commands: dict[str, argparse.ArgumentParser]


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` only where the default is a value (not None, not a flag's False)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


def _fmt(prog):
    return _HelpFormatter(prog, max_help_position=32)


class _OutDir:
    """The output folder of a command: created when the run starts (after every check) and locked
    for the run (a second run into it is refused); the temporary files of an interrupted earlier
    run are removed, and so are this run's own if it fails; a folder the failed run created is
    removed again if it is left empty. :meth:`finish` keeps exactly this run's files."""

    def __init__(self, path: str) -> None:
        if not str(path).strip():
            raise ConfigError("--out must name a folder, got an empty path")
        self.path = Path(path)
        self._created = False
        self._lock = FolderLock(self.path)

    def __enter__(self) -> Path:
        p = self.path
        if p.exists() and not p.is_dir():
            raise MobmanError(f"cannot write into output folder {str(p)!r}: it is a file, not a folder")
        self._created = not p.exists()
        try:
            p.mkdir(parents=True, exist_ok=True)
            probe = p / ".mobman-pin-write-test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise MobmanError(f"cannot write into output folder {str(p)!r}: {exc.strerror or exc}") from None
        try:
            self._lock.acquire()
        except MobmanError:
            self._created = False  # not ours to remove
            raise
        remove_temporaries(p)
        return p

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            remove_temporaries(self.path)
        self._lock.release()
        if exc_type is not None and self._created:
            try:
                self.path.rmdir()  # only if the failed run left it empty
            except OSError:
                pass

    def finish(self, written: Sequence[Path]) -> None:
        finish_run_folder(self.path, list(written))


def _parse_set(items: Sequence[str]) -> dict:
    """``NAME=VALUE`` items as overrides: a Python literal where the value is one (``2.0``,
    ``(1, 2)``, ``None``), else the text itself; each scenario config validates its own values."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set takes NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        try:
            parsed = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            parsed = value.strip()
        out[name.strip()] = parsed
    return out


def _setting_help(setting: Setting) -> str:
    unit = f" [{setting.unit}]" if setting.unit else ""
    return f"{setting.doc}{unit}"


def _add_setting_option(p: argparse.ArgumentParser, setting: Setting) -> None:
    """The command-line option of a setting, from its declaration (mobman_pin.settings)."""
    check = setting.check
    choices = check.choices()
    kwargs: dict = {"default": None, "help": _setting_help(setting) + " (default: the scenario's)"}
    if choices is not None:
        kwargs["choices"] = choices
    else:
        kwargs["metavar"] = (setting.unit or "VALUE").replace("·", "").replace("/", "_").upper()
        if check.cli_type is not None:
            kwargs["type"] = check.cli_type
    if isinstance(getattr(check, "inner", check), Limits):
        kwargs["nargs"] = "+"
    p.add_argument(setting.flag, dest=setting.name, **kwargs)


def _add_common_run_options(p: argparse.ArgumentParser) -> None:
    duration = SETTINGS["duration"]
    p.add_argument(
        duration.flag,
        type=float,
        default=None,
        metavar="S",
        help=f"{_setting_help(duration)} (default: the paper's 20 s)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="simulation engine: fast (compiled C, or CasADi's VM without a C compiler), compiled, vm, "
        "or reference (Pinocchio and NumPy, the oracle); default: $MOBMAN_PIN_ENGINE, else fast",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars or messages")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mobman-pin",
        description=(
            "Dynamics and control of nonholonomic mobile manipulators (Pinocchio). Reproduces "
            "'A Fuzzy Backstepping Control of a Mobile Manipulator with Torque Limits Avoidance'."
        ),
        formatter_class=_fmt,
    )
    parser.add_argument("--version", action="version", version=f"mobman-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    s = sub.add_parser(
        "simulate",
        help="run one scenario and write its result and figures",
        formatter_class=_fmt,
        description="Run one closed-loop simulation of the paper's scenario.",
    )
    s.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    for name, setting in SETTINGS.items():
        if setting.flag is not None and name != "duration":  # --duration: a common run option
            _add_setting_option(s, setting)
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any scenario field, e.g. --set k1=2.0 --set fuzzy_u_max=20 (repeatable)",
    )
    s.add_argument(
        "--plots",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write the PNG figures (paths, errors, torques)",
    )
    s.add_argument("--html", action="store_true", help="write DIR/animation.html (meshcat, one offline file)")
    s.add_argument("--csv", action="store_true", help="also write DIR/result.csv")
    _add_common_run_options(s)

    r = sub.add_parser(
        "reproduce",
        help="run every weighting of the paper's scenario; figures, claims, animations",
        formatter_class=_fmt,
        description="Reproduce the paper's Sec. 4: every weighting and control law, the hard-limit "
        "mechanisms, the claims table (Markdown and CSV), figures and HTML animations.",
    )
    r.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    r.add_argument(
        "--html", action=argparse.BooleanOptionalAction, default=True, help="write the HTML animations"
    )
    r.add_argument(
        "--plots", action=argparse.BooleanOptionalAction, default=True, help="write the PNG figures"
    )
    r.add_argument(
        "--lossless",
        action="store_true",
        help="keep every bit of each result.npz (default: each float column rounded within "
        "studies.reproduce.RESULT_PRECISION of its peak, a quarter of the size)",
    )
    _add_common_run_options(r)

    i = sub.add_parser(
        "info",
        help="print a robot model's summary",
        formatter_class=_fmt,
        description="Print a robot model's summary: its coordinates, feasible velocities, wheel "
        "geometry and torque limits.",
    )
    i.add_argument("--robot", choices=robot_names(), default="paper", help="robot model")

    w = sub.add_parser(
        "sweep",
        help="run a built-in parameter study",
        formatter_class=_fmt,
        description="Run a built-in parameter study locally (process pool) or on a Dask cluster.",
    )
    w.add_argument("study", choices=sorted(STUDIES), help="the study")
    w.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    w.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="address of an existing Dask scheduler (default: a local process pool)",
    )
    w.add_argument(
        "--workers", type=int, default=None, metavar="N", help="local worker processes (default: all cores)"
    )
    _add_common_run_options(w)
    parser.commands = dict(sub.choices)
    return parser


def _info(args) -> int:
    from .model.registry import load_robot, robot_entry

    robot = load_robot(args.robot)
    g = robot.geometry
    print(robot)
    print(f"  {robot_entry(args.robot).description}")
    print(f"  coordinates q ({robot.nq}): {', '.join(robot.coordinate_names)}")
    print(f"  feasible velocities ż ({robot.h}): {', '.join(robot.velocity_names)}")
    print(f"  {g.summary(robot.wheel_joints)}")
    print(f"  torque limits [N·m] (wheels, then arm): {robot.tau_limits.tolist()}")
    return 0


#: Flat names the ``simulate`` command sets with an option of its own, and that option.
_OWN_OPTIONS = {name: st.flag for name, st in SETTINGS.items() if st.flag is not None}


def _simulate_scenario(args):
    from .sim.assembly import initial_state, torque_limits
    from .sim.presets import ROBOT_SCENARIOS, paper_scenario

    over = _parse_set(args.set)
    clash = sorted(set(over) & set(_OWN_OPTIONS))
    if clash:
        raise ConfigError(f"use {_OWN_OPTIONS[clash[0]]} instead of --set {clash[0]}=...")
    for name in _OWN_OPTIONS:
        value = getattr(args, name)
        if isinstance(value, list):  # nargs="+": one value for every joint, or one per joint
            value = value[0] if len(value) == 1 else tuple(value)
        if value is not None:
            over[name] = value
    weighting = over.pop("weighting", "inertia")
    # TIAGo and TIAGo Pro follow their own 3D paths (ROBOT_SCENARIOS); any other robot the paper's.
    make = ROBOT_SCENARIOS.get(over.get("robot"), paper_scenario)
    scenario = make(weighting, **over)
    _check_effective(scenario, over)
    # Does it fit the robot? (before any folder is created or any work is done)
    torque_limits(scenario)
    initial_state(scenario)
    return scenario


def _check_effective(scenario, over: dict) -> None:
    """ConfigError for a setting given where it has no effect (``--ground-friction`` on the ideal plant)."""
    for name in over:
        only = SETTINGS[name].only if name in SETTINGS else None
        if only is not None and scenario.get(only[0]) != only[1]:
            flag = _OWN_OPTIONS.get(name, f"--set {name}")
            value = only[1].value if hasattr(only[1], "value") else only[1]
            has = scenario.to_dict()[only[0]]  # the plain (JSON) form of the setting's value
            raise ConfigError(
                f"{flag} applies only with {only[0]}={value!r} (add {_OWN_OPTIONS.get(only[0], only[0])} "
                f"{value}); this scenario has {only[0]}={has!r}"
            )


def _simulate(args) -> int:
    from .sim.simulate import simulate

    scenario = _simulate_scenario(args)
    folder = _OutDir(args.out)
    with folder as out:
        result = simulate(scenario, progress=not args.quiet, engine=args.engine)
        written = [result.save(out / "result.npz")]
        if args.csv:
            written.append(result.to_csv(out / "result.csv"))
        if args.plots:
            from .viz.figures import plot_result

            written += list(plot_result(result, out).values())
        if args.html:
            from .viz.html import animate_result

            written.append(animate_result(result, out / "animation.html"))
        folder.finish(written)
    if not args.quiet:
        m = result.metrics()
        print(
            f"{scenario.label}: max |τ| {m['max_abs_tau']:.3g} N·m "
            f"({m['max_torque_ratio']:.3g}× limit), final end-effector error {m['ee_final_error']:.2e} m, "
            f"platform {m['platform_final_error']:.2e} m; {result.wall_time:.1f} s"
        )
        print(f"wrote {', '.join(p.name for p in written)} in {out}")
    return 0


def _reproduce(args) -> int:
    from .studies.reproduce import RESULT_PRECISION, default_runs, reproduce

    runs = default_runs(args.duration)
    folder = _OutDir(args.out)
    log = None if args.quiet else (lambda line: print(line, flush=True))
    with folder as out:
        metrics = reproduce(
            out,
            runs=runs,
            html=args.html,
            plots=args.plots,
            progress=not args.quiet,
            log=log,
            engine=args.engine,
            precision=None if args.lossless else RESULT_PRECISION,
        )
        folder.finish([p for p in out.rglob("*") if p.is_file() and p.name not in (MANIFEST, LOCK_NAME)])
    if not args.quiet:
        claims = (out / "claims.md").read_text(encoding="utf-8")
        print(claims)
        n_claims = sum(1 for line in claims.splitlines() if line.startswith("|")) - 2  # less the header
        ok = sum("status" not in m for m in metrics.values())
        print(
            f"wrote {len(metrics)} runs ({ok} finished), {n_claims} claims in claims.md and claims.csv, "
            f"and metrics.csv in {out}"
        )
    return 0


def _sweep(args) -> int:
    from .studies.builtin import run_study, study_named
    from .studies.executors import check_scheduler_address

    study_named(args.study).scenarios(args.duration)  # validates the study and the duration first
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be a positive integer, got {args.workers}")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)  # before any folder exists
    with _OutDir(args.out) as out:
        table = run_study(
            args.study,
            out,
            scheduler=args.scheduler,
            workers=args.workers,
            duration=args.duration,
            progress=not args.quiet,
            engine=args.engine,
        )
    if not args.quiet:
        ok = int((table["status"] == "ok").sum())
        print(f"{len(table)} runs ({ok} finished); wrote {args.study}.csv and {args.study}.png in {out}")
    return 0


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it ends as on Ctrl-C: files whole or absent."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mobman-pin``; returns the exit status."""
    parser = _build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command is None:
        if extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        parser.print_help()
        return 2
    if extra:
        parser.commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    handler = {"info": _info, "simulate": _simulate, "reproduce": _reproduce, "sweep": _sweep}[args.command]
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore" if getattr(args, "quiet", False) else "always", MobmanWarning)
            warnings.showwarning = _one_line_warning(args.command)
            code = handler(args)
            _finish_compiles(args)
        return code
    except MobmanError as exc:
        print(f"mobman-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        how = "terminated (SIGTERM)" if isinstance(exc, _Terminated) else "interrupted"
        print(f"mobman-pin {args.command}: {how}; files are written whole or not at all", file=sys.stderr)
        return 128 + signal.SIGTERM if isinstance(exc, _Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _finish_compiles(args) -> None:
    """Wait for the compiled steps the run started in the background (for the next run), saying so."""
    from .sim.engine.compiler import failed_compiles, finish_compiles, pending_compiles
    from .sim.engine.loading import vm_fallback_warning

    jobs = pending_compiles(optional=False)  # an optimized library behind a quick one: not waited for
    if jobs and not getattr(args, "quiet", False):
        print(
            f"mobman-pin {args.command}: done; compiling {len(jobs)} step(s) for the next run",
            file=sys.stderr,
            flush=True,
        )
    finish_compiles()
    for job in failed_compiles():
        vm_fallback_warning(job.error, stacklevel=3)


def _one_line_warning(command: str):
    """``warnings.showwarning`` for the command line: the package's warnings as one line each."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, MobmanWarning):
            print(f"mobman-pin {command}: warning: {message}", file=sys.stderr, flush=True)
        else:
            default(message, category, filename, lineno, file, line)

    return show


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
