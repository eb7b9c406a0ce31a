"""``jaxauv calibrate CALIBRATION.toml --out DIR [--resume] [--quick]``.

Plugged into the ``jaxauv`` command line through the ``jaxauv.commands`` entry point
(``pyproject.toml``). Fits the calibration file's shared parameters to its runs' targets
(``optimize.calibrate``) and writes into ``DIR``:

- ``calibrated.json``: the calibrated parameter values and control period, the loss terms
  (fit L, failure, CVaR, total) of the start point and of the result, and per run the
  targets beside our MSE, MAE, divergence, Monte Carlo failure rate and CVaR of MSE, before
  and after;
- ``scenarios/<run>.toml``: each run's scenario file with the calibrated values (loadable by
  ``jaxauv simulate``);
- ``candidates.json``: every global candidate's unit vector, fit and per run [MSE, MAE];
- ``log.csv`` and ``checkpoint.npz`` (``--resume`` continues from it);
- ``fit.png`` (per run, ln(ours / target) of MSE and MAE before and after) and ``loss.png``
  (the global candidates' fit, sorted, and the gradient stage's loss per step).
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib

import numpy as np

from jaxauv_cli import CommandError, json_safe, resume_command, write_json


def register(subparsers) -> None:
    """Add the ``calibrate`` subcommand (the ``jaxauv.commands`` entry point)."""
    p = subparsers.add_parser(
        "calibrate",
        help="fit parameters shared across scenario files to per-run target metrics",
        description="Fit the parameters of a calibration file, tied across its scenario files, "
        "to its runs' target MSE/MAE (loss in log space, a divergence penalty and a Monte "
        "Carlo robustness term): a batched quasi-random global stage, then Adam on the "
        "gradient through the loops. Writes calibrated.json, scenarios/*.toml, log.csv, "
        "checkpoint.npz, fit.png and loss.png.",
    )
    p.add_argument("calibration", metavar="CALIBRATION.toml", help="calibration file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--resume", action="store_true",
                   help="continue the calibration checkpointed in DIR (same file and --quick)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: the file's [quick] horizon, Monte Carlo size, candidates "
                   "and steps")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.set_defaults(func=run)


def _interrupted_message(args: argparse.Namespace, checkpoint_file: pathlib.Path) -> str:
    """What a signal leaves: the last checkpoint (and its stage) and the command to resume."""
    from optimize.checkpoint import interrupted_message

    def where(state: dict) -> str:
        if state["global_done"]:
            return f"gradient step {state['step']}"
        screened = sum(x is not None for row in state["screen"] for x in row)
        return f"global stage, {screened} candidates screened"

    resume = resume_command(args, ["calibrate", str(args.calibration), "--out", str(args.out)])
    return interrupted_message(checkpoint_file, where, resume)


def run(args: argparse.Namespace) -> int:
    """``jaxauv calibrate``: calibrate, then write the results as one committed set."""
    from jaxauv_cli import output_failure, start_outputs
    from jaxauv_cli.interrupts import exit_on_signal
    from optimize import calibrate as cal
    from optimize.calibration_file import load_calibration

    try:
        spec = load_calibration(args.calibration)
    except FileNotFoundError as err:
        raise CommandError(str(err)) from None
    except ValueError as err:
        raise CommandError(" ".join(str(err).split("\n"))) from None
    out = pathlib.Path(args.out)
    settings = {"calibration": str(args.calibration), "quick": bool(args.quick),
                "resume": bool(args.resume), "no_plots": bool(args.no_plots)}
    run_outputs = start_outputs(out, "calibrate", settings)
    checkpoint_file = out / cal.CHECKPOINT_FILE
    try:
        if checkpoint_file.exists() and not args.resume:
            raise CommandError(f"{checkpoint_file} exists: pass --resume to continue that "
                               "run, or choose another --out")
        with exit_on_signal("jaxauv calibrate",
                            lambda: _interrupted_message(args, checkpoint_file)):
            try:
                result = cal.calibrate(spec, quick=args.quick, out=out, resume=args.resume,
                                       progress=True)
            except ValueError as err:
                raise CommandError(str(err)) from None
            except OSError as err:  # a checkpoint that could not be written (full disk)
                raise output_failure(err, out) from None
            try:
                summary = write_results(run_outputs, result, args)
                if not args.no_plots:
                    write_figures(run_outputs, result, summary)
                for name in (cal.CHECKPOINT_FILE, cal.LOG_FILE):
                    if (out / name).exists():
                        run_outputs.keep(name)
                run_outputs.commit()
            except OSError as err:
                raise output_failure(err, out) from None
    finally:
        run_outputs.abort()  # a no-op after the commit
    b, s = summary["best"]["terms"], summary["start"]["terms"]
    print(f"calibrated {spec.name}: fit L {s['fit']:.4g} -> {b['fit']:.4g}, total "
          f"{s['total']:.4g} -> {b['total']:.4g} (T = {summary['control_period']:g} s)")
    print(f"  wrote calibrated.json, scenarios/, log.csv, checkpoint.npz to {out}")
    return 0


def write_results(out, result, args) -> dict:
    """calibrated.json, candidates.json and scenarios/<run>.toml into ``out`` (a
    ``jaxauv.outputs.RunOutputs``), each written atomically."""
    from jaxauv.scenario_file import dump_config, validate
    from optimize import calibrate as cal

    problem = result.problem
    t_best = problem.periods.index(result.best_period)
    values = result.values()
    pad = cal.robust_batch(problem, args.quick)
    summary = {
        "calibration": str(args.calibration),
        "quick": bool(args.quick),
        "control_period": result.best_period,
        "parameters": {k: v.tolist() for k, v in values.items()},
        "start": {"parameters": {k: v.tolist() for k, v in result.values("start").items()},
                  "terms": result.start, "runs": cal.run_table(problem, result.start_unit, 0, pad)},
        "best": {"terms": result.best,
                 "runs": cal.run_table(problem, result.best_unit, t_best, pad)},
    }
    write_json(out, "calibrated.json", summary)
    screened = {"runs": [r.name for r in problem.spec.runs],
                "parameters": [p.name for p in problem.layout.parameters],
                "candidates": result.candidates}
    out.write_text("candidates.json", json.dumps(json_safe(screened)))  # compact
    periods = problem.spec.control_periods
    for r, run in enumerate(problem.spec.runs):
        leaves = problem.run_leaves(values, r)
        config = cal.calibrated_config(run, leaves, result.best_period if periods else None)
        header = (f"{run.name}: calibrated by `jaxauv calibrate {args.calibration}`"
                  + (" --quick" if args.quick else "")
                  + f"\nfit L of the calibration {result.best['fit']:.6g}")
        text = dump_config(validate(config, source=str(run.path)), header)
        out.write_text(f"scenarios/{run.name}.toml", text)
    return summary


def write_figures(out, result, summary: dict) -> list[pathlib.Path]:
    """fit.png and loss.png into ``out`` (a ``jaxauv.outputs.RunOutputs``)."""
    from jaxauv.plots import figure, save_into

    runs = [r["run"] for r in summary["best"]["runs"]]
    fig = figure(max(6.0, 0.9 * len(runs) + 2), 4.5)
    axes = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(runs))
    for ax, metric in zip(axes, ("mse", "mae"), strict=True):
        for j, (label, which) in enumerate((("start", "start"), ("calibrated", "best"))):
            ratios = []
            for r in summary[which]["runs"]:
                ours, target = r[metric], r[f"{metric}_target"]
                ratios.append(math.log(ours / target) if ours and target else np.nan)
            ax.bar(x + (j - 0.5) * 0.38, ratios, 0.38, label=label)
            for xi, r in zip(x, summary[which]["runs"], strict=True):
                if r["diverged"]:
                    ax.text(xi + (j - 0.5) * 0.38, 0, "×", ha="center", va="bottom", color="C3")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_ylabel(f"ln({metric.upper()} / target)")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Fit per run: fit L {summary['start']['terms']['fit']:.3g} → "
                      f"{summary['best']['terms']['fit']:.3g} (× = diverged)")
    axes[1].set_xticks(x, runs, rotation=30, ha="right", fontsize=8)
    paths = [save_into(out, fig, "fit.png")]

    fig = figure(9.0, 3.8)
    left, right = fig.subplots(1, 2)
    fits = np.sort([c["fit"] for c in result.candidates])
    left.semilogy(np.arange(1, len(fits) + 1), fits, ".", ms=3)
    left.set_xlabel("global candidates, sorted")
    left.set_ylabel("fit L")
    left.set_title("Global stage")
    grad = [r for r in result.log if r["stage"] == "gradient"]
    if grad:
        steps = [r["step"] for r in grad]
        for key in ("total", "fit"):
            right.plot(steps, [r[key] for r in grad], label=key)
        right.legend(fontsize=8)
    right.set_xlabel("gradient step")
    right.set_title("Gradient stage")
    paths.append(save_into(out, fig, "loss.png"))
    return paths
