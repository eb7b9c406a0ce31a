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

from jaxauv_cli import CommandError, prepare_output_dir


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


def run(args: argparse.Namespace) -> int:
    """``jaxauv calibrate``: calibrate, then write the results."""
    from optimize import calibrate as cal
    from optimize.calibration_file import load_calibration

    try:
        spec = load_calibration(args.calibration)
    except FileNotFoundError as err:
        raise CommandError(str(err)) from None
    except ValueError as err:
        raise CommandError(" ".join(str(err).split("\n"))) from None
    out = prepare_output_dir(args.out)
    if (out / cal.CHECKPOINT_FILE).exists() and not args.resume:
        raise CommandError(f"{out / cal.CHECKPOINT_FILE} exists: pass --resume to continue that "
                           "run, or choose another --out")
    try:
        result = cal.calibrate(spec, quick=args.quick, out=out, resume=args.resume,
                               progress=True)
    except ValueError as err:
        raise CommandError(str(err)) from None
    summary = write_results(out, result, args)
    if not args.no_plots:
        write_figures(out, result, summary)
    b, s = summary["best"]["terms"], summary["start"]["terms"]
    print(f"calibrated {spec.name}: fit L {s['fit']:.4g} -> {b['fit']:.4g}, total "
          f"{s['total']:.4g} -> {b['total']:.4g} (T = {summary['control_period']:g} s)")
    print(f"  wrote calibrated.json, scenarios/, log.csv, checkpoint.npz to {out}")
    return 0


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def write_results(out: pathlib.Path, result, args) -> dict:
    """calibrated.json and scenarios/<run>.toml, each written atomically."""
    from jaxauv.scenario_file import dump_config, validate
    from optimize import calibrate as cal
    from optimize.checkpoint import write_atomic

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
    write_atomic(out / "calibrated.json",
                 (json.dumps(_json_safe(summary), indent=2) + "\n").encode("utf-8"))
    screened = {"runs": [r.name for r in problem.spec.runs],
                "parameters": [p.name for p in problem.layout.parameters],
                "candidates": result.candidates}
    write_atomic(out / "candidates.json", json.dumps(_json_safe(screened)).encode("utf-8"))
    scenarios = out / "scenarios"
    scenarios.mkdir(exist_ok=True)
    periods = problem.spec.control_periods
    for r, run in enumerate(problem.spec.runs):
        leaves = problem.run_leaves(values, r)
        config = cal.calibrated_config(run, leaves, result.best_period if periods else None)
        header = (f"{run.name}: calibrated by `jaxauv calibrate {args.calibration}`"
                  + (" --quick" if args.quick else "")
                  + f"\nfit L of the calibration {result.best['fit']:.6g}")
        text = dump_config(validate(config, source=str(run.path)), header)
        write_atomic(scenarios / f"{run.name}.toml", text.encode("utf-8"))
    return summary


def write_figures(out: pathlib.Path, result, summary: dict) -> list[pathlib.Path]:
    """fit.png and loss.png."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from jaxauv.plots import save

    def figure(w, h):
        fig = Figure(figsize=(w, h), layout="constrained")
        FigureCanvasAgg(fig)
        return fig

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
    paths = [out / "fit.png"]
    save(fig, paths[0])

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
    paths.append(out / "loss.png")
    save(fig, paths[1])
    return paths
