"""``jaxauv simulate SCENARIO --out DIR``: one run, its trajectory, metrics and figures.

Runs one scenario file, or a shipped scenario given by name (``jaxauv scenarios`` lists
them), and writes, into ``DIR``:

- ``trajectory.npz``: the ``Trajectory`` fields ``t, state, s, error, tau, gains`` and
  ``status_diverged``, ``status_first_bad``;
- ``metrics.json``: MSE [m²], MAE [m], max error [m], divergence, compile and run times [s],
  final speeds and their mean over the last 10 % of the run;
- ``path_3d.png path_xy.png errors.png control_inputs.png speeds.png gains.png``.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import time

import jax
import numpy as np

from jaxauv_cli.common import (
    SCENARIO_HELP,
    CommandError,
    finite_or_none,
    load_scenario_file,
    output_failure,
    start_outputs,
    write_json,
)
from jaxauv_cli.progress import stderr_log

FIGURES = ("path_3d", "path_xy", "errors", "control_inputs", "speeds", "gains")
TRAJECTORY_FIELDS = ("t", "state", "s", "error", "tau", "gains")
SPEED_NAMES = ("u", "v", "w", "q", "r", "U")
# Fraction of the (valid part of the) run over which metrics.json averages the speeds: the
# settled values compared with the paper's §4.2.
SETTLED_FRACTION = 0.1


def register(subparsers) -> None:
    """Add the ``simulate`` command to ``jaxauv``'s subparsers."""
    p = subparsers.add_parser(
        "simulate",
        help="run one scenario file and write its trajectory, metrics and figures",
        description="Run one scenario file and write trajectory.npz, metrics.json and "
        f"the figures {', '.join(f + '.png' for f in FIGURES)} into the output directory.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument(
        "--duration",
        type=float,
        metavar="D",
        help="run for D seconds instead of the file's duration",
    )
    p.set_defaults(func=simulate_command)


def simulate_command(args: argparse.Namespace) -> int:
    """``jaxauv simulate``: run one scenario file, write trajectory, metrics and figures."""
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CommandError(f"--duration is {args.duration!r}; expected a number of seconds > 0")
    scenario = load_scenario_file(args.scenario, args.duration)
    out = pathlib.Path(args.out)
    settings = {"scenario": str(args.scenario), "duration": args.duration, "name": scenario.name}
    with start_outputs(out, "simulate", settings) as run:
        log = stderr_log("simulate")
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
            write_json(run, "metrics.json", summary)
            log(f"writing {len(FIGURES)} figures ...", end="")
            start = time.perf_counter()
            write_figures(run, scenario, [(scenario.name, trajectory)])
            log(f" {time.perf_counter() - start:.1f} s", prefix=False)
            run.commit()
        except OSError as err:
            raise output_failure(err, out) from None

    print(_summary_text(summary, out))
    return 0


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
        "mse": None if diverged else finite_or_none(mse),
        "mae": None if diverged else finite_or_none(mae),
        "max_error": None if diverged else finite_or_none(error_norm.max()),
        "diverged": diverged,
        "first_bad_sample": first_bad if diverged else None,
        "first_bad_time": first_bad * T if diverged else None,
        "compile_time": compile_time,
        "run_time": run_time,
        "final_speeds": dict(zip(SPEED_NAMES, map(finite_or_none, velocity[-1]), strict=True)),
        "mean_speeds_last_10_percent": dict(
            zip(SPEED_NAMES, map(finite_or_none, settled.mean(axis=0)), strict=True)
        ),
        "units": {
            "mse": "m^2",
            "mae": "m",
            "max_error": "m",
            "duration": "s",
            "control_period": "s",
            "first_bad_time": "s",
            "compile_time": "s",
            "run_time": "s",
            "speeds": "u, v, w, U in m/s; q, r in rad/s",
        },
    }


def timed_simulate(scenario, log=None):
    """``(trajectory, compile_time, run_time)`` [s] of ``jaxauv.simulate(scenario)``.

    Compiles ahead of time so that the two are measured apart; the program is the one
    ``simulate`` itself would run. ``log`` (as :func:`jaxauv_cli.progress.stderr_log`'s) is
    told each time.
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
    from jaxauv import plots

    windows = plots.disturbance_windows(scenario)
    figures = {
        "path_3d": lambda: plots.path_3d(runs, scenario.path),
        "path_xy": lambda: plots.path_xy(runs, scenario.path),
        "errors": lambda: plots.errors(runs, windows),
        "control_inputs": lambda: plots.control_inputs(runs, windows),
        "speeds": lambda: plots.speeds(runs, windows),
        "gains": lambda: plots.gains(runs, windows),
    }
    return [plots.save_into(out, figures[name](), f"{name}.png") for name in FIGURES]


def _summary_text(m: dict, out: pathlib.Path) -> str:
    lines = [
        f"{m['name']}: {m['n_samples']} samples of {m['control_period']:g} s ({m['duration']:g} s)"
    ]
    if m["diverged"]:
        lines.append(
            f"  status: DIVERGED at sample {m['first_bad_sample']} "
            f"(t = {m['first_bad_time']:.2f} s); MSE and MAE are undefined"
        )
    else:
        lines.append(
            f"  MSE {m['mse']:.4f} m^2   MAE {m['mae']:.4f} m   max error {m['max_error']:.3f} m"
        )
        lines.append("  status: ok")
    lines[-1] += f"   (compile {m['compile_time']:.1f} s, run {m['run_time']:.3f} s)"
    lines.append(f"  wrote trajectory.npz, metrics.json and {len(FIGURES)} figures to {out}")
    return "\n".join(lines)
