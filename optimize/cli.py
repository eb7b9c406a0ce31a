"""``jaxauv tune SCENARIO.toml --targets … --steps N --out DIR [--method M] [--resume]``.

Plugged into the ``jaxauv`` command line through the ``jaxauv.commands`` entry point
(``pyproject.toml``), so ``jaxauv`` never imports this package. Writes into ``DIR``:

- ``tuned.toml``: the scenario file with the best-validation tuned values (loadable by
  ``jaxauv simulate``);
- ``log.csv``: one row per step (training loss, failures, gradient norm; validation loss,
  MSE, MAE and failure rate every k steps; realisation runs; elapsed time); for a
  derivative-free ``--method`` one row per generation, with its step size and population loss;
- ``checkpoint.npz``: parameters, optimizer (or search method's) state, key and log, rewritten
  atomically every k steps (``--resume`` continues from it);
- ``summary.json``: validation metrics before and after, best step, settings;
- ``loss.png``, ``membership.png``, ``surfaces.png`` (fuzzy PID only), ``mc_histogram.png``.

The uncertainty of training and validation realisations is the scenario file's
``[montecarlo]`` table (``jaxauv.uncertainty.spec_from_table``), or the documented default.
"""

from __future__ import annotations

import argparse
import math
import pathlib

from jaxauv.controllers import FuzzyPIDController
from jaxauv.fuzzy import DEFUZZ_METHODS
from jaxauv.scenario import build_scenario
from jaxauv_cli import CommandError, load_config_file, resume_command, write_json
from optimize.derivative_free import BASELINES_HINT, EVOSAX_METHODS
from optimize.derivative_free import METHODS as DF_METHODS
from optimize.targets import GROUPS, RULE_MODES

FIGURES = ("loss", "membership", "surfaces", "mc_histogram")
METHODS = ("gradient", *DF_METHODS)
LEARNING_RATE, POPULATION, SIGMA = 0.05, 8, 0.1  # defaults of --lr, --population, --sigma
GRADIENT_ONLY = {"lr": "--lr", "segment": "--segment", "no_checkpoint": "--no-checkpoint"}
SEARCH_ONLY = {"population": "--population", "sigma": "--sigma"}


class _DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help; an option whose default is "not given" (None, a
    flag's False) or that is required says what happens in words instead."""

    def _get_help_string(self, action):
        if action.required or action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def register(subparsers) -> None:
    """Add the ``tune`` subcommand (the ``jaxauv.commands`` entry point)."""
    p = subparsers.add_parser(
        "tune",
        help="tune gains, scales, membership functions and rules by gradients through the loop",
        description="Tune a scenario's controller by gradient descent (or a derivative-free "
        "--method) on a Monte Carlo objective (mean MSE over training realisations), "
        "validating on unseen realisations every k steps; writes tuned.toml, log.csv, "
        "checkpoint.npz, summary.json and figures. A step runs the batch forward and "
        "backward (a derivative-free generation: --population candidates forward on the "
        "batch); the time of the first step, printed after it, gives an estimate of the whole "
        "run.",
        formatter_class=_DefaultsHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario file to tune, or a shipped "
                   "scenario's name (listed by `jaxauv scenarios`)")
    p.add_argument("--targets", default="gains", metavar="LIST",
                   help=f"comma-separated groups ({', '.join(GROUPS)}) or leaves (kp0, "
                   "output_scale, input_centres, delta_y, ...; per channel: kp0.psi)")
    p.add_argument("--method", choices=METHODS, default="gradient",
                   help="gradient descent, or a derivative-free search: the CSA evolution "
                   "strategy (csa), random search around the input (random), or evosax's "
                   "CMA-ES, separable CMA-ES, SNES, OpenAI-ES (cmaes, sep_cmaes, snes, openes: "
                   f'{BASELINES_HINT})')
    p.add_argument("--steps", type=int, default=100, metavar="N",
                   help="optimizer steps, or generations of a derivative-free --method "
                   "(0: validate the input only)")
    p.add_argument("--time-budget", type=float, metavar="S",
                   help="stop at the first step (generation) past S seconds of tuning: steps' "
                   "time without compilation or validation, a resumed run's earlier time "
                   "counted; --steps still caps it (default: no limit)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run checkpointed in DIR (same settings; --steps may grow)")
    p.add_argument("--batch", type=int, default=16, metavar="B",
                   help="training realisations per step (a generation's candidates share them)")
    p.add_argument("--lr", type=float,
                   help="--method gradient: Adam learning rate on the raw (mostly log-scale) "
                   "parameters, roughly the relative change of a gain per step "
                   f"(default: {LEARNING_RATE})")
    p.add_argument("--population", type=int, metavar="P",
                   help="derivative-free --method: candidates per generation, >= 2 (even for "
                   f"openes); a generation runs P x B realisations (default: {POPULATION})")
    p.add_argument("--sigma", type=float, metavar="S",
                   help="derivative-free --method: initial step size in raw units, 0.1 being "
                   "about a 10 %% change of a gain; fixed for random and openes "
                   f"(default: {SIGMA})")
    p.add_argument("--seed", type=int,
                   help="PRNG seed (default: the scenario's [montecarlo] seed, else 0)")
    p.add_argument("--train-duration", type=float, metavar="S",
                   help="training horizon [s] (default: the scenario's duration)")
    p.add_argument("--validation-duration", type=float, metavar="S",
                   help="validation horizon [s] (default: the scenario's duration)")
    p.add_argument("--validation-size", type=int, default=256, metavar="N",
                   help="validation realisations")
    p.add_argument("--validate-every", type=int, default=10, metavar="K",
                   help="validate, keep the best and checkpoint every K steps (and at the "
                   "last step)")
    p.add_argument("--defuzz", choices=("scenario", *DEFUZZ_METHODS), default="scenario",
                   help="defuzzifier to tune with: the scenario's, the Mamdani "
                   "'centroid'/'exact' (gradients a.e.), or the smooth 'centre_of_sets'")
    p.add_argument("--rules", choices=RULE_MODES, default="value",
                   help="rule encoding: one continuous consequent per rule (value) or "
                   "softmax weights over the output sets")
    p.add_argument("--mse", type=float, default=1.0,
                   help="objective weight of a run's MSE [1/m^2]")
    p.add_argument("--mae", type=float, default=0.0,
                   help="objective weight of a run's MAE [1/m]")
    p.add_argument("--effort", type=float, default=0.0,
                   help="objective weight of a run's control effort, the mean of "
                   "tau_u^2 + tau_q^2 + tau_r^2 [1/(N^2 + (N m)^2)]; ~1e-7 makes it "
                   "comparable to the MSE")
    p.add_argument("--cvar", type=float, metavar="ALPHA",
                   help="blend in the CVaR: the mean loss of the worst ALPHA fraction of the "
                   "batch, ALPHA in (0, 1] (default: off, the plain mean)")
    p.add_argument("--cvar-weight", type=float, default=0.5, metavar="W",
                   help="with --cvar, loss = (1 - W) mean + W CVaR, W in [0, 1]")
    p.add_argument("--penalty", type=float, default=100.0,
                   help="loss of a diverged realisation; the progress line shows it apart "
                   "from the MSE")
    p.add_argument("--segment", type=int, metavar="L",
                   help="--method gradient: truncate the gradient every L samples (default: "
                   "the full gradient)")
    p.add_argument("--no-checkpoint", action="store_true",
                   help="--method gradient: do not rematerialise samples in the backward pass "
                   "(more memory)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.set_defaults(func=run)


def _check_method_flags(args: argparse.Namespace) -> None:
    """Refuse the flags of the other kind of method, then fill in the defaults of this one's."""
    gradient = args.method == "gradient"
    for name, flag in (SEARCH_ONLY if gradient else GRADIENT_ONLY).items():
        if getattr(args, name) not in (None, False):
            takes = ("--lr, --segment and --no-checkpoint" if gradient else
                     "--population and --sigma")
            raise CommandError(f"{flag} does not apply to --method {args.method}; it takes "
                               f"{takes}")
    if gradient:
        args.lr = LEARNING_RATE if args.lr is None else args.lr
        return
    args.population = POPULATION if args.population is None else args.population
    args.sigma = SIGMA if args.sigma is None else args.sigma
    if args.method in EVOSAX_METHODS:
        try:
            import evosax  # noqa: F401
        except ImportError:
            raise CommandError(f"--method {args.method} needs evosax, which is not installed: "
                               f"{BASELINES_HINT}") from None


def _check_arguments(args: argparse.Namespace) -> None:
    from jaxauv.uncertainty import MAX_N, MAX_SEED
    from optimize.training import MAX_STEPS

    _check_method_flags(args)
    counts = {"--steps": (args.steps, 0, MAX_STEPS), "--batch": (args.batch, 1, MAX_N),
              "--validation-size": (args.validation_size, 1, MAX_N),
              "--validate-every": (args.validate_every, 1, MAX_STEPS)}
    if args.seed is not None:
        counts["--seed"] = (args.seed, 0, MAX_SEED)
    if args.segment is not None:
        counts["--segment"] = (args.segment, 1, MAX_STEPS)
    if args.population is not None:
        counts["--population"] = (args.population, 2, MAX_N)
    for name, (value, lo, hi) in counts.items():
        if not lo <= value <= hi:
            raise CommandError(f"{name} is {value!r}; expected an integer in {lo} ... {hi}")
    if args.method == "openes" and args.population % 2:
        raise CommandError(f"--population is {args.population}; expected an even number for "
                           "--method openes (its candidates come in mirrored pairs)")
    for name in ("lr", "sigma", "train_duration", "validation_duration", "time_budget"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            flag = "--" + name.replace("_", "-")
            raise CommandError(f"{flag} is {value!r}; expected a number > 0")
    for name in ("mse", "mae", "effort", "penalty"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0):
            raise CommandError(f"--{name} is {value!r}; expected a finite weight >= 0")
    if args.cvar is not None and not 0 < args.cvar <= 1:
        raise CommandError(f"--cvar is {args.cvar!r}; expected a fraction in (0, 1]")
    if not 0 <= args.cvar_weight <= 1:
        raise CommandError(f"--cvar-weight is {args.cvar_weight!r}; expected a number in [0, 1]")


def _check_horizons(args: argparse.Namespace, config: dict) -> None:
    """--train-duration and --validation-duration against the sample bound, before compiling."""
    from jaxauv.scenario_file import check_samples

    for name in ("train_duration", "validation_duration"):
        value = getattr(args, name)
        if value is not None:
            try:
                check_samples("--" + name.replace("_", "-"), value, config["control_period"])
            except ValueError as err:
                raise CommandError(str(err)) from None


def _interrupted_message(args: argparse.Namespace, checkpoint_file: pathlib.Path) -> str:
    """What a signal leaves: the last checkpoint (and its step) and the command to resume."""
    from optimize.checkpoint import interrupted_message

    resume = resume_command(args, ["tune", str(args.scenario), "--out", str(args.out)])
    return interrupted_message(checkpoint_file, lambda state: f"step {state['step']}", resume)


def run(args: argparse.Namespace) -> int:
    """``jaxauv tune``: tune, then write tuned.toml, log.csv, summary.json and figures."""
    import optimize
    from jaxauv_cli import output_failure, start_outputs
    from jaxauv_cli.interrupts import exit_on_signal

    _check_arguments(args)
    config = load_config_file(args.scenario)
    _check_horizons(args, config)
    scenario = build_scenario(config)
    out = pathlib.Path(args.out)
    settings = {k: v for k, v in vars(args).items() if k not in ("func", "argv")}
    run_outputs = start_outputs(out, "tune", settings)
    checkpoint_file = out / optimize.training.CHECKPOINT_FILE
    try:
        if checkpoint_file.exists() and not args.resume:
            raise CommandError(f"{checkpoint_file} exists: pass --resume to continue that run, "
                               "or choose another --out")
        with exit_on_signal("jaxauv tune", lambda: _interrupted_message(args, checkpoint_file)):
            return _tune_and_write(args, config, scenario, out, run_outputs, output_failure)
    finally:
        run_outputs.abort()  # a no-op after the commit


def _run_tuner(args, scenario, montecarlo, seed, defuzz, out, output_failure):
    """The ``TuneResult`` of the run the flags ask for (gradient or derivative-free)."""
    import optimize
    from jaxauv.uncertainty import spec_from_table

    try:
        objective = optimize.Objective(
            mse=args.mse, mae=args.mae, control_effort=args.effort, cvar_fraction=args.cvar,
            cvar_weight=args.cvar_weight, divergence_penalty=args.penalty,
        )
        common = dict(
            uncertainty=spec_from_table(montecarlo, scenario),
            train_duration=args.train_duration, validation_duration=args.validation_duration,
            validation_size=args.validation_size, validation_every=args.validate_every,
            defuzz=defuzz, rules=args.rules, out=out, resume=args.resume, progress=True,
            time_budget=args.time_budget,
        )
        if args.method == "gradient":
            return optimize.tune(
                scenario, args.targets, objective, optimize.default_optimizer(args.lr), seed,
                steps=args.steps, batch_size=args.batch, checkpoint=not args.no_checkpoint,
                segment=args.segment, **common,
            )
        else:
            return optimize.tune_derivative_free(
                scenario, args.targets, objective, seed, method=args.method,
                generations=args.steps, population=args.population, batch_size=args.batch,
                sigma=args.sigma, **common,
            )
    except ValueError as err:
        message = str(err)
        for name, flag in (("validation_size", "--validation-size"), ("batch_size", "--batch"),
                           ("generations", "--steps"), ("population x batch_size",
                                                        "--population x --batch")):
            if message.startswith(f"{name} is"):  # the Python name, as the user wrote the flag
                message = message.replace(name, flag)
        raise CommandError(message) from None
    except OSError as err:  # a checkpoint that could not be written (full disk)
        raise output_failure(err, out) from None


def _tune_and_write(args, config, scenario, out, run_outputs, output_failure) -> int:
    import optimize

    montecarlo = config.get("montecarlo")
    seed = args.seed if args.seed is not None else int((montecarlo or {}).get("seed", 0))
    defuzz = None if args.defuzz == "scenario" else args.defuzz
    result = _run_tuner(args, scenario, montecarlo, seed, defuzz, out, output_failure)

    base = result.setup.base
    tuned_defuzz = getattr(getattr(base.controller, "system", None), "defuzz", None)
    before, after = (optimize.setup.validation_row(r, result.setup.objective) for r in
                     (result.validation_before, result.validation_best))
    improved = result.best_step > 0
    # No step beat the input: write the input's own values (not a decode of their encoding).
    values = result.values() if improved else {}
    tuned_defuzz_written = tuned_defuzz if defuzz is not None and improved else None
    method = "" if args.method == "gradient" else (
        f" --method {args.method} --population {args.population} --sigma {args.sigma}")
    header = (
        f"Tuned by `jaxauv tune {args.scenario} --targets {args.targets} --steps {args.steps}"
        f"{method}`"
        + ("" if improved else "\nno improvement: the values are the input's")
        + f"\nbest validation step {result.best_step}: validation loss "
        f"{before['val_loss']:.6g} -> {after['val_loss']:.6g}, MSE {before['val_mse']:.6g} -> "
        f"{after['val_mse']:.6g} m^2, failure rate {before['val_failure_rate']:.3g} -> "
        f"{after['val_failure_rate']:.3g} ({args.validation_size} validation realisations)"
    )
    summary = {
        "scenario": str(args.scenario),
        "targets": {k: v for k, v in result.setup.targets.items()},
        "tuned_entries": optimize.targets.count(result.setup.mask),
        "method": args.method,
        "steps": args.steps,
        "steps_run": result.log[-1]["step"],
        "time_budget": args.time_budget,
        "tuning_seconds": result.history[-1]["elapsed_s"] if result.history else None,
        "batch": args.batch,
        "best_step": result.best_step,
        "improved": improved,
        "validation_size": args.validation_size,
        "before": before,
        "after": after,
        "defuzz": tuned_defuzz,
        "seed": seed,
    }
    if args.method != "gradient":
        summary |= {"population": args.population, "sigma": args.sigma,
                    "realisation_runs": result.log[-1]["realisation_runs"]}
    try:
        optimize.save_tuned(config, values, run_outputs.path("tuned.toml"),
                            defuzz=tuned_defuzz_written, header=header)
        write_json(run_outputs, "summary.json", summary)
        if not args.no_plots:
            write_figures(run_outputs, result)
        for name in (optimize.training.CHECKPOINT_FILE, optimize.training.LOG_FILE):
            if (out / name).exists():
                run_outputs.keep(name)
        run_outputs.commit()
    except OSError as err:
        raise output_failure(err, out) from None
    if improved:
        print(f"tuned {args.targets} of {scenario.name}: best validation step "
              f"{result.best_step}")
    else:
        knob = "--lr" if args.method == "gradient" else "--sigma or --population"
        print(f"no improvement: tuned.toml equals the input (no step of {args.steps} beat "
              f"the input's validation loss; try more --steps or another {knob})")
    print(f"  validation loss {_loss_text(before)} -> {_loss_text(after)}")
    print(f"  MSE {before['val_mse']:.4g} -> {after['val_mse']:.4g} m^2   failures "
          f"{before['val_failure_rate']:.1%} -> {after['val_failure_rate']:.1%}")
    print(f"  wrote tuned.toml, log.csv, checkpoint.npz, summary.json to {out}")
    return 0


def _loss_text(row: dict) -> str:
    """A validation loss, with its divergence-penalty part when members diverged."""
    if not row["val_penalty"]:
        return f"{row['val_loss']:.4g}"
    return (f"{row['val_loss']:.4g} (of which divergence penalty {row['val_penalty']:.4g}, "
            f"{row['val_failure_rate']:.1%} diverged)")


def write_figures(out, result) -> list[pathlib.Path]:
    """loss.png, mc_histogram.png and, for a fuzzy PID, membership.png and surfaces.png, into
    ``out``: a directory or a ``jaxauv.outputs.RunOutputs``; each file written atomically."""
    from jaxauv.plots import save_into
    from optimize import plots

    paths = []
    figures = {
        "loss": lambda: plots.loss_curves({result.method: result.log}),
        "mc_histogram": lambda: plots.mse_histograms(
            {"before": result.validation_before, "after": result.validation_best},
            title="Validation MSE before and after tuning",
        ),
    }
    if isinstance(result.setup.base.controller, FuzzyPIDController):
        before = result.setup.base.controller.system
        after = result.scenario().controller.system
        figures["membership"] = lambda: plots.membership_functions(before, after)
        figures["surfaces"] = lambda: plots.control_surfaces(before, after)
    for name in FIGURES:
        if name in figures:
            paths.append(save_into(out, figures[name](), f"{name}.png"))
    return paths
