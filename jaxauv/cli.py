"""The ``jaxauv`` command line: ``jaxauv simulate SCENARIO --out DIR`` and plugged-in commands.

``jaxauv simulate`` runs one scenario file (SPEC §9), or a shipped scenario given by name
(``jaxauv scenarios`` lists them), and writes, into ``DIR``:

- ``trajectory.npz``: the ``Trajectory`` fields ``t, state, s, error, tau, gains`` and
  ``status_diverged``, ``status_first_bad``;
- ``metrics.json``: MSE [m²], MAE [m], max error [m], divergence, compile and run times [s],
  final speeds and their mean over the last 10 % of the run;
- ``path_3d.png path_xy.png errors.png control_inputs.png speeds.png gains.png``.

Adding a subcommand
-------------------
The parser is built here; every other subcommand registers itself. A command module
defines ``register``, which adds one parser to argparse's subparsers and sets ``func`` to a
function ``(args: argparse.Namespace) -> int`` (the exit code)::

    def register(subparsers):
        p = subparsers.add_parser("reproduce", help="rerun the paper's Tables 7 and 8")
        p.add_argument("--out", required=True, help="output directory")
        p.set_defaults(func=run_command)

    def run_command(args) -> int:
        scenario = jaxauv.cli.load_scenario_file(args.scenario)  # one-line errors, exit 2
        ...
        return 0

``register`` is looked up in two places:

- the built-in command modules ``BUILTIN_COMMAND_MODULES`` (``jaxauv.reproduce``,
  ``jaxauv.monte_carlo``); one that does not exist yet is skipped, but any other import error
  in it is raised, so a broken module is never silently missing;
- every entry point of the group ``jaxauv.commands``, each naming a ``register`` function.
  This is how a package that depends on jaxauv (``optimize``'s ``tune``) adds a command
  without jaxauv importing it. In its ``pyproject.toml``::

      [project.entry-points."jaxauv.commands"]
      tune = "optimize.cli:register"

  An entry point that fails to load or register is reported on stderr as a one-line warning
  and left out, so a broken third-party plugin cannot disable ``jaxauv simulate``.

A command reports a user's mistake (a missing or bad file, a bad option) by raising
``CommandError``: ``main`` prints ``jaxauv <command>: error: <message>`` on one line of stderr
and exits with status 2, without a traceback. Other exceptions are bugs and propagate.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import math
import pathlib
import sys
import tempfile
import time
from collections.abc import Sequence

import jax
import numpy as np

PROG = "jaxauv"
BUILTIN_COMMAND_MODULES = ("jaxauv.monte_carlo",)
ENTRY_POINT_GROUP = "jaxauv.commands"
USAGE_ERROR = 2  # argparse's exit status for a usage error; used for every user mistake

FIGURES = ("path_3d", "path_xy", "errors", "control_inputs", "speeds", "gains")
TRAJECTORY_FIELDS = ("t", "state", "s", "error", "tau", "gains")
SPEED_NAMES = ("u", "v", "w", "q", "r", "U")
# Fraction of the (valid part of the) run over which metrics.json averages the speeds: the
# settled values that SPEC §8 compares with the paper's §4.2.
SETTLED_FRACTION = 0.1
SCENARIO_HELP = "scenario file, or the name of a shipped scenario (listed by `jaxauv scenarios`)"
OUTPUT_ERROR = 1  # the exit status when an output cannot be written (full disk, permissions)


class CommandError(Exception):
    """A user's mistake (missing or bad file, bad option): one line on stderr, exit status 2."""


def start_outputs(path: str | pathlib.Path, command: str, settings: dict):
    """``jaxauv.outputs.RunOutputs`` for ``path``, made before anything runs: the directory is
    created and checked, a half-done commit of a killed run finished and stale temporaries
    deleted.

    Raises:
        CommandError: the directory cannot be written, or holds another command's run.
    """
    from jaxauv import outputs

    try:
        return outputs.RunOutputs(path, command, settings)
    except OSError as err:  # OutputError (cannot write) or FileExistsError (another command's)
        raise CommandError(err.strerror or str(err)) from None


class OutputFailure(CommandError):
    """An output could not be written (full disk, permissions): one line, exit status 1."""

    exit_status = OUTPUT_ERROR


def output_failure(err: OSError, out) -> OutputFailure:
    """The one-line error of a failed write of a run's outputs into ``out``."""
    return OutputFailure(f"{err.strerror or err}; {out} keeps the outputs of its earlier run")


def _one_line(message: str) -> str:
    """A possibly multi-line message (a list of problems) joined onto one line."""
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    if len(lines) <= 1:
        return lines[0] if lines else ""
    return lines[0] + " " + "; ".join(line.removeprefix("- ") for line in lines[1:])


# ----------------------------------------------------------------------------- helpers


def load_config_file(path: str | pathlib.Path, duration: float | None = None) -> dict:
    """The checked configuration of a scenario file, optionally with its duration replaced.

    Raises:
        CommandError: the file is missing, unreadable or invalid, or ``duration`` is.
    """
    from jaxauv.scenario_file import load_config, validate

    try:
        config = load_config(path)
        if duration is not None:
            config["duration"] = duration
            config = validate(config, source=f"{path} with --duration {duration!r}")
    except FileNotFoundError as err:  # the message lists the shipped scenarios
        raise CommandError(f"scenario file not found: {_one_line(str(err))}") from None
    except ValueError as err:  # tomllib.TOMLDecodeError is a ValueError too
        raise CommandError(_one_line(str(err))) from None
    except OSError as err:
        raise CommandError(f"cannot read scenario file {path}: {err.strerror or err}") from None
    return config


def load_scenario_file(path: str | pathlib.Path, duration: float | None = None):
    """``Scenario`` of a scenario file (SPEC §9), optionally with its duration replaced.

    Raises:
        CommandError: as :func:`load_config_file`.
    """
    from jaxauv.scenario import build_scenario

    return build_scenario(load_config_file(path, duration))


def prepare_output_dir(path: str | pathlib.Path) -> pathlib.Path:
    """Create ``path`` (and parents) and check that it can be written, before anything runs.

    Raises:
        CommandError: it cannot be created or written.
    """
    out = pathlib.Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".jaxauv-write-check-"):
            pass
    except OSError as err:
        reason = err.strerror or str(err)
        raise CommandError(f"cannot write to output directory {out}: {reason}") from None
    return out


def _finite_or_none(x) -> float | None:
    """JSON has no NaN: an undefined number (a diverged run's MSE) is written as null."""
    x = float(x)
    return x if math.isfinite(x) else None


def run_metrics(scenario, trajectory, compile_time: float, run_time: float) -> dict:
    """The content of ``metrics.json`` for one run.

    ``mse`` [m²], ``mae`` [m] are ``jaxauv.metrics.mse/mae``; they and ``max_error`` [m] are
    null for a diverged run. Speeds [m/s, rad/s] are taken over the valid samples only: the
    final one and the mean over the last ``SETTLED_FRACTION`` of them.
    """
    from jaxauv import metrics

    T = float(scenario.control_period)
    n = int(trajectory.t.shape[0])
    diverged = bool(trajectory.status.diverged)
    first_bad = int(trajectory.status.first_bad)
    with np.errstate(over="ignore", invalid="ignore"):
        error_norm = np.linalg.norm(np.asarray(trajectory.error), axis=-1)
        squared = np.sum(np.asarray(trajectory.error, dtype=float) ** 2, axis=-1)
    if not diverged and not np.all(np.isfinite(squared)):
        # The state stayed finite but the error overflowed (a start at 1e300 m, say): the
        # metrics are undefined, so the run counts as diverged from that sample.
        diverged, first_bad = True, int(np.argmin(np.isfinite(squared)))
    n_valid = min(max(first_bad, 1), n) if diverged else n

    state = np.asarray(trajectory.state)[:n_valid]
    velocity = np.concatenate(
        [state[:, 5:10], np.linalg.norm(state[:, 5:8], axis=-1, keepdims=True)], axis=-1
    )
    settled = velocity[-max(1, math.ceil(SETTLED_FRACTION * n_valid)) :]
    with np.errstate(over="ignore", invalid="ignore"):
        mse, mae = metrics.mse(trajectory), metrics.mae(trajectory)
    return {
        "name": scenario.name,
        "duration": n * T,
        "control_period": T,
        "n_samples": n,
        "mse": None if diverged else _finite_or_none(mse),
        "mae": None if diverged else _finite_or_none(mae),
        "max_error": None if diverged else _finite_or_none(error_norm.max()),
        "diverged": diverged,
        "first_bad_sample": first_bad if diverged else None,
        "first_bad_time": first_bad * T if diverged else None,
        "compile_time": compile_time,
        "run_time": run_time,
        "final_speeds": dict(zip(SPEED_NAMES, map(_finite_or_none, velocity[-1]), strict=True)),
        "mean_speeds_last_10_percent": dict(
            zip(SPEED_NAMES, map(_finite_or_none, settled.mean(axis=0)), strict=True)
        ),
        "units": {
            "mse": "m^2", "mae": "m", "max_error": "m", "duration": "s", "control_period": "s",
            "first_bad_time": "s", "compile_time": "s", "run_time": "s",
            "speeds": "u, v, w, U in m/s; q, r in rad/s",
        },
    }


def timed_simulate(scenario, log=None):
    """``(trajectory, compile_time, run_time)`` [s] of ``jaxauv.simulate(scenario)``.

    Compiles ahead of time so that the two are measured apart; the program is the one
    ``simulate`` itself would run. ``log`` (as :func:`_stderr_log`'s) is told each time.
    """
    from jaxauv.closed_loop import simulate

    start = time.perf_counter()
    compiled = simulate.lower(scenario).compile()
    compiled_at = time.perf_counter()
    if log is not None:
        log(f" compiled in {compiled_at - start:.1f} s; running ...", prefix=False, end="")
    trajectory = jax.block_until_ready(compiled(scenario))
    done = time.perf_counter()
    if log is not None:
        log(f" {done - compiled_at:.2f} s", prefix=False)
    return jax.tree_util.tree_map(np.asarray, trajectory), compiled_at - start, done - compiled_at


def write_figures(out, scenario, runs) -> list[pathlib.Path]:
    """The six standard figures of ``runs`` (``(label, trajectory)`` pairs) into ``out``, a
    directory or a ``jaxauv.outputs.RunOutputs``; each file written atomically."""
    from jaxauv import outputs, plots

    windows = plots.disturbance_windows(scenario)
    figures = {
        "path_3d": lambda: plots.path_3d(runs, scenario.path),
        "path_xy": lambda: plots.path_xy(runs, scenario.path),
        "errors": lambda: plots.errors(runs, windows),
        "control_inputs": lambda: plots.control_inputs(runs, windows),
        "speeds": lambda: plots.speeds(runs, windows),
        "gains": lambda: plots.gains(runs, windows),
    }
    paths = []
    for name in FIGURES:
        fig = figures[name]()
        if isinstance(out, outputs.RunOutputs):
            paths.append(out.save_figure(fig, f"{name}.png", plots.DPI))
        else:
            paths.append(outputs.save_figure(fig, pathlib.Path(out) / f"{name}.png", plots.DPI))
    return paths


# ----------------------------------------------------------------------------- simulate


def simulate_command(args: argparse.Namespace) -> int:
    """``jaxauv simulate``: run one scenario file, write trajectory, metrics and figures."""
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CommandError(f"--duration is {args.duration!r}; expected a number of seconds > 0")
    scenario = load_scenario_file(args.scenario, args.duration)
    out = pathlib.Path(args.out)
    settings = {"scenario": str(args.scenario), "duration": args.duration, "name": scenario.name}
    with start_outputs(out, "simulate", settings) as run:
        log = _stderr_log("simulate")
        log(f"compiling {scenario.name} ({scenario.n_samples} samples) ...", end="")
        trajectory, compile_time, run_time = timed_simulate(scenario, log)
        summary = run_metrics(scenario, trajectory, compile_time, run_time)
        try:
            run.savez(
                "trajectory.npz",
                **{name: getattr(trajectory, name) for name in TRAJECTORY_FIELDS},
                status_diverged=np.asarray(summary["diverged"]),
                status_first_bad=np.asarray(
                    summary["first_bad_sample"] if summary["diverged"] else -1
                ),
            )
            run.write_json("metrics.json", summary)
            log(f"writing {len(FIGURES)} figures ...", end="")
            start = time.perf_counter()
            write_figures(run, scenario, [(scenario.name, trajectory)])
            log(f" {time.perf_counter() - start:.1f} s", prefix=False)
            run.commit()
        except OSError as err:
            raise output_failure(err, out) from None

    print(_summary_text(summary, out))
    return 0


# Whether the last progress message on stderr left its line open (``end=""``), so that an
# error printed next starts a line of its own.
_open_line = False


def _stderr_log(command: str):
    """``log(message, end="\\n", prefix=True)``: progress of ``jaxauv <command>`` on stderr
    (stdout keeps the results)."""

    def log(message: str, end: str = "\n", prefix: bool = True) -> None:
        global _open_line
        head = f"{PROG} {command}: " if prefix else ""
        print(head + message, end=end, file=sys.stderr, flush=True)
        _open_line = not end.endswith("\n")

    return log


def _close_open_line() -> None:
    """End a progress line left open, so that what is printed next starts its own line."""
    global _open_line
    if _open_line:
        print(file=sys.stderr, flush=True)
        _open_line = False


def _summary_text(m: dict, out: pathlib.Path) -> str:
    lines = [f"{m['name']}: {m['n_samples']} samples of {m['control_period']:g} s "
             f"({m['duration']:g} s)"]
    if m["diverged"]:
        lines.append(f"  status: DIVERGED at sample {m['first_bad_sample']} "
                     f"(t = {m['first_bad_time']:.2f} s); MSE and MAE are undefined")
    else:
        lines.append(f"  MSE {m['mse']:.4f} m^2   MAE {m['mae']:.4f} m   "
                     f"max error {m['max_error']:.3f} m")
        lines.append("  status: ok")
    lines[-1] += f"   (compile {m['compile_time']:.1f} s, run {m['run_time']:.3f} s)"
    lines.append(f"  wrote trajectory.npz, metrics.json and {len(FIGURES)} figures to {out}")
    return "\n".join(lines)


def _register_simulate(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="run one scenario file and write its trajectory, metrics and figures",
        description="Run one scenario file (SPEC §9) and write trajectory.npz, metrics.json and "
        f"the figures {', '.join(f + '.png' for f in FIGURES)} into the output directory.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument(
        "--duration", type=float, metavar="D",
        help="run for D seconds instead of the file's duration",
    )
    p.set_defaults(func=simulate_command)


def scenarios_command(args: argparse.Namespace) -> int:
    """``jaxauv scenarios``: the shipped scenarios, one line each."""
    from jaxauv.shipped import shipped_descriptions

    described = shipped_descriptions()
    width = max(map(len, described))
    for name, description in described.items():
        print(f"{name:<{width}}  {description}".rstrip())
    return 0


def _register_scenarios(subparsers) -> None:
    p = subparsers.add_parser(
        "scenarios",
        help="list the shipped scenarios, which every command accepts by name",
        description="List the scenario files shipped with jaxauv. Every command that takes "
        "a scenario file also takes one of these names, from any directory.",
    )
    p.set_defaults(func=scenarios_command)


# ----------------------------------------------------------------------------- registry


def _register_builtin(subparsers, module_name: str) -> None:
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name == module_name:  # not written yet; a missing dependency inside it is a bug
            return
        raise
    module.register(subparsers)


def _register_entry_points(subparsers) -> None:
    for entry_point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            entry_point.load()(subparsers)
        except Exception as err:  # a broken plugin must not take the other commands down
            print(
                f"{PROG}: warning: command plugin {entry_point.name!r} ({entry_point.value}) "
                f"left out: {type(err).__name__}: {_one_line(str(err))}",
                file=sys.stderr,
            )


class _Parser(argparse.ArgumentParser):
    """argparse's parser with its usage errors on one line (``prog: error: message (see
    prog --help)``), exit status 2, like every other refusal; subcommands' parsers too."""

    def error(self, message: str):
        line = f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)"
        self.exit(USAGE_ERROR, line + "\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxauv`` parser with ``simulate``, the built-in command modules and plugins."""
    parser = _Parser(
        prog=PROG,
        description="Differentiable AUV 3D path-following simulator (Xiang, Yu, Zhang 2017).",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    _register_simulate(subparsers)
    _register_scenarios(subparsers)
    for module_name in BUILTIN_COMMAND_MODULES:
        _register_builtin(subparsers, module_name)
    _register_entry_points(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxauv`` command line; returns the exit status.

    Args:
        argv: the arguments after the program name; default ``sys.argv[1:]``.
    """
    # Before any JAX array exists: the paper's numbers need double precision.
    jax.config.update("jax_enable_x64", True)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help, or a usage error argparse already printed
        return exit_.code if isinstance(exit_.code, int) else USAGE_ERROR
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return USAGE_ERROR
    args.argv = list(sys.argv[1:] if argv is None else argv)  # e.g. to print a resume command
    from jaxauv.interrupts import exit_on_signal

    try:
        # From here a signal ends the command at once, whatever it is doing (a command that
        # knows more, such as tune naming its checkpoint, says so in a block of its own).
        with exit_on_signal(f"{PROG} {args.command}", lambda: "stopped"):
            return int(args.func(args))
    except CommandError as err:
        _close_open_line()
        print(f"{PROG} {args.command}: error: {_one_line(str(err))}", file=sys.stderr)
        return getattr(err, "exit_status", USAGE_ERROR)
    except KeyboardInterrupt:
        _close_open_line()
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # Run the imported module's main, not this __main__ copy: plugins raise jaxauv.cli's
    # CommandError, which a second copy of the class would not catch.
    from jaxauv.cli import main as _main

    raise SystemExit(_main())
