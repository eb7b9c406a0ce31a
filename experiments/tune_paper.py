"""Study: gradient tuning of the paper's fuzzy PID with an inaccurate model (docs/tuning.md).

From the paper-style defaults, on the tanh (case-1 model) and ellipse (case-2 model)
examples, tune (a) the initial gains, (b) gains + fuzzy scales + membership functions,
(c) (b) + rule consequents; compare with the untuned fuzzy PID, with a derivative-free
evolution strategy at the same number of simulated training runs, and with PID 1 (nominal,
exact model), all on the same held-out realisations of the full horizon.

    python experiments/tune_paper.py                 # ~15 min on 2 cores
    python experiments/tune_paper.py --quick --out /tmp/tuning   # smoke run, ~3 min
    python experiments/tune_paper.py --methods csa,cmaes,snes    # and a sweep of those methods

With ``--methods``, every derivative-free method named (optimize.METHODS) is also run on every
target set over a grid of population sizes and initial step sizes (``--populations``,
``--sigmas``), each with SWEEP_FACTOR times the gradient run's simulated training runs; the
configuration with the lowest validation loss of each method and target set is evaluated on
the test realisations (selection never sees them). Written to sweep.json and sweep.md beside
the study's table.

Design (the library does the work: optimize.tune, optimize.evolution_strategy,
optimize.held_out):

- the tuned controller uses the smooth centre-of-sets defuzzifier (a surrogate; docs/model.md,
  'Fuzzy gain scheduler') on the paper's triangular sets, trained and evaluated as such; the
  paper's Mamdani centroid is reported untuned beside it;
- training: fresh batches of B = 16 realisations of an 80 s horizon (stream 0), the default
  uncertainty of jaxauv.uncertainty (disturbance amplitude, phase and scale, ±10 % model
  error, initial-state spread) with the disturbance onset drawn in [10, 40] s so that the
  short horizon sees it; objective = mean MSE + a pitch-excursion barrier, a diverged run
  counting 100;
- validation: 256 fixed realisations of the training distribution (stream 1), every 10 steps;
  the best-validation parameters are kept;
- test: 256 realisations of the full horizon (450 s / 200 s) with the paper's disturbance
  windows and the default uncertainty (stream 2), unseen by training and selection.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import optimize  # noqa: E402
from jaxauv import plots as jaxauv_plots  # noqa: E402
from jaxauv.scenario import paper_config, paper_scenario  # noqa: E402
from jaxauv.scenario_file import validate  # noqa: E402
from jaxauv.uncertainty import default_uncertainty  # noqa: E402
from jaxauv_cli import write_json  # noqa: E402
from optimize import plots  # noqa: E402
from optimize.setup import TEST_STREAM, prepare_scenario, stream_key  # noqa: E402

EXAMPLES = ("tanh", "ellipse")
TARGET_SETS = {
    "a": "gains",
    "b": "gains,scales,membership",
    "c": "gains,scales,membership,rules",
}
DEFUZZ = "centre_of_sets"
SEED = 2017
FULL = {"steps": 30, "batch": 16, "train_duration": 80.0, "validation_size": 256,
        "validate_every": 10, "test_size": 256, "population": 8, "realisations": 6}
QUICK = {"steps": 4, "batch": 4, "train_duration": 20.0, "validation_size": 16,
         "validate_every": 2, "test_size": 32, "population": 4, "realisations": 2}
OBJECTIVE = optimize.Objective(mse=1.0, divergence_penalty=100.0, pitch_barrier=10.0,
                               pitch_safe=0.8)
LEARNING_RATE = 0.05
OUT = "experiments/results/tuning"
QUICK_OUT = "experiments/results/tuning-quick"  # untracked: a smoke run's output
ES_RUNS_FACTOR = 8
SWEEP_FACTOR = ES_RUNS_FACTOR  # simulated runs of a swept method, in gradient runs
SWEEP_GRID = {"populations": (8, 16), "sigmas": (0.05, 0.1, 0.2)}
QUICK_SWEEP_GRID = {"populations": (4,), "sigmas": (0.1, 0.3)}


def training_uncertainty(base):
    """The default uncertainty with the disturbance onset drawn inside the training horizon."""
    spec = default_uncertainty(base)
    onset = jnp.array([10.0, 40.0])
    return dataclasses.replace(spec, disturbance=dataclasses.replace(spec.disturbance,
                                                                     onset=onset))


def run_example(example: str, settings: dict, out: pathlib.Path) -> dict:
    fuzzy_base = prepare_scenario(paper_scenario(example, "fuzzy"), DEFUZZ, dense_rules=True)
    paper_fuzzy = paper_scenario(example, "fuzzy")  # Mamdani centroid, the paper's
    pid1 = paper_scenario(example, "pid1")
    test_spec = default_uncertainty(fuzzy_base)
    exact_model = dataclasses.replace(test_spec, model_error=None)
    test_key = stream_key(SEED, TEST_STREAM)
    common = dict(
        uncertainty=training_uncertainty(fuzzy_base),
        train_duration=settings["train_duration"],
        validation_duration=settings["train_duration"],
        validation_size=settings["validation_size"],
    )
    budget = settings["steps"] * settings["batch"]

    def test(scenario, spec=test_spec):
        t = time.perf_counter()
        results = optimize.held_out(scenario, spec, test_key, settings["test_size"])
        return results, time.perf_counter() - t

    rows, tests, logs, tuned = [], {}, {}, {}
    for label, scenario, spec in (
        ("fuzzy PID, untuned (paper's Mamdani centroid)", paper_fuzzy, test_spec),
        ("fuzzy PID, untuned (centre of sets)", fuzzy_base, test_spec),
        ("PID 1, nominal model, exact (no model error)", pid1, exact_model),
        ("PID 1, nominal model, with the ±10 % model error", pid1, test_spec),
    ):
        tests[label], seconds = test(scenario, spec)
        rows.append({"example": example, "controller": label, "targets": None,
                     "method": None, "test_seconds": seconds})
    runs = [(key, targets, method) for key, targets in TARGET_SETS.items()
            for method in ("gradient", "es")]
    # A forward run, batched over a population, costs the ES far less wall time than a
    # gradient run costs tune: also give the ES (c) with ES_RUNS_FACTOR times the runs (still
    # less wall time than the gradient run; the table says how much).
    runs.append(("c", TARGET_SETS["c"], f"es, {ES_RUNS_FACTOR}x the runs"))
    for key, targets, method in runs:
        t = time.perf_counter()
        if method == "gradient":
            result = optimize.tune(
                fuzzy_base, targets, OBJECTIVE, optimize.default_optimizer(LEARNING_RATE),
                SEED, steps=settings["steps"], batch_size=settings["batch"],
                validation_every=settings["validate_every"], progress=True, **common,
            )
        else:
            factor = ES_RUNS_FACTOR if "runs" in method else 1
            result = optimize.evolution_strategy(
                fuzzy_base, targets, OBJECTIVE, SEED, budget=budget * factor,
                population=settings["population"], realisations=settings["realisations"],
                validation_every=2 * factor, progress=True, **common,
            )
        seconds = time.perf_counter() - t
        label = f"fuzzy PID, ({key}) {targets}, {method}"
        tests[label], test_seconds = test(result.scenario())
        logs[f"({key}) {method}"] = result.log
        tuned[(key, method)] = result
        rows.append({
            "example": example, "controller": label, "targets": targets, "method": method,
            "tuned_entries": optimize.targets.count(result.setup.mask),
            "budget_runs": result.log[-1]["realisation_runs"], "tune_seconds": seconds,
            "best_step": result.best_step, "test_seconds": test_seconds,
            "validation_before": optimize.setup.validation_row(result.validation_before),
            "validation_best": optimize.setup.validation_row(result.validation_best),
        })
        if method == "gradient":
            config = validate(paper_config(example, "fuzzy"))
            optimize.save_tuned(
                config, result.values(), out / f"tuned_{example}_{key}.toml", defuzz=DEFUZZ,
                name=f"{example}_fuzzy_tuned_{key}",
                header=f"experiments/tune_paper.py: {example}, ({key}) {targets}, gradient, "
                f"best validation step {result.best_step}",
            )

    # Do the surrogate-tuned values carry over to the paper's Mamdani centroid?
    for key in ("a", "c"):
        values = tuned[(key, "gradient")].values()
        mamdani = prepare_scenario(paper_fuzzy, None, dense_rules="rules" in values)
        label = f"fuzzy PID, ({key}) gradient-tuned values in the Mamdani centroid controller"
        tests[label], seconds = test(optimize.targets.with_values(mamdani, values))
        rows.append({"example": example, "controller": label, "targets": TARGET_SETS[key],
                     "method": "gradient (transfer)", "test_seconds": seconds})

    reference = tests["PID 1, nominal model, exact (no model error)"]
    untuned = tests["fuzzy PID, untuned (centre of sets)"]
    for row in rows:
        results = tests[row["controller"]]
        row["test"] = optimize.statistics(results)
        row["mse_ratio_to_pid1_exact"] = optimize.paired_ratio(results, reference)
        row["mse_ratio_to_untuned"] = optimize.paired_ratio(results, untuned)

    jaxauv_plots.save(plots.loss_curves(logs, title=f"{example}: tuning loss (validation on "
                                        f"{settings['validation_size']} realisations)"),
                      out / f"loss_{example}.png")
    best = tuned[("c", "gradient")]
    before_system = fuzzy_base.controller.system
    after_system = best.scenario().controller.system
    jaxauv_plots.save(plots.membership_functions(before_system, after_system),
                      out / f"membership_{example}.png")
    jaxauv_plots.save(plots.control_surfaces(before_system, after_system),
                      out / f"surfaces_{example}.png")
    shown = {
        "fuzzy untuned (paper centroid)": tests["fuzzy PID, untuned (paper's Mamdani centroid)"],
        "fuzzy (c) tuned, gradient": tests[f"fuzzy PID, (c) {TARGET_SETS['c']}, gradient"],
        "PID 1 exact model": reference,
    }
    jaxauv_plots.save(plots.mse_histograms(shown, title=f"{example}: held-out MSE, "
                                           f"{settings['test_size']} realisations"),
                      out / f"mc_histogram_{example}.png")
    return {"rows": rows}


def run_sweep(example: str, settings: dict, methods, populations, sigmas) -> list[dict]:
    """Each method on each target set over populations x sigmas at SWEEP_FACTOR times the
    gradient's simulated runs: the validation of every configuration, and the test of the
    configuration with the lowest validation loss per method and target set."""
    fuzzy_base = prepare_scenario(paper_scenario(example, "fuzzy"), DEFUZZ, dense_rules=True)
    test_spec = default_uncertainty(fuzzy_base)
    budget = SWEEP_FACTOR * settings["steps"] * settings["batch"]
    realisations = settings["realisations"]
    rows = []
    for key, targets in TARGET_SETS.items():
        for method in methods:
            chosen = None
            for population in populations:
                if method == "openes" and population % 2:
                    continue  # OpenAI-ES draws mirrored pairs
                generations = max(1, budget // (population * realisations))
                for sigma in sigmas:
                    t = time.perf_counter()
                    result = optimize.tune_derivative_free(
                        fuzzy_base, targets, OBJECTIVE, SEED, method=method,
                        generations=generations, population=population,
                        batch_size=realisations, sigma=sigma,
                        uncertainty=training_uncertainty(fuzzy_base),
                        train_duration=settings["train_duration"],
                        validation_duration=settings["train_duration"],
                        validation_size=settings["validation_size"],
                        validation_every=max(1, generations // 8), progress=True,
                    )
                    row = {
                        "example": example, "targets": key, "method": method,
                        "population": population, "sigma": sigma, "generations": generations,
                        "budget_runs": result.log[-1]["realisation_runs"],
                        "tune_seconds": time.perf_counter() - t, "best_step": result.best_step,
                        "validation_best": optimize.setup.validation_row(
                            result.validation_best, OBJECTIVE),
                    }
                    rows.append(row)
                    if chosen is None or result.best_validation < chosen[1].best_validation:
                        chosen = (row, result)
            if chosen is not None:
                row, result = chosen
                results = optimize.held_out(result.scenario(), test_spec,
                                            stream_key(SEED, TEST_STREAM), settings["test_size"])
                row["selected"] = True
                row["test"] = optimize.statistics(results)
    return rows


def sweep_table(rows: list[dict]) -> str:
    """The sweep as Markdown: every configuration's best validation, the selected one's test."""
    lines = [
        "| example | targets | method | population | sigma | generations | runs | "
        "best validation loss | validation MSE [m²] | test MSE mean [m²] | test failures | "
        "tuning time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fmt = lambda x, f: "–" if x is None else f.format(x)  # noqa: E731
    for r in rows:
        v, t = r["validation_best"], r.get("test")
        # No test for the configurations not selected; no MSE where every run diverged.
        test = (f"{fmt(t['mse_mean'], '{:.3f}')} | {t['failures']}/{t['n']}" if t else "– | –")
        lines.append(
            f"| {r['example']} | ({r['targets']}) | {r['method']} | {r['population']} | "
            f"{r['sigma']:g} | {r['generations']} | {r['budget_runs']} | "
            f"{fmt(v['val_loss'], '{:.4g}')} | {fmt(v['val_mse'], '{:.4g}')} | {test} | "
            f"{r['tune_seconds']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| example | controller | test MSE mean [m²] | median | MAE [m] | failures | "
        "MSE / PID 1 exact | tuning time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    fmt = lambda x, f="{:.3f}": "–" if x is None else f.format(x)  # noqa: E731
    for r in rows:
        t = r["test"]
        lines.append(
            f"| {r['example']} | {r['controller']} | {fmt(t['mse_mean'])} | "
            f"{fmt(t['mse_median'])} | {fmt(t['mae_mean'])} | {t['failures']}/{t['n']} | "
            f"{fmt(r['mse_ratio_to_pid1_exact'], '{:.2f}')} | "
            f"{fmt(r.get('tune_seconds'), '{:.0f}')} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help=f"default {OUT}, or {QUICK_OUT} with --quick")
    parser.add_argument("--quick", action="store_true", help="tiny smoke run")
    parser.add_argument("--examples", default=",".join(EXAMPLES))
    parser.add_argument("--methods", default="", metavar="LIST",
                        help="also sweep these derivative-free methods (of "
                        f"{', '.join(optimize.METHODS)}) over --populations x --sigmas")
    parser.add_argument("--populations", metavar="LIST", help="population sizes of the sweep "
                        f"(default {SWEEP_GRID['populations']}, --quick "
                        f"{QUICK_SWEEP_GRID['populations']})")
    parser.add_argument("--sigmas", metavar="LIST", help="initial step sizes of the sweep "
                        f"(default {SWEEP_GRID['sigmas']}, --quick {QUICK_SWEEP_GRID['sigmas']})")
    parser.add_argument("--sweep-only", action="store_true",
                        help="run the --methods sweep only (results.json and table.md untouched)")
    args = parser.parse_args()
    settings = QUICK if args.quick else FULL
    grid = QUICK_SWEEP_GRID if args.quick else SWEEP_GRID
    methods = [m for m in args.methods.split(",") if m]
    for m in methods:
        if m not in optimize.METHODS:
            parser.error(f"--methods names {m!r}; expected some of {', '.join(optimize.METHODS)}")
    populations = [int(x) for x in args.populations.split(",")] if args.populations \
        else grid["populations"]
    sigmas = [float(x) for x in args.sigmas.split(",")] if args.sigmas else grid["sigmas"]
    if args.sweep_only and not methods:
        parser.error("--sweep-only needs --methods")
    # A smoke run never overwrites the committed study.
    out = pathlib.Path(args.out or (QUICK_OUT if args.quick else OUT))
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    examples = args.examples.split(",")
    if not args.sweep_only:
        run_study(examples, settings, out, args.quick)
    if methods:
        sweep = []
        for example in examples:
            sweep += run_sweep(example, settings, methods, populations, sigmas)
        record = {"settings": settings, "seed": SEED, "budget_factor": SWEEP_FACTOR,
                  "populations": list(populations), "sigmas": list(sigmas), "rows": sweep,
                  "command": "python experiments/tune_paper.py" + (" --quick" if args.quick
                                                                   else "")
                  + f" --methods {','.join(methods)}"}
        write_json(out, "sweep.json", record)  # undefined numbers as null
        (out / "sweep.md").write_text(sweep_table(sweep), encoding="utf-8")
        print(sweep_table(sweep))
    print(f"total {time.perf_counter() - started:.0f} s")


def run_study(examples, settings: dict, out: pathlib.Path, quick: bool) -> None:
    """The study's table: results.json and table.md in ``out``."""
    started = time.perf_counter()
    rows = []
    for example in examples:
        rows += run_example(example, settings, out)["rows"]
    results = {
        "settings": settings, "seed": SEED, "defuzz": DEFUZZ, "learning_rate": LEARNING_RATE,
        "objective": dataclasses.asdict(OBJECTIVE), "target_sets": TARGET_SETS,
        "total_seconds": time.perf_counter() - started, "rows": rows,
        "command": "python experiments/tune_paper.py" + (" --quick" if quick else ""),
    }
    write_json(out, "results.json", results)  # undefined numbers (no valid run) as null
    (out / "table.md").write_text(markdown_table(rows), encoding="utf-8")
    print(markdown_table(rows))

if __name__ == "__main__":
    main()
