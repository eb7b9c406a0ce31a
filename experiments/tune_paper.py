"""Study: gradient tuning of the paper's fuzzy PID with an inaccurate model (issue 5).

From the paper-style defaults (SPEC §8), on the tanh (case-1 model) and ellipse (case-2 model)
examples, tune (a) the initial gains, (b) gains + fuzzy scales + membership functions,
(c) (b) + rule consequents; compare with the untuned fuzzy PID, with a derivative-free
evolution strategy at the same number of simulated training runs, and with PID 1 (nominal,
exact model), all on the same held-out realisations of the full horizon.

    python experiments/tune_paper.py                 # ~15 min on 2 cores
    python experiments/tune_paper.py --quick --out /tmp/tuning   # smoke run, ~3 min

Design (the library does the work: optimize.tune, optimize.evolution_strategy,
optimize.held_out):

- the tuned controller uses the smooth centre-of-sets defuzzifier (SPEC §5's surrogate) on
  the paper's triangular sets, trained and evaluated as such; the paper's Mamdani centroid
  is reported untuned beside it;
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
from optimize.training import TEST_STREAM, prepare_scenario, stream_key  # noqa: E402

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
            "validation_before": optimize.training.validation_row(result.validation_before),
            "validation_best": optimize.training.validation_row(result.validation_best),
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
    args = parser.parse_args()
    settings = QUICK if args.quick else FULL
    # A smoke run never overwrites the committed study.
    out = pathlib.Path(args.out or (QUICK_OUT if args.quick else OUT))
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rows = []
    for example in args.examples.split(","):
        rows += run_example(example, settings, out)["rows"]
    results = {
        "settings": settings, "seed": SEED, "defuzz": DEFUZZ, "learning_rate": LEARNING_RATE,
        "objective": dataclasses.asdict(OBJECTIVE), "target_sets": TARGET_SETS,
        "total_seconds": time.perf_counter() - started, "rows": rows,
        "command": "python experiments/tune_paper.py" + (" --quick" if args.quick else ""),
    }
    write_json(out, "results.json", results)  # undefined numbers (no valid run) as null
    (out / "table.md").write_text(markdown_table(rows), encoding="utf-8")
    print(markdown_table(rows))
    print(f"total {results['total_seconds']:.0f} s")


if __name__ == "__main__":
    main()
