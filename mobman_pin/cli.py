"""The ``mobman-pin`` command line: simulate, reproduce the paper, sweep parameters, inspect robots."""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Sequence
from pathlib import Path

from .control.limits import LimitMechanism
from .control.redundancy import WEIGHTINGS
from .control.task_space import CONTROL_LAWS
from .errors import ConfigError, MobmanError
from .files import MANIFEST, finish_run_folder
from .model.registry import robot_names
from .sim.configs import PlantKind
from .sim.engine import ENGINES
from .studies.builtin import STUDIES

__all__ = ["main"]

_LIMITS = ("none", *(m.value for m in LimitMechanism))


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and the exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` only where the default is a value (not None, not a flag's False)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


def _fmt(prog):
    return _HelpFormatter(prog, max_help_position=32)


class _OutDir:
    """The output folder of a command: created when the run starts (after every check), removed
    again if the run fails and leaves it empty; :meth:`finish` keeps exactly this run's files."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)
        self._created = False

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
        return p

    def __exit__(self, exc_type, exc, tb) -> None:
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


def _add_common_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated time [s] (default: the paper's 20 s)",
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
    from . import __version__

    parser.add_argument("--version", action="version", version=f"mobman-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    s = sub.add_parser(
        "simulate",
        help="run one scenario and write its result and figures",
        formatter_class=_fmt,
        description="Run one closed-loop simulation of the paper's scenario.",
    )
    s.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    s.add_argument(
        "--robot", choices=robot_names(), default="paper", help="robot model (the registry's names)"
    )
    s.add_argument(
        "--weighting",
        choices=WEIGHTINGS,
        default="inertia",
        help="pseudo-inverse weighting of eq. 13: identity (J#), inertia (Q=M), paper (Q=ML⁻²), "
        "torque (Q=ML⁻²M)",
    )
    s.add_argument(
        "--law",
        choices=CONTROL_LAWS,
        default="eq17",
        help="control law: the paper's eq. 17, or τ = M[J̄(u_T − J̇ż) + N̄u_N] + C + G",
    )
    s.add_argument(
        "--limits",
        choices=_LIMITS,
        default="none",
        help="hard torque-limit mechanism (none: the paper's, torques unbounded)",
    )
    s.add_argument("--dt", type=float, default=None, metavar="S", help="control period [s] (default 0.001)")
    s.add_argument(
        "--tau-limit",
        type=float,
        nargs="+",
        default=None,
        metavar="NM",
        help="torque limits [N·m]: one for every joint, or one per joint (default: the URDF's)",
    )
    s.add_argument(
        "--plant",
        choices=[k.value for k in PlantKind],
        default="ideal",
        help="what the torques act on: the ideal model (wheels never slip) or MuJoCo (real ground)",
    )
    s.add_argument(
        "--ground-friction",
        type=float,
        default=None,
        metavar="MU",
        help="friction coefficient of the tyre-floor contact (MuJoCo plant; default 1.0)",
    )
    s.add_argument(
        "--traction-limit",
        type=float,
        default=None,
        metavar="MU",
        help="friction coefficient the controller may ask of the floor (needs --limits qp; default: none)",
    )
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
    _add_common_run_options(r)

    i = sub.add_parser("info", help="print a robot model's summary", formatter_class=_fmt)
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
    return parser


def _info(args) -> int:
    from .model.registry import load_robot, robot_entry

    robot = load_robot(args.robot)
    g = robot.geometry
    print(robot)
    print(f"  {robot_entry(args.robot).description}")
    print(f"  coordinates q ({robot.nq}): {', '.join(robot.coordinate_names)}")
    print(f"  feasible velocities ż ({robot.h}): {', '.join(robot.coordinate_names[3:])}")
    print(f"  wheel radius r = {g.r:.4g} m, half-track b = {g.half_track:.4g} m")
    print(f"  torque limits [N·m]: {robot.tau_limits.tolist()}")
    return 0


#: Options of ``simulate`` that set a scenario parameter, and that parameter's flat name.
_OWN_OPTIONS = {
    "robot": "--robot",
    "weighting": "--weighting",
    "control_law": "--law",
    "limits": "--limits",
    "duration": "--duration",
    "dt": "--dt",
    "tau_limits": "--tau-limit",
    "plant": "--plant",
    "ground_friction": "--ground-friction",
    "traction_limit": "--traction-limit",
}


def _simulate_scenario(args):
    from .sim.assembly import initial_state, torque_limits
    from .sim.presets import paper_scenario, tiago_scenario

    over = _parse_set(args.set)
    clash = sorted(set(over) & set(_OWN_OPTIONS))
    if clash:
        raise ConfigError(f"use {_OWN_OPTIONS[clash[0]]} instead of --set {clash[0]}=...")
    over["robot"] = args.robot
    over["control_law"] = args.law
    over["limits"] = None if args.limits == "none" else args.limits
    if args.tau_limit is not None:
        over["tau_limits"] = args.tau_limit[0] if len(args.tau_limit) == 1 else tuple(args.tau_limit)
    over["plant"] = args.plant
    for name, value in (
        ("duration", args.duration),
        ("dt", args.dt),
        ("ground_friction", args.ground_friction),
        ("traction_limit", args.traction_limit),
    ):
        if value is not None:
            over[name] = value
    # TIAGo follows its own 3D path (tiago_scenario); any other robot the paper's planar one.
    make = tiago_scenario if args.robot == "tiago" else paper_scenario
    scenario = make(args.weighting, **over)
    # Does it fit the robot? (before any folder is created or any work is done)
    torque_limits(scenario)
    initial_state(scenario)
    return scenario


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
    from .studies.reproduce import default_runs, reproduce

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
        )
        folder.finish([p for p in out.rglob("*") if p.is_file() and p.name != MANIFEST])
    if not args.quiet:
        claims = (out / "claims.md").read_text(encoding="utf-8")
        print(claims)
        n_claims = sum(1 for line in claims.splitlines()[2:] if line.startswith("|"))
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mobman-pin``; returns the exit status."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    handler = {"info": _info, "simulate": _simulate, "reproduce": _reproduce, "sweep": _sweep}[args.command]
    try:
        return handler(args)
    except MobmanError as exc:
        print(f"mobman-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"mobman-pin {args.command}: interrupted; files are written whole or not at all", file=sys.stderr
        )
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
