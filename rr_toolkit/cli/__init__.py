"""The ``rr-toolkit`` command line: one verb per capability, ``--help`` on each.

Exit codes (:data:`EXIT_CODES`): 0 done; 1 the run finished but failed (it diverged, or the
solver solved no cycle and every cycle fell back); 2 usage error or bad input (a one-line
message on stderr, before any work); 74 an output could not be written (a full disk, a folder
removed during the run, stdout full or closed: one line on stderr, the previous file intact);
130 interrupted; 141 stdout closed early (``| head``).
stdout carries only the verb's documented output (JSON, tables), written once the verb is done;
messages go to stderr.  JSON is strict: a non-finite number is written as ``null``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import io
import json
import math
import os
import re
import shutil
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from rr_toolkit import __version__
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError
from rr_toolkit.core.outputs import (
    OutputWriteError,
    atomic_path,
    check_output_file,
    existing_folders,
    refuse_collisions,
    refuse_vanished,
)
from rr_toolkit.runner.arguments import (
    HELD_OUTPUT,
    add_robot_arguments,
    add_scenario_arguments,
    looks_like_path,
    parse_setting,
    robot_from_args,
    say,
)
from rr_toolkit.runner.arguments import repeatable as _repeatable

__all__ = [
    "BLAS_THREADS",
    "EXIT_CODES",
    "EXIT_OUTPUT_FAILED",
    "TEX_SYSTEMS",
    "add_robot_arguments",
    "add_scenario_arguments",
    "build_parser",
    "json_text",
    "looks_like_path",
    "main",
    "output_file",
    "parse_command_line",
    "parse_setting",
    "robot_from_args",
    "say",
    "verb",
]

#: Exit code -> meaning (the same table is in ``rr-toolkit --help`` and docs/guide/errors.md).
EXIT_CODES: dict[int, str] = {
    0: "done",
    1: "the run finished but failed: it diverged, or every cycle fell back",
    2: "usage error or bad input (one line on stderr, before any work)",
    74: "an output could not be written: a full disk, a folder removed during the run, stdout "
    "full or closed (one line on stderr; the previous file is intact)",
    130: "interrupted (Ctrl-C)",
    141: "stdout was closed early (a pipe such as '| head')",
}

#: The exit code of an output that could not be written (``EX_IOERR`` of sysexits.h).
EXIT_OUTPUT_FAILED = 74

Handler = Callable[[argparse.Namespace], int]
_VERBS: list[Callable[[argparse._SubParsersAction], None]] = []


def verb(register: Callable[[argparse._SubParsersAction], None]) -> Callable:
    """Record a function that adds one sub-command to the parser."""
    _VERBS.append(register)
    return register


def _finite_or_null(value: object) -> object:
    """``value`` with every non-finite float (NaN, ±inf) replaced by ``None``, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite_or_null(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(item) for item in value]
    return value


def json_text(payload: object, indent: int = 2) -> str:
    """Strict JSON of ``payload`` (RFC 8259: no NaN/Infinity tokens; those become ``null``)."""
    return json.dumps(_finite_or_null(payload), indent=indent, allow_nan=False)


def _print_json(payload: object, indent: int = 2) -> None:
    say(json_text(payload, indent))


class _Parser(argparse.ArgumentParser):
    """The CLI's parsers: no abbreviated flags, usage errors as one line on stderr (exit 2).

    Abbreviations are off so that a flag added later cannot change an old command line.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """One line on stderr, exit 2 (argparse's default also prints the usage)."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _is_set_name(text: str) -> bool:
    """A parameter-set name (``nominal``, ``firmware``...), not a number like ``nan`` or ``inf``."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", text):
        return False
    try:
        float(text)
    except ValueError:
        return True
    return False


_Arguments = Callable[[argparse.ArgumentParser], None]


def _command(
    name: str, arguments: _Arguments, help: str, description: str | Callable[[], str]
) -> Callable[[Handler], Handler]:
    """Register the decorated handler as verb ``name``; ``arguments(p)`` adds its flags.

    ``help`` is its line in ``rr-toolkit --help``, ``description`` the text of ``rr-toolkit
    NAME --help``: a function for a text that quotes a module the CLI imports only when the
    parser is built.
    """

    def decorate(handler: Handler) -> Handler:
        @verb
        def register(sub: argparse._SubParsersAction) -> None:
            text = description if isinstance(description, str) else description()
            p = sub.add_parser(name, help=help, description=text)
            arguments(p)
            p.set_defaults(handler=handler)

        return handler

    return decorate


def _json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print as JSON")


_Rows = list[dict[str, Any]] | dict[str, dict[str, str]]


def _listing(
    name: str, rows: Callable[[], _Rows], help: str, description: str
) -> Callable[[Callable[[Any], None]], Callable[[Any], None]]:
    """Register verb ``name``, which lists ``rows()``: JSON with ``--json``, else a table.

    ``rows()`` is the JSON-ready data; the decorated function prints it as the table.
    """

    def decorate(table: Callable[[Any], None]) -> Callable[[Any], None]:
        @_command(name, _json_flag, help=help, description=description)
        def handler(args: argparse.Namespace) -> int:
            data = rows()
            if args.json:
                _print_json(data)
            else:
                table(data)
            return 0

        return table

    return decorate


# ------------------------------------------------------------------------------------ robots
def _robot_rows() -> list[dict[str, Any]]:
    from rr_toolkit.model.robot import load_robot, robot_names

    return [load_robot(name).describe() for name in robot_names()]


@_listing(
    "robots",
    _robot_rows,
    help="list the robots with n, m, l and end-effector frame",
    description="List the robots load_robot() knows: joints n, task dimension m, "
    "parameters l, end-effector frame. --json prints each robot's full description.",
)
def _robot_table(robots: list[dict[str, Any]]) -> None:
    say(f"{'robot':8} {'n':>2} {'m':>2} {'l':>3}  frame")
    for r in robots:
        say(f"{r['name']:8} {r['n']:>2} {r['m']:>2} {r['l']:>3}  {r['frame']}")


# -------------------------------------------------------------------------------- kinematics
def _kinematics_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_arguments(p, required=True)
    p.add_argument("--theta", required=True, help="joint angles [rad], comma-separated")
    p.add_argument(
        "--params",
        default="true",
        help="parameter set name (true, nominal, or a robot-specific set such as jaco2's "
        "firmware) or comma-separated values [m]; default: true",
    )
    p.add_argument("--u", help="joint velocities [rad/s], comma-separated: also print Y")


@_command(
    "kinematics",
    _kinematics_arguments,
    help="print x, J, R, the 6-row J_pose (and Y with --u) as JSON",
    description="Forward kinematics of ROBOT at joint angles THETA: end-effector position x "
    "[m], position Jacobian J [m/rad] in the base frame, orientation R, the pose task's "
    "6-row frame Jacobian J_pose = [J_v; J_omega] (world-aligned), and with --u the "
    "kinematic regressor Y(theta, u) (J(theta, a) u = Y(theta, u) a). ROBOT is a name or "
    "a URDF file (with --frame).",
)
def _run_kinematics(args: argparse.Namespace) -> int:
    import numpy as np

    from rr_toolkit.core._validation import parse_float_list
    from rr_toolkit.model.robot import load_robot_spec

    spec = robot_from_args(args)
    robot = load_robot_spec(spec if spec is not None else args.robot)
    theta = robot.check_theta(parse_float_list(args.theta, "--theta"))
    if _is_set_name(args.params):
        params = robot.parameter_set(args.params)
    else:
        params = robot.check_parameters(parse_float_list(args.params, "--params"))
    out: dict[str, object] = {
        "robot": robot.name,
        "frame": robot.frame,
        "theta": theta.tolist(),
        "params": dict(zip(robot.parameter_names, params.tolist(), strict=True)),
        "x": robot.position(theta, params).tolist(),
        "J": robot.jacobian(theta, params).tolist(),
        "R": robot.rotation(theta, params).tolist(),
        "J_pose": robot.frame_jacobian(theta, params).tolist(),
    }
    if args.u is not None:
        u = robot.check_velocity(parse_float_list(args.u, "--u"))
        out["u"] = u.tolist()
        out["Y"] = robot.regressor(theta, u).tolist()
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            out["Y_a"] = (robot.regressor(theta, u) @ params).tolist()
    _refuse_non_finite(out, ("x", "J", "R", "J_pose", "Y", "Y_a"))
    _print_json(out)
    return 0


def _refuse_non_finite(out: dict[str, object], keys: Sequence[str]) -> None:
    """Refuse a result that overflowed (``--params 1e308,...``): name the entries affected."""
    import numpy as np

    bad = [key for key in keys if key in out and not np.isfinite(np.asarray(out[key])).all()]
    if bad:
        raise InvalidInputError(
            f"the kinematics overflow for these --theta/--params/--u: {', '.join(bad)} not "
            "finite; give values of a physical size (lengths in metres)"
        )


# ----------------------------------------------------------------------------------- solvers
def _solver_rows() -> list[dict[str, Any]]:
    from rr_toolkit.qp.solver import known_solvers

    return [dataclasses.asdict(info) for info in known_solvers()]


@_listing(
    "solvers",
    _solver_rows,
    help="list every known solver: available or not, with the install command",
    description="List the solvers registered in the entry-point group rr_toolkit.solvers "
    "(built-ins and plugins alike): whether the backend is installed, and if not, the "
    "pip command that installs it.",
)
def _solver_table(infos: list[dict[str, Any]]) -> None:
    width = max(len(info["name"]) for info in infos)
    for info in infos:
        state = "available" if info["available"] else f"unavailable ({info['install']})"
        say(f"{info['name']:{width}}  {state:40}  {info['description']}")


# ------------------------------------------------------------------------------ trajectories
def _trajectory_rows() -> dict[str, dict[str, str]]:
    from rr_toolkit.loop.trajectories import trajectory_kinds

    return trajectory_kinds()


@_listing(
    "trajectories",
    _trajectory_rows,
    help="list the trajectory kinds a scenario's [trajectory] table can name, with keys",
    description="List every registered trajectory kind (rr_toolkit.loop.trajectories."
    "register_trajectory) with the keys its [trajectory] table takes: type, meaning, unit "
    'and default. A scenario file names one with kind = "...".',
)
def _trajectory_table(kinds: dict[str, dict[str, str]]) -> None:
    for kind, keys in kinds.items():
        say(kind)
        for name, doc in keys.items():
            say(f"  {name:12} {doc}")


# ---------------------------------------------------------------------------------- simulate
def _parameter_spec(text: str | None, flag: str) -> str | list[float] | None:
    if text is None:
        return None
    if _is_set_name(text):
        return text
    from rr_toolkit.core._validation import parse_float_list

    return parse_float_list(text, flag).tolist()


def _speed_limit(text: str) -> float | None:
    """``--speed-limit``: ``urdf`` (None: the robot's URDF limits) or a number [rad/s]."""
    if text.strip().lower() == "urdf":
        return None
    try:
        return float(text)  # a non-finite or non-positive value: the Scenario's check says so
    except ValueError:
        raise RRToolkitError(
            f"--speed-limit takes a number [rad/s] or 'urdf', got {text!r}"
        ) from None


def _alpha(text: str | None) -> float | str | None:
    """``--alpha``: a number [1/s], ``off`` or ``auto`` (``None``: the scenario's)."""
    if text is None or text.strip().lower() in ("off", "auto"):
        return None if text is None else text.strip().lower()
    try:
        return float(text)  # a non-positive value: the Scenario's check says so
    except ValueError:
        raise InvalidInputError(
            f"--alpha takes a number [1/s], 'off' or 'auto', got {text!r}"
        ) from None


def _simulate_description() -> str:
    """``rr-toolkit simulate --help``'s text (it quotes the simulator's divergence limits)."""
    from rr_toolkit.loop.simulator import A_HAT_DRIFT_FACTOR, THETA_LIMIT_RAD, U_LIMIT_FACTOR

    return (
        "Closed loop of the chapter: position loop (2.6), redundancy resolution "
        "(2.10) by SOLVER, adaptation (2.9), the TRUE robot as plant. Writes the per-cycle CSV "
        "(--out) and prints a JSON summary: convergence_time_s (first time after which ||e|| "
        "stays below 1 mm), error RMS/max over the last half, per-axis peaks after the "
        "transient, max |u|, time outside Omega, fallback count, final a_hat, median/p95 "
        "whole-step time; a pose task (--task pose, m = 6) adds the orientation error, a robot "
        "with angle limits the time at a limit. --robot takes a name or any URDF file "
        "(with --frame). Every scenario value can be overridden here or in a TOML file. "
        "Exit 1 if the run diverged (u, theta or a_hat non-finite or beyond the sane range: "
        f"|a_hat - a_nominal| > {A_HAT_DRIFT_FACTOR:g} max(|a_nominal|, 0.1 m), |theta| > "
        f"{THETA_LIMIT_RAD:g} rad, |u| > {U_LIMIT_FACTOR:g} x max(largest speed bound, 1 rad/s); "
        "the summary says "
        "where) or if every cycle fell back; exit 2 on bad input, before the run."
    )


def _simulate_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``'s flags: scenario, robot, task, perturbation; then the groups below."""
    add_scenario_arguments(p)
    p.add_argument(
        "--task",
        help="position (m = 3, default) or pose: position and orientation (m = 6, n >= 6)",
    )
    p.add_argument("--k-o", type=float, help="orientation gain k_o [1/s] of the pose task")
    p.add_argument(
        "--perturb",
        type=float,
        metavar="SIGMA",
        help="std [m] of the seeded perturbation of the plant's joint placements (default "
        "0.01 on robots whose true parameters equal the nominal ones, i.e. all but jaco2; "
        "0 for none)",
    )
    p.add_argument("--perturb-seed", type=int, help="seed of that perturbation (default 0)")
    _simulate_controller_arguments(p)
    _simulate_plant_arguments(p)
    _simulate_run_arguments(p)


def _simulate_controller_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``: the solver, the controller, the adaptation law."""
    p.add_argument("--solver", default="rnn", help="solver name (rr-toolkit solvers); default rnn")
    _repeatable(p, "--setting", "solver setting, repeatable (e.g. --setting integrator=rk4)")
    p.add_argument("--dt", type=float, help="control period [s] (default 0.001)")
    p.add_argument("--duration", type=float, help="simulated time [s] (default 20)")
    p.add_argument("--no-adapt", action="store_true", help="switch the adaptation law (2.9) off")
    p.add_argument(
        "--adaptation",
        metavar="NAME",
        help="adaptation law: chapter ((2.9), default), feasible-only, dead-zone, sigma, "
        "projection, off (equations: rr_toolkit.loop.adaptation)",
    )
    _repeatable(
        p,
        "--adaptation-setting",
        "adaptation-law setting, repeatable (e.g. --adaptation-setting threshold_m=0.002)",
    )
    p.add_argument("--epsilon", type=float, help="RNN time constant epsilon [s] (default 0.008)")
    p.add_argument("--k", type=float, help="position-loop gain k [1/s] (default 8)")
    p.add_argument("--rho", type=float, help="finite-time exponent rho (default 1 = (2.6))")
    p.add_argument("--gamma", type=float, help="adaptation gain, Gamma = gamma I (default 0.5)")
    p.add_argument(
        "--speed-limit",
        help="speed box: +-VALUE [rad/s], or 'urdf' for the robot's URDF limits (default 2, "
        "the chapter's)",
    )
    p.add_argument(
        "--alpha",
        help="angle-limit gain alpha [1/s] of (2.10c), 'off', or 'auto' (default: 10 on robots "
        "whose URDF has angle limits, off on the others)",
    )
    p.add_argument(
        "--fallback",
        help="fallback policy for unsolved cycles: least_squares (default), box_least_squares, "
        "task_scaling, zero",
    )
    p.add_argument(
        "--baselines-behind-fallback",
        action="store_true",
        help="put the JMPI/DLS baselines behind the fallback policy too (default: they apply "
        "their own clipped answer every cycle, as published)",
    )
    p.add_argument(
        "--outside-omega",
        choices=("clip", "fallback"),
        help="a usable answer outside Omega is clipped onto it and counted (clip, default) or "
        "replaced by the fallback (fallback)",
    )


def _simulate_plant_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``: â(0), the plant and its parameters."""
    p.add_argument("--a-hat0", help="initial estimate: set name (nominal, true, ...) or values")
    p.add_argument("--plant-params", help="plant parameters: set name or values (default true)")
    p.add_argument(
        "--plant",
        choices=("kinematic", "dynamic", "mujoco"),
        help="kinematic (default, the chapter's theta <- theta + u dt), dynamic (the true "
        "arm's rigid-body dynamics at 10 kHz under a computed-torque joint servo, URDF torque "
        "limits) or mujoco (the same arm simulated by MuJoCo); see rr_toolkit.loop.plant",
    )
    _repeatable(
        p,
        "--plant-setting",
        "dynamic-plant setting, repeatable (inner_rate_hz, integrator=euler|rk4, "
        "bandwidth_hz, gravity=estimated|true|none, torque_limits=urdf|none, ...)",
    )
    p.add_argument(
        "--delay-periods",
        type=int,
        help="dynamic plant: u reaches the joints this many control periods late (default 0)",
    )


def _simulate_run_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``: θ(0), measurement noise, outputs."""
    p.add_argument("--theta0", help="initial joint angles [rad], comma-separated")
    p.add_argument("--noise", type=float, help="measurement noise std on x [m] (default 0)")
    p.add_argument("--seed", type=int, help="seed of the measurement noise (default 0)")
    p.add_argument(
        "--accuracy", action="store_true", help="also log ||u - u*|| against the exact solver"
    )
    p.add_argument("--out", type=output_file, help="write the per-cycle CSV here")
    p.add_argument(
        "--plot",
        type=output_file,
        help="write the chapter-style figure here (.png, .pdf, .svg: any matplotlib format)",
    )
    p.add_argument(
        "--animate",
        type=output_file,
        metavar="PATH",
        help="write a self-contained 3-D animation of the run here (.html, opens offline; "
        "needs rr-toolkit[viz])",
    )


def output_file(text: str) -> Path:
    """An output file option's value: a path not ending in ``/`` (``Path`` would drop it).

    ``--out results/`` names a folder; taking it as the file ``results`` would surprise.
    """
    if text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"{text!r} ends with '/', a folder; give a file name")
    return Path(text)


#: The LaTeX programs matplotlib's PGF backend can measure text with (``pgf.texsystem``).
TEX_SYSTEMS = ("xelatex", "lualatex", "pdflatex")


def _plot_target(path: Path) -> Path:
    """``--plot``: checked before the run (matplotlib installed, a known extension).

    The formats every supported matplotlib writes are known without importing it (0.3 s,
    which the figure process pays beside the run); another suffix asks the installed one.
    """
    from rr_toolkit.viz.plotting import FIGURE_SUFFIXES

    if importlib.util.find_spec("matplotlib") is None:
        raise InvalidInputError("--plot needs matplotlib: pip install 'rr-toolkit[plot]'")
    suffixes: Sequence[str] = FIGURE_SUFFIXES
    if path.suffix.lower() not in FIGURE_SUFFIXES:
        from matplotlib.backend_bases import FigureCanvasBase

        suffixes = [f".{ext}" for ext in FigureCanvasBase.get_supported_filetypes()]
    checked = check_output_file(path, what="--plot", suffixes=suffixes)
    if path.suffix.lower() == ".pgf" and not any(shutil.which(tex) for tex in TEX_SYSTEMS):
        raise InvalidInputError(
            f"--plot {path}: matplotlib writes .pgf through LaTeX, and none of "
            f"{', '.join(TEX_SYSTEMS)} is on PATH; write .pdf or .svg instead"
        )
    return checked


def _figure_inputs(
    args: argparse.Namespace, scenario: Any, cycles: int, figure: Any
) -> tuple[Any, str]:
    """``--plot``'s robot and title, before the run; the figure process is told its frame."""
    robot, title = scenario.build_robot(), f"{scenario.name} - {args.solver}"
    if figure is not None:
        from rr_toolkit.loop.controller import TASK_DIMENSIONS
        from rr_toolkit.viz.plotting import _planned_frame

        m = TASK_DIMENSIONS[scenario.task]
        frame = _planned_frame(robot, m, cycles, scenario.dt_s, title)
        if frame is not None:
            figure.prepare(frame)
    return robot, title


def _simulate_outputs(
    args: argparse.Namespace,
    run: tuple[Any, dict[str, Any]],
    out: Path | None,
    plot: Path | None,
    drawing: tuple[Any, str],
    figure: Any,
) -> None:
    """``--out`` and ``--plot``: the figure process (if any) draws while the CSV is written.

    ``drawing`` is :func:`_figure_inputs`'s robot and title (unused without ``--plot``).
    """
    log, summary = run
    target = plot if plot is not None and log.cycles > 0 else None
    with contextlib.ExitStack() as stack:
        if target is not None:
            tmp = stack.enter_context(atomic_path(target, what="--plot"))
            robot, title = drawing
            if figure is not None:
                figure.submit(log, robot, tmp, title)
        if out is not None:
            log.write_csv(out)
            summary["csv"] = str(args.out)
        if target is not None and figure is not None:
            figure.wait()
        elif target is not None:
            from rr_toolkit.viz.plotting import plot_run

            plot_run(log, robot, tmp, title)
    if target is not None:
        summary["plot"] = str(args.plot)
    elif plot is not None:
        print("rr-toolkit simulate: no cycle to plot; --plot not written", file=sys.stderr)


def _scenario_from_args(args: argparse.Namespace) -> Any:
    from rr_toolkit.core._validation import parse_float_list
    from rr_toolkit.loop.scenarios import load_scenario

    scenario = load_scenario(args.scenario).with_overrides(
        robot=robot_from_args(args),
        task=args.task,
        k_o=args.k_o,
        perturb_sigma_m=args.perturb,
        perturb_seed=args.perturb_seed,
        dt_s=args.dt,
        duration_s=args.duration,
        epsilon_s=args.epsilon,
        k=args.k,
        rho=args.rho,
        gamma=args.gamma,
        alpha=_alpha(args.alpha),
        fallback=args.fallback,
        a_hat0=_parameter_spec(args.a_hat0, "--a-hat0"),
        plant_params=_parameter_spec(args.plant_params, "--plant-params"),
        theta0_rad=None
        if args.theta0 is None
        else parse_float_list(args.theta0, "--theta0").tolist(),
        noise_std_m=args.noise,
        seed=args.seed,
        adapt=False if args.no_adapt else None,
    )
    if args.speed_limit is not None:
        scenario = dataclasses.replace(scenario, speed_limit_rad_s=_speed_limit(args.speed_limit))
    plant_settings = dict(scenario.plant_settings)
    plant_settings.update(_plant_setting(text) for text in args.plant_setting)
    if args.delay_periods is not None:
        plant_settings["delay_periods"] = args.delay_periods
    scenario = scenario.with_overrides(
        plant=args.plant,
        plant_settings=plant_settings or None,
        fallback_for_baselines=True if args.baselines_behind_fallback else None,
        adaptation=args.adaptation,
        adaptation_settings=dict(parse_setting(t) for t in args.adaptation_setting) or None,
        outside_omega=args.outside_omega,
    )
    if scenario.plant_settings and scenario.plant == "kinematic":
        raise InvalidInputError("--plant-setting and --delay-periods need --plant dynamic")
    scenario.check()
    return scenario


#: Dynamic-plant settings whose values are names (kept as text: ``gravity=true`` names the model).
_PLANT_CHOICE_SETTINGS = ("gravity", "integrator", "torque_limits")


def _plant_setting(text: str) -> tuple[str, Any]:
    """``--plant-setting KEY=VALUE``: numbers parsed, the choice settings kept as names."""
    key, value = parse_setting(text)
    if key in _PLANT_CHOICE_SETTINGS:
        return key, text.partition("=")[2].strip()
    return key, value


def _failure(summary: dict[str, Any]) -> str:
    """Why a finished run counts as failed (exit 1), or ``""``."""
    if summary.get("diverged"):
        return f"the run diverged ({summary.get('diverged_reason', 'non-finite state')})"
    cycles = summary.get("cycles", 0)
    if cycles and summary.get("fallback_count", 0) >= cycles:
        hint = summary.get("failure_hint", "")  # the likely cause and what to try
        return f"the solver solved none of the {cycles} cycles: every cycle fell back{hint}"
    return ""


@_command(
    "simulate",
    _simulate_arguments,
    help="run one closed-loop scenario with one solver: per-cycle CSV + JSON summary",
    description=_simulate_description,
)
def _run_simulate(args: argparse.Namespace) -> int:
    out = None if args.out is None else check_output_file(args.out, what="--out")
    plot = None if args.plot is None else _plot_target(args.plot)
    animate = (
        None
        if args.animate is None
        else check_output_file(args.animate, what="--animate", suffixes=(".html",))
    )
    outputs = [("--out", out), ("--plot", plot), ("--animate", animate)]
    refuse_collisions([], outputs)
    folders = existing_folders(outputs)
    from rr_toolkit.core.progress import terminal_progress
    from rr_toolkit.loop.run_inputs import scenario_inputs
    from rr_toolkit.loop.scenarios import run_scenario

    figure = None
    if plot is not None:  # started (or taken from main) before the run: it imports meanwhile
        from rr_toolkit.viz.figure_process import RunFigureProcess

        figure = RunFigureProcess.start()
    with figure or contextlib.nullcontext():
        scenario = _scenario_from_args(args)
        refuse_collisions(scenario_inputs(scenario, args.scenario), outputs)
        settings = dict(parse_setting(text) for text in args.setting)
        cycles = max(1, round(scenario.duration_s / scenario.dt_s))
        drawing = _figure_inputs(args, scenario, cycles, figure) if plot is not None else (None, "")
        with terminal_progress(cycles, f"{scenario.name} / {args.solver}") as progress:
            log, summary = run_scenario(
                scenario, args.solver, settings, record_accuracy=args.accuracy, progress=progress
            )
        refuse_vanished(folders)
        _simulate_outputs(args, (log, summary), out, plot, drawing, figure)
    if animate is not None and log.cycles:
        from rr_toolkit.viz.animation import mesh_source, write_animation

        write_animation(
            log,
            scenario.build_robot(),
            animate,
            title=f"{scenario.name} - {args.solver}",
            **mesh_source(scenario.robot),  # a robot by path: its URDF's meshes
        )
        summary["animation"] = str(args.animate)
    _print_json(summary, indent=1)
    failure = _failure(summary)
    if failure:
        print(f"rr-toolkit simulate: {failure} (exit 1)", file=sys.stderr)
        return 1
    return 0


# --------------------------------------------------------------------------------- reproduce
@verb
def _reproduce(sub: argparse._SubParsersAction) -> None:
    sub.add_parser(
        "reproduce",
        add_help=False,
        help="the main job: the chapter's three scenarios for every solver -> CSV, figures "
        "(its flags: rr-toolkit reproduce --help)",
        description="Same as 'python -m rr_toolkit.studies.reproduce_chapter ARGS': every "
        "argument after 'reproduce' is handed to that study unchanged.",
    )


def _run_reproduce(argv: Sequence[str]) -> int:
    """``rr-toolkit reproduce ARGS``: ``reproduce_chapter.main(ARGS)``, ARGS unchanged."""
    from rr_toolkit.studies import reproduce_chapter

    return reproduce_chapter.main(list(argv))


# -------------------------------------------------------------------------------- export-qps
@verb
def _export_qps(sub: argparse._SubParsersAction) -> None:
    from rr_toolkit.analysis.qp_export import add_export_parser

    add_export_parser(sub)


# ------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (every verb registered with :func:`verb`)."""
    codes = "; ".join(f"{code} {meaning}" for code, meaning in EXIT_CODES.items())
    parser = _Parser(
        prog="rr-toolkit",
        description="Velocity-level redundancy resolution under uncertain kinematics: robots, "
        "solvers, the chapter's closed loop, and studies. Run 'rr-toolkit VERB --help'.",
        epilog=f"Exit codes: {codes}.",
    )
    parser.add_argument("--version", action="version", version=f"rr-toolkit {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=_Parser)
    for register in _VERBS:
        register(sub)
    return parser


#: A value that starts like a negative number (``-0.5,0,1``, ``-1e9``, ``-inf``).
_NEGATIVE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _one_value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Option strings (of the parser and its sub-parsers) that take exactly one value."""
    options: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                options |= _one_value_options(child)
        elif action.option_strings and action.nargs is None:
            options.update(action.option_strings)
    return options


def _join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--theta -0.5,0,1.5`` -> ``--theta=-0.5,0,1.5`` (argparse alone rejects the first)."""
    options = _one_value_options(parser)
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token in options and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
        else:
            out.append(token)
            i += 1
    return out


def parse_command_line(argv: Sequence[str]) -> argparse.Namespace:
    """The parsed arguments of every verb but ``reproduce`` (negative number values joined)."""
    parser = build_parser()
    return parser.parse_args(_join_negative_values(parser, list(argv)))


class _StdoutError(Exception):
    """stdout could not take the verb's output (a full device, an I/O error)."""


def _emit(text: str) -> None:
    """Write the verb's output to stdout in one go; a failure is :class:`_StdoutError`.

    A reader that left (``BrokenPipeError``) is not a failure: :func:`main` exits 141.
    """
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise _StdoutError(exc.strerror or str(exc)) from None


def _dispatch(argv: list[str]) -> int:
    """Run the verb: its stdout is held until it is done (nothing printed on an error).

    Errors: bad input exits 2 (:class:`RRToolkitError`), an output that could not be written
    (:class:`OutputWriteError`, another :class:`OSError`) exits :data:`EXIT_OUTPUT_FAILED`.
    """
    if argv[:1] == ["reproduce"]:
        return _run_reproduce(argv[1:])
    held = io.StringIO()
    try:  # --help and --version too: argparse itself ignores a failed write to stdout
        with contextlib.redirect_stdout(held):
            args = parse_command_line(argv)
    except SystemExit:
        _emit(held.getvalue())
        raise
    handler: Handler = args.handler
    output = io.StringIO()
    HELD_OUTPUT.append(output)
    try:  # stray prints (a plugin's, a library's) go to stderr: stdout is the verb's alone
        with contextlib.redirect_stdout(sys.stderr):
            code = handler(args)
    except OutputWriteError as exc:
        print(f"rr-toolkit {args.verb}: error: {exc}", file=sys.stderr)
        return EXIT_OUTPUT_FAILED
    except RRToolkitError as exc:
        print(f"rr-toolkit {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # found while working (a folder removed, a device failing...)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"rr-toolkit {args.verb}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_OUTPUT_FAILED
    finally:
        HELD_OUTPUT.remove(output)
    _emit(output.getvalue())
    return code


#: OpenBLAS's thread-count variable: the command line sets it to 1 unless it is set already.
BLAS_THREADS = "OPENBLAS_NUM_THREADS"


def _one_blas_thread() -> None:
    """Run OpenBLAS on this thread only, unless :data:`BLAS_THREADS` says otherwise.

    The toolkit's matrices are a few dozen entries: OpenBLAS's worker threads (one per extra
    core, in numpy's and in scipy's copy of the library) never share the work, but wait for
    it spinning, 0.2 s of CPU in a 1 s ``simulate``, taken from the figure process's core.
    """
    os.environ.setdefault(BLAS_THREADS, "1")


def _draws_a_run(argv: Sequence[str]) -> bool:
    """Whether ``argv`` looks like ``simulate ... --plot FILE`` (a guess, made before parsing)."""
    return argv[:1] == ["simulate"] and any(
        token == "--plot" or token.startswith("--plot=") for token in argv
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rr-toolkit`` console script; returns the exit code (EXIT_CODES).

    ``simulate --plot`` starts its figure process first of all, before the parser's imports
    (:func:`rr_toolkit.viz.figure_process.started_ahead`); it is ended if the guess was wrong.
    """
    if argv is None:  # this process's own command line, before numpy is imported
        _one_blas_thread()
    args = list(sys.argv[1:] if argv is None else argv)
    code, refusal = _environment_refusal()
    if refusal:
        print(f"rr-toolkit: error: {refusal}", file=sys.stderr)
        return code
    try:
        from rr_toolkit.viz.figure_process import started_ahead

        with started_ahead(_draws_a_run(args)):
            code = _dispatch(args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except KeyboardInterrupt:
        print("rr-toolkit: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader left (``| head``): send the rest of stdout nowhere, as a killed process.
        _stdout_to_devnull()
        return 128 + signal.SIGPIPE  # 141, what a process killed by SIGPIPE reports
    except _StdoutError as exc:
        _stdout_to_devnull()
        print(f"rr-toolkit: error: cannot write to stdout ({exc})", file=sys.stderr)
        return EXIT_OUTPUT_FAILED


def _environment_refusal() -> tuple[int, str]:
    """Why the command cannot start here, with its exit code, or ``(0, "")``.

    With stdout closed (``>&-``) the output would be lost, and the next file opened would take
    descriptor 1 and receive it: refused before any work (74).  A current folder that was
    removed makes every relative path meaningless (2).
    """
    if sys.stdout is None:
        message = "stdout is closed (>&-): the output would be lost; redirect it to a file instead"
        return EXIT_OUTPUT_FAILED, message
    try:
        os.getcwd()
    except FileNotFoundError:
        return 2, "the current folder was removed; cd to an existing folder and run again"
    return 0, ""


def _stdout_to_devnull() -> None:
    """Point stdout at /dev/null: what is still buffered goes nowhere at interpreter exit."""
    try:
        fileno = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fileno)
    os.close(devnull)


if __name__ == "__main__":
    raise SystemExit(main())
