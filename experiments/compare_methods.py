"""Study: the gradient against derivative-free tuners at equal wall time (docs/tuning.md).

For each example (tanh, ellipse) x target set ((a) gains, (b) + scales and membership,
(c) + rules) x seed x method (the gradient and every one of optimize.METHODS), one tuning run
with the same ``time_budget`` (seconds of steps or generations, compilation and validation
excluded: optimize.training.TuningClock), the same training batches (B realisations per
gradient step and per generation, shared by a generation's candidates), the same validation
realisations (per seed) and the same held-out test realisations (one set for every run). The
best-validation values a run had at a few fractions of the budget (its ``history``) are
evaluated on the test set: test MSE and failures against tuning time, median and spread (min,
max) over the seeds. Then the objective's tail: the gradient tuned on the mean MSE against the
gradient tuned on the CVaR (the mean of the worst 10 % of a batch), both judged on the same
test realisations by the mean MSE and by the mean of the worst 10 %.

    python experiments/compare_methods.py                      # the full configuration
    python experiments/compare_methods.py --quick --out /tmp/compare   # smoke run, ~2 min
    python experiments/compare_methods.py --examples tanh --targets a,c --seeds 3 \\
        --budget 30 --test-size 128 --out experiments/results/compare   # a reduced run

The examples, target sets, objective, defuzzifier, training uncertainty, learning rate and the
test stream are tune_paper.py's (imported from it); ``--defuzz`` tunes with another
defuzzifier, ``--test-defuzz`` runs the held-out test with another (a Mamdani centroid for
values tuned on the centre-of-sets surrogate). Each derivative-free method runs with
the population and initial step size of DF_SETTINGS, the gradient with tune_paper.py's
learning rate and the study's batch, unless swept: ``--populations`` x ``--sigmas`` for every
derivative-free method, ``--learning-rates`` x ``--gradient-batches`` x ``--lr-schedules`` x
``--segments`` (truncated backpropagation) x ``--clips`` (the gradient's clipping) for the
gradient, and for the hybrid (a search, then the gradient) also ``--hybrid-searches`` x
``--hybrid-shares``. Of a
swept method, the configuration with the lowest median validation loss at the whole budget is
the one in the main table and the figure (the test set plays no part in the choice); every
configuration is in the sweep table. Writes results.json, table.md and test_mse_vs_time.png
into the output directory, each atomically, after every run (so an interrupted study leaves
what it finished).

    python experiments/compare_methods.py --examples tanh --targets a --seeds 2 --budget 12 \\
        --methods gradient,cmaes,sep_cmaes --populations 8,16 --sigmas 0.05,0.2 \\
        --learning-rates 0.02,0.1 --cvar-targets '' --out /tmp/sweep   # a sweep
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import pathlib
import platform
import subprocess
import sys
import time

import numpy as np
import optax
import tune_paper  # sets float64 before jax is used

import optimize
from jaxauv import outputs
from jaxauv.fuzzy import DEFUZZ_METHODS
from jaxauv.plots import figure
from jaxauv.scenario import paper_scenario
from jaxauv.uncertainty import default_uncertainty
from optimize.setup import TEST_STREAM, prepare_scenario, stream_key
from optimize.training import MAX_STEPS

METHODS = ("gradient", "hybrid", *optimize.METHODS)
# The hybrid: a derivative-free search for the first ``share`` of the budget, then the
# gradient from the search's best values for the rest (both stages with their own settings);
# these are its defaults, swept by --hybrid-searches, --hybrid-shares and, for the search,
# --populations x --sigmas.
HYBRID = {"search": "cmaes", "share": 0.5}
# The keys a hybrid configuration names its search and share by, where not the defaults.
HYBRID_KEYS = ("search", "search_population", "search_sigma", "share")
DF_SETTINGS = {"population": 8, "sigma": 0.1}  # every derivative-free method's default
CLIP = 1.0  # the global norm optimize.default_optimizer clips the gradient to
# Each method's settings unless swept (gradient_batches None: the study's batch).
UNSWEPT = {"populations": (DF_SETTINGS["population"],), "sigmas": (DF_SETTINGS["sigma"],),
           "learning_rates": (tune_paper.LEARNING_RATE,), "gradient_batches": None,
           "lr_schedules": ("constant",), "segments": (0,), "clips": (CLIP,),
           "hybrid_searches": (HYBRID["search"],), "hybrid_shares": (HYBRID["share"],)}
# The gradient's learning-rate schedules: "constant", or "cosine", a cosine decay to
# ``alpha`` times the rate over ``decay_steps`` steps and constant after (100 steps: what the
# constant rate's runs took in 60 s on (c)).
COSINE = {"decay_steps": 100, "alpha": 0.1}
SCHEDULES = ("constant", "cosine")
CVAR = {"cvar_fraction": 0.1, "cvar_weight": 1.0}
TAIL = 0.1  # the worst fraction of the test set whose mean MSE is reported
FULL = {"budget": 60.0, "batch": 8, "train_duration": 80.0, "validation_size": 128,
        "test_size": 256, "seeds": 3, "gradient_validate_every": 5, "search_validate_every": 3,
        "fractions": (0.0, 0.25, 0.5, 1.0), "examples": tune_paper.EXAMPLES,
        "targets": tuple(tune_paper.TARGET_SETS),
        "methods": tuple(m for m in METHODS if m != "hybrid"), "cvar_targets": ("a",),
        "defuzz": tune_paper.DEFUZZ, "test_defuzz": tune_paper.DEFUZZ, **UNSWEPT}
QUICK = {"budget": 3.0, "batch": 2, "train_duration": 20.0, "validation_size": 8,
         "test_size": 8, "seeds": 1, "gradient_validate_every": 2, "search_validate_every": 2,
         "fractions": (0.0, 0.5, 1.0), "examples": ("tanh",), "targets": ("a",),
         "methods": ("gradient", "csa", "random"), "cvar_targets": ("a",),
         "defuzz": tune_paper.DEFUZZ, "test_defuzz": tune_paper.DEFUZZ, **UNSWEPT}
OUT = "experiments/results/compare"
QUICK_OUT = "experiments/results/compare-quick"  # untracked: a smoke run's output


def cpu_name() -> str:
    """The CPU's model name (``lscpu``), or the platform's processor string."""
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in text.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown"


def test_statistics(results: dict) -> dict:
    """``optimize.statistics`` and the mean MSE of the worst ``TAIL`` of the valid runs."""
    stats = optimize.statistics(results)
    mse = np.sort(results["mse"][~results["bad"]])
    k = max(1, math.ceil(TAIL * mse.size)) if mse.size else 0
    stats["mse_worst_tail"] = float(mse[-k:].mean()) if k else None
    return stats


class Study:
    """The study's shared pieces: per example the base scenario and test realisations."""

    def __init__(self, settings: dict):
        self.settings = settings
        self.bases = {e: prepare_scenario(paper_scenario(e, "fuzzy"), settings["defuzz"],
                                          dense_rules=True) for e in settings["examples"]}
        self.test_key = stream_key(tune_paper.SEED, TEST_STREAM)
        self.untuned: dict[str, dict] = {}  # per example: every run's step 0 is the same

    def tune(self, example: str, target: str, method: str, seed: int,
             objective: optimize.Objective, config: dict) -> list[optimize.TuneResult]:
        """One run within the budget (steps or generations without a cap of their own), with
        the method's ``config`` (``configurations``): its stages' results, one for every
        method but the hybrid, whose gradient stage starts from its search's best values."""
        budget = self.settings["budget"]
        if method != "hybrid":
            return [self._stage(example, self.bases[example], target, method, seed, objective,
                                config, budget)]
        search, share = hybrid_search(config)
        first = self._stage(example, self.bases[example], target, search["method"], seed,
                            objective, search, share * budget)
        second = self._stage(example, first.scenario(), target, "gradient", seed, objective,
                             config, (1.0 - share) * budget)
        return [first, second]

    def _stage(self, example: str, base, target: str, method: str, seed: int,
               objective: optimize.Objective, config: dict, budget: float) -> optimize.TuneResult:
        """One tuner's run of ``base`` (the example's, or a first stage's best) for
        ``budget`` seconds, on the example's training uncertainty."""
        s = self.settings
        common = dict(uncertainty=tune_paper.training_uncertainty(self.bases[example]),
                      train_duration=s["train_duration"], validation_duration=s["train_duration"],
                      validation_size=s["validation_size"], time_budget=budget)
        targets = tune_paper.TARGET_SETS[target]
        if method == "gradient":
            return optimize.tune(
                base, targets, objective, gradient_optimizer(config),
                seed, steps=MAX_STEPS, batch_size=config["batch"],
                validation_every=s["gradient_validate_every"],
                segment=config.get("segment"), **common)
        return optimize.tune_derivative_free(
            base, targets, objective, seed, method=method, generations=MAX_STEPS,
            batch_size=s["batch"], validation_every=s["search_validate_every"],
            population=config["population"], sigma=config["sigma"], **common)

    def test(self, example: str, result: optimize.TuneResult, entry: dict) -> dict:
        """Test statistics of the best values of a history ``entry``, run with the test's
        defuzzifier (``test_defuzz``; the tuning's unless set)."""
        tuned = dataclasses.replace(result, best_raw=entry["best_raw"]).scenario()
        tuned = prepare_scenario(tuned, self.settings["test_defuzz"], dense_rules=False)
        results = optimize.held_out(tuned, default_uncertainty(self.bases[example]),
                                    self.test_key, self.settings["test_size"])
        return test_statistics(results)

    def evaluate(self, example: str, stages: list[optimize.TuneResult]) -> list[dict]:
        """The test of the run's best at each fraction of the budget: the last validation at
        or before that time, and at the whole budget the run's last (the first step past it,
        by the tuners' stopping rule). A later stage's clock continues the earlier's. Equal
        bests are tested once, the untuned values once per example."""
        budget = self.settings["budget"]
        history = staged_history(stages)
        points, tested = [], {}
        for f in self.settings["fractions"]:
            i, entry = history[-1] if f >= 1 else [
                (i, e) for i, e in history if e["elapsed_s"] <= f * budget][-1]
            untuned = i == 0 and entry["best_step"] == 0
            key = (i, entry["best_step"])
            if untuned and example in self.untuned:
                tested[key] = self.untuned[example]
            if key not in tested:
                tested[key] = self.test(example, stages[i], entry)
            if untuned:
                self.untuned[example] = tested[key]
            points.append({"fraction": f, "elapsed_s": entry["elapsed_s"], "stage": i,
                           "best_step": entry["best_step"],
                           "best_validation": entry["best_validation"],
                           "test": tested[key]})
        return points


def staged_history(stages: list[optimize.TuneResult]) -> list[tuple[int, dict]]:
    """(stage, entry) of every stage's history in order, each stage's tuning clock
    (``elapsed_s``) continuing the one before it."""
    out, offset = [], 0.0
    for i, result in enumerate(stages):
        out += [(i, dict(e, elapsed_s=e["elapsed_s"] + offset)) for e in result.history]
        offset += result.history[-1]["elapsed_s"]
    return out


def configurations(method: str, settings: dict) -> list[dict]:
    """The settings a method is run with: the gradient's learning rates x batch sizes x
    learning-rate schedules x truncations x clipping norms, a derivative-free method's
    populations x initial step sizes (one each unless swept), the hybrid's gradient settings
    x searches x the searches' populations x step sizes x shares of the budget. A
    configuration names a setting of the schedule, the truncation, the clipping or the
    hybrid's search only where it is not the default (constant; the whole horizon; CLIP;
    HYBRID and DF_SETTINGS)."""
    if method == "hybrid":
        search, share = hybrid_search({})  # the defaults
        defaults = (search["method"], search["population"], search["sigma"], share)
        out = []
        for config, *given in itertools.product(
                configurations("gradient", settings), settings["hybrid_searches"],
                settings["populations"], settings["sigmas"], settings["hybrid_shares"]):
            named = zip(HYBRID_KEYS, given, defaults, strict=True)
            out.append({**config, **{k: v for k, v, d in named if v != d}})
        return out
    if method == "gradient":
        out = []
        for lr, b, schedule, segment, clip in itertools.product(
                settings["learning_rates"], settings["gradient_batches"] or (settings["batch"],),
                settings["lr_schedules"], settings["segments"], settings["clips"]):
            config = {"learning_rate": lr, "batch": b}
            if schedule != "constant":
                config["schedule"] = schedule
            if segment:
                config["segment"] = segment
            if clip != CLIP:
                config["clip"] = clip
            out.append(config)
        return out
    return [{"population": p, "sigma": sg} for p in settings["populations"]
            for sg in settings["sigmas"]]


def hybrid_search(config: dict) -> tuple[dict, float]:
    """A hybrid configuration's search stage (``method``, ``population``, ``sigma``) and the
    share of the budget it runs for."""
    search = {"method": config.get("search", HYBRID["search"]),
              "population": config.get("search_population", DF_SETTINGS["population"]),
              "sigma": config.get("search_sigma", DF_SETTINGS["sigma"])}
    return search, config.get("share", HYBRID["share"])


def gradient_optimizer(config: dict) -> optax.GradientTransformation:
    """A gradient configuration's optimizer: ``optimize.default_optimizer`` at its learning
    rate, with the gradient's global norm clipped to ``clip`` instead of CLIP where it names
    one (0: not clipped)."""
    clip = config.get("clip", CLIP)
    if clip == CLIP:
        return optimize.default_optimizer(learning_rate(config))
    adam = optax.adam(learning_rate(config))
    inner = adam if clip == 0 else optax.chain(optax.clip_by_global_norm(clip), adam)
    return optax.apply_if_finite(inner, max_consecutive_errors=5)


def learning_rate(config: dict):
    """A gradient configuration's learning rate: a number, or an optax schedule."""
    if config.get("schedule", "constant") == "cosine":
        return optax.cosine_decay_schedule(config["learning_rate"], COSINE["decay_steps"],
                                           COSINE["alpha"])
    return config["learning_rate"]


def config_label(config: dict | None) -> str:
    """A run's configuration in a table cell ('lr 0.05, B 8', 'lr 0.1, B 8, cosine, segment
    400', 'pop 8, σ 0.1', or a hybrid's whose search is not the default, 'lr 0.1, B 8 after
    snes (pop 8, σ 0.2) for 75%')."""
    if not config:
        return "default"
    if "learning_rate" in config:
        label = f"lr {config['learning_rate']:g}, B {config['batch']}"
        if "schedule" in config:
            label += f", {config['schedule']}"
        if "segment" in config:
            label += f", segment {config['segment']}"
        if "clip" in config:
            label += ", not clipped" if config["clip"] == 0 else f", clipped to {config['clip']:g}"
        if set(HYBRID_KEYS) & config.keys():
            search, share = hybrid_search(config)
            label += (f" after {search['method']} (pop {search['population']}, "
                      f"σ {search['sigma']:g}) for {share:.0%}")
        return label
    return f"pop {config['population']}, σ {config['sigma']:g}"


def run_record(example, target, method, seed, stages, wall_s, points, objective="mean",
               config=None) -> dict:
    """One run's record: its stages' steps, simulated runs, tuning clock and compile time
    added up, the median global norm of the gradient stage's gradients (None without one),
    and their histories as one (the stage of each entry beside it)."""
    norms = [e["grad_norm"] for r in stages for e in r.log if e.get("grad_norm") is not None]
    return {
        "example": example, "targets": target, "method": method, "seed": seed,
        "objective": objective, "config": config,
        "steps": sum(r.log[-1]["step"] for r in stages),
        "realisation_runs": sum(r.log[-1]["realisation_runs"] for r in stages),
        "tuning_s": staged_history(stages)[-1][1]["elapsed_s"], "wall_s": wall_s,
        "compile_s": sum(e.get("compile_s") or 0.0 for r in stages for e in r.log),
        "tuned_entries": optimize.targets.count(stages[-1].setup.mask),
        "grad_norm": float(np.median(norms)) if norms else None,
        "history": [{"stage": i, **{k: v for k, v in e.items() if k != "best_raw"}}
                    for i, e in staged_history(stages)],
        "points": points,
    }


# --------------------------------------------------------------------------------------------
# Aggregation, table, figure


def _spread(values: list) -> dict:
    values = [v for v in values if v is not None]
    if not values:
        return {"median": None, "min": None, "max": None, "n": 0}
    return {"median": float(np.median(values)), "min": float(min(values)),
            "max": float(max(values)), "n": len(values)}


def aggregate(runs: list[dict], objective: str = "mean") -> list[dict]:
    """Per example x targets x method x configuration x fraction: the best validation loss's
    and the test MSE mean's median and spread over the seeds, the failures summed over them;
    ``selected``: the method's configuration with the lowest median validation loss at the
    whole budget (the test set plays no part in the choice)."""
    groups: dict[tuple, list] = {}
    for r in runs:
        if r["objective"] != objective:
            continue
        for p in r["points"]:
            key = (r["example"], r["targets"], r["method"], config_label(r.get("config")),
                   p["fraction"])
            groups.setdefault(key, []).append((r, p))
    rows = []
    for (example, target, method, label, fraction), items in groups.items():
        tests = [p["test"] for _, p in items]
        rows.append({
            "example": example, "targets": target, "method": method, "config": label,
            "fraction": fraction, "seeds": len(items),
            "validation": _spread([p["best_validation"] for _, p in items]),
            "elapsed_s": _spread([p["elapsed_s"] for _, p in items]),
            "mse": _spread([t["mse_mean"] for t in tests]),
            "mse_worst_tail": _spread([t["mse_worst_tail"] for t in tests]),
            "failures": sum(t["failures"] for t in tests),
            "tested": sum(t["n"] for t in tests),
            "realisation_runs": _spread([r["realisation_runs"] for r, _ in items]),
        })
    last = max((r["fraction"] for r in rows), default=1.0)
    best: dict[tuple, tuple] = {}
    for r in rows:
        v = r["validation"]["median"]
        if r["fraction"] == last and v is not None:
            k = (r["example"], r["targets"], r["method"])
            best[k] = min(best.get(k, (v, r["config"])), (v, r["config"]))
    for r in rows:
        chosen = best.get((r["example"], r["targets"], r["method"]))
        r["selected"] = chosen is None or chosen[1] == r["config"]
    return rows


def _cell(s: dict, digits: str = "{:.3f}") -> str:
    if s["median"] is None:
        return "–"
    return (f"{digits.format(s['median'])} [{digits.format(s['min'])}, "
            f"{digits.format(s['max'])}]")


def markdown_table(rows: list[dict], fractions) -> str:
    """Median test MSE [min, max over seeds] per method (its selected configuration) at each
    fraction of the budget, and the failures at the whole budget, per example and target
    set."""
    rows = [r for r in rows if r["selected"]]
    head = " | ".join(f"test MSE at {f:.0%} [m²]" for f in fractions)
    lines = [f"| example | targets | method | configuration | seeds | {head} | failures | "
             "runs at 100 % |",
             "|---|---|---|---|---|" + "---|" * len(fractions) + "---|---|"]
    index = {(r["example"], r["targets"], r["method"], r["fraction"]): r for r in rows}
    keys = sorted({(r["example"], r["targets"], r["method"], r["config"]) for r in rows},
                  key=lambda k: (k[0], k[1], METHODS.index(k[2])))
    for example, target, method, label in keys:
        cells = [index.get((example, target, method, f)) for f in fractions]
        last = cells[-1]
        lines.append(
            f"| {example} | ({target}) | {method} | {label} | "
            f"{last['seeds'] if last else '–'} | "
            + " | ".join(_cell(c["mse"]) if c else "–" for c in cells)
            + (f" | {last['failures']}/{last['tested']} | "
               f"{_cell(last['realisation_runs'], '{:.0f}')} |" if last else " | – | – |"))
    return "\n".join(lines) + "\n"


def budget_table(rows: list[dict], example: str) -> str:
    """One example at the whole budget: a row per method (its selected configuration), a
    column per target set, each cell the median test MSE [min, max over seeds] and the
    failures of all seeds' test runs; the lowest median of each column in bold."""
    last = max(r["fraction"] for r in rows)
    rows = [r for r in rows if r["selected"] and r["fraction"] == last
            and r["example"] == example]
    targets = sorted({r["targets"] for r in rows})
    cells = {(r["method"], r["targets"]): r for r in rows}
    best = {t: min((r["mse"]["median"] for r in rows if r["targets"] == t
                    and r["mse"]["median"] is not None), default=None) for t in targets}
    lines = [f"| {example}: method | "
             + " | ".join(f"({t}) {tune_paper.TARGET_SETS[t]}" for t in targets) + " |",
             "|---|" + "---|" * len(targets)]
    for method in sorted({r["method"] for r in rows}, key=METHODS.index):
        out = []
        for t in targets:
            r = cells.get((method, t))
            if r is None:
                out.append("–")
                continue
            text = _cell(r["mse"])
            if r["mse"]["median"] is not None and r["mse"]["median"] == best[t]:
                text = f"**{text}**"
            out.append(f"{text} · {r['failures']}/{r['tested']}")
        lines.append(f"| {method} | " + " | ".join(out) + " |")
    return "\n".join(lines) + "\n"


def sweep_table(rows: list[dict]) -> str:
    """Every configuration of every method at the whole budget: the median best validation
    loss (what picks the selected one, marked) and the median test MSE [min, max]."""
    last = max(r["fraction"] for r in rows)
    rows = sorted((r for r in rows if r["fraction"] == last),
                  key=lambda r: (r["example"], r["targets"], METHODS.index(r["method"]),
                                 r["config"]))
    lines = ["| example | targets | method | configuration | seeds | validation loss | "
             "test MSE [m²] | failures | selected |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['example']} | ({r['targets']}) | {r['method']} | {r['config']} | "
            f"{r['seeds']} | {_cell(r['validation'])} | {_cell(r['mse'])} | "
            f"{r['failures']}/{r['tested']} | {'yes' if r['selected'] else ''} |")
    return "\n".join(lines) + "\n"


def cvar_table(runs: list[dict]) -> str:
    """Mean-MSE against CVaR tuning of the gradient, at the whole budget: the test's mean MSE
    and its worst 10 %'s mean, median [min, max] over the seeds, and the failures; the
    mean-MSE runs compared are those with the CVaR runs' configuration (learning rate, batch)."""
    lines = ["| example | targets | tuned on | seeds | test MSE mean [m²] | "
             f"mean of the worst {TAIL:.0%} [m²] | failures |", "|---|---|---|---|---|---|---|"]
    cvar = {(r["example"], r["targets"]): config_label(r.get("config"))
            for r in runs if r["objective"] == "cvar"}
    for (example, target), config in sorted(cvar.items()):
        for objective in ("mean", "cvar"):
            chosen = [r["points"][-1]["test"] for r in runs
                      if (r["example"], r["targets"], r["method"], r["objective"],
                          config_label(r.get("config")))
                      == (example, target, "gradient", objective, config)]
            if not chosen:
                continue
            label = "mean MSE" if objective == "mean" else (
                f"CVaR (worst {CVAR['cvar_fraction']:.0%}, weight {CVAR['cvar_weight']:g})")
            lines.append(
                f"| {example} | ({target}) | {label} | {len(chosen)} | "
                f"{_cell(_spread([t['mse_mean'] for t in chosen]))} | "
                f"{_cell(_spread([t['mse_worst_tail'] for t in chosen]))} | "
                f"{sum(t['failures'] for t in chosen)}/{sum(t['n'] for t in chosen)} |")
    return "\n".join(lines) + "\n"


def mse_figure(rows: list[dict], settings: dict):
    """Test MSE against tuning time: a panel per example x target set, a line per method
    (the median over seeds) with the seeds' min-max band."""
    examples = [e for e in settings["examples"] if any(r["example"] == e for r in rows)]
    targets = [t for t in settings["targets"] if any(r["targets"] == t for r in rows)]
    fig = figure(3.6 * max(len(targets), 1), 2.9 * max(len(examples), 1))
    axes = fig.subplots(max(len(examples), 1), max(len(targets), 1), squeeze=False)
    colors = {m: f"C{i}" for i, m in enumerate(METHODS)}
    for i, example in enumerate(examples):
        for j, target in enumerate(targets):
            ax = axes[i][j]
            for method in METHODS:
                line = sorted((r for r in rows if (r["example"], r["targets"], r["method"])
                               == (example, target, method) and r["selected"]
                               and r["mse"]["median"] is not None),
                              key=lambda r: r["fraction"])
                if not line:
                    continue
                t = [r["fraction"] * settings["budget"] for r in line]
                ax.plot(t, [r["mse"]["median"] for r in line], "o-", color=colors[method],
                        label=method, lw=1.4, ms=3)
                ax.fill_between(t, [r["mse"]["min"] for r in line],
                                [r["mse"]["max"] for r in line], color=colors[method],
                                alpha=0.12, lw=0)
            ax.set_title(f"{example}, ({target}) {tune_paper.TARGET_SETS[target]}", fontsize=8)
            ax.set_xlabel("tuning time [s]", fontsize=8)
            ax.set_ylabel("held-out test MSE [m²]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=len(handles), fontsize=7)
    return fig


def write_outputs(out: pathlib.Path, record: dict, figures: bool) -> None:
    """results.json, table.md and (``figures``) test_mse_vs_time.png, each atomically."""
    s = record["settings"]
    rows = aggregate(record["runs"])
    record["summary"] = rows
    outputs.write_json(out / "results.json", record)
    text = (f"Reduced run: {record['sizes']}\n\n" if record.get("sizes") else "") + \
        markdown_table(rows, s["fractions"])
    for example in sorted({r["example"] for r in rows}):
        text += "\n" + budget_table(rows, example)
    if len({(r["method"], r["config"]) for r in rows}) > len({r["method"] for r in rows}):
        text += "\nThe sweep, at the whole budget:\n\n" + sweep_table(rows)
    if any(r["objective"] == "cvar" for r in record["runs"]):
        text += "\n" + cvar_table(record["runs"])
    outputs.write_text(out / "table.md", text)
    if figures and rows:
        outputs.save_figure(mse_figure(rows, s), out / "test_mse_vs_time.png", dpi=100)


# --------------------------------------------------------------------------------------------
# Driver


def plan(settings: dict) -> list[tuple]:
    """(example, target, method, seed, objective, configuration) of every run: seeds
    outermost, so that an interrupted study has every method (and the CVaR runs) on the seeds
    it finished. The CVaR runs take the gradient's first configuration."""
    runs = []
    for seed in (tune_paper.SEED + i for i in range(settings["seeds"])):
        runs += [(e, t, m, seed, "mean", c) for e in settings["examples"]
                 for t in settings["targets"] for m in settings["methods"]
                 for c in configurations(m, settings)]
        runs += [(e, t, "gradient", seed, "cvar", configurations("gradient", settings)[0])
                 for e in settings["examples"] for t in settings["cvar_targets"]]
    return runs


# The named lists' choices, in their order (the flags' allowed values).
CHOICES = {"examples": tune_paper.EXAMPLES, "targets": tuple(tune_paper.TARGET_SETS),
           "methods": METHODS, "cvar_targets": tuple(tune_paper.TARGET_SETS),
           "lr_schedules": SCHEDULES, "hybrid_searches": optimize.METHODS}
# What every run of one study shares: a study continued with --resume must keep them.
SHARED = ("budget", "batch", "train_duration", "validation_size", "test_size",
          "gradient_validate_every", "search_validate_every", "fractions", "defuzz",
          "test_defuzz")
# The lists a continued study's settings take the union of (its earlier runs' and the new).
UNION = ("examples", "targets", "methods", "cvar_targets", "populations", "sigmas",
         "learning_rates", "lr_schedules", "segments", "clips", "hybrid_searches",
         "hybrid_shares")


def _plain(value):
    """A setting as the script holds it: JSON's lists back to tuples."""
    return tuple(value) if isinstance(value, list) else value


def differences(settings: dict, reference: dict) -> str | None:
    """The settings that differ from ``reference`` (the full configuration, or the quick
    one), as the table's first line says them; None when there are none."""
    changed = {k: _plain(v) for k, v in settings.items() if _plain(v) != reference[k]}
    if not changed:
        return None
    return (", ".join(f"{k} {v}" for k, v in changed.items()) + " (the full configuration: "
            + ", ".join(f"{k} {FULL[k]}" for k in changed) + ")")


def run_key(example, target, method, seed, objective, config) -> tuple:
    return (example, target, method, seed, objective, config_label(config))


def continued(out: pathlib.Path, settings: dict, command: str) -> dict:
    """The record of the study in ``out`` (results.json), to add this command's runs to:
    refused if it ran with other shared settings or on another CPU (its tuning clocks would
    not compare); its lists of examples, targets, methods ... widened by this command's."""
    path = out / "results.json"
    if not path.exists():
        _refuse(f"--resume: {path} does not exist")
    record = json.loads(path.read_text())
    for k in ("defuzz", "test_defuzz"):  # a study from before these settings: tune_paper's
        record["settings"].setdefault(k, record.get("defuzz", tune_paper.DEFUZZ))
    for k, v in UNSWEPT.items():  # and the defaults of sweeps it did not have
        record["settings"].setdefault(k, v)
    for k in SHARED:
        old, new = record["settings"][k], settings[k]
        if _plain(old) != _plain(new):
            _refuse(f"--resume: {path} ran with {k} {old}, this command has {new}")
    if record["cpu"] != cpu_name():
        _refuse(f"--resume: {path} ran on {record['cpu']!r}, this machine is {cpu_name()!r}")
    for k in UNION:
        old = list(record["settings"].get(k) or ())
        union = old + [x for x in settings[k] if x not in old]
        record["settings"][k] = sorted(union, key=CHOICES[k].index) if k in CHOICES else union
    record["settings"]["seeds"] = max(record["settings"]["seeds"], settings["seeds"])
    record["command"] = f"{record['command']}; then {command}"
    record["sizes"] = differences(record["settings"], FULL)
    return record


def run_study(settings: dict, out: pathlib.Path, command: str, sizes: str | None,
              resume: bool = False) -> dict:
    study = Study(settings)
    objectives = {"mean": tune_paper.OBJECTIVE,
                  "cvar": dataclasses.replace(tune_paper.OBJECTIVE, **CVAR)}
    record = continued(out, settings, command) if resume else {
        "settings": settings, "df_settings": DF_SETTINGS, "hybrid": HYBRID,
        "cvar": CVAR, "tail": TAIL,
        "objective": dataclasses.asdict(tune_paper.OBJECTIVE),
        "learning_rate": tune_paper.LEARNING_RATE, "defuzz": settings["defuzz"],
        "target_sets": tune_paper.TARGET_SETS, "test_seed": tune_paper.SEED,
        "cpu": cpu_name(), "command": command, "sizes": sizes, "runs": []}
    done = {run_key(r["example"], r["targets"], r["method"], r["seed"], r["objective"],
                    r.get("config")) for r in record["runs"]}
    todo = [t for t in plan(settings) if run_key(*t) not in done]
    begun = time.perf_counter()
    started = begun - record.get("total_s", 0.0)  # a continued study's total goes on
    for i, (example, target, method, seed, objective, config) in enumerate(todo):
        begin = time.perf_counter()
        stages = study.tune(example, target, method, seed, objectives[objective], config)
        wall = time.perf_counter() - begin
        points = study.evaluate(example, stages)
        record["runs"].append(run_record(example, target, method, seed, stages, wall, points,
                                         objective, config))
        elapsed = time.perf_counter() - started
        eta = (time.perf_counter() - begun) / (i + 1) * (len(todo) - i - 1)
        last = points[-1]["test"]
        print(f"[{i + 1}/{len(todo)}] {example} ({target}) {method} ({config_label(config)}) "
              f"seed {seed} {objective}: "
              f"{record['runs'][-1]['steps']} steps in {wall:.0f} s (tuning "
              f"{record['runs'][-1]['tuning_s']:.1f} s), test MSE "
              f"{last['mse_mean'] if last['mse_mean'] is None else round(last['mse_mean'], 4)}"
              f", {last['failures']} failures; elapsed {elapsed / 60:.1f} min, ETA "
              f"{eta / 60:.1f} min", file=sys.stderr, flush=True)
        write_outputs(out, record, figures=i + 1 == len(todo) or todo[i + 1][3] != seed)
    record["total_s"] = time.perf_counter() - started
    write_outputs(out, record, figures=True)
    return record


def _refuse(message: str) -> None:
    """A bad flag: one line on stderr, exit status 2."""
    print(f"compare_methods.py: {message}", file=sys.stderr)
    sys.exit(2)


def _names(text: str, allowed, flag: str) -> tuple:
    names = tuple(x for x in text.split(",") if x)
    for n in names:
        if n not in allowed:
            _refuse(f"{flag} names {n!r}; expected some of {', '.join(allowed)}")
    return names


def _numbers(text: str, kind, flag: str, zero: bool = False) -> tuple:
    """A comma-separated list of positive numbers of ``kind`` (``zero``: or zero), or a
    refusal."""
    try:
        values = tuple(kind(x) for x in text.split(",") if x)
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) and (v > 0 or zero and v == 0) for v in values):
        bound = ">= 0" if zero else "> 0"
        _refuse(f"{flag} is {text!r}; expected {kind.__name__} values {bound}, comma-separated")
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help=f"default {OUT}, or {QUICK_OUT} with --quick")
    parser.add_argument("--quick", action="store_true", help="smoke run (~2 min)")
    parser.add_argument("--examples", metavar="LIST")
    parser.add_argument("--targets", metavar="LIST", help="of a, b, c")
    parser.add_argument("--methods", metavar="LIST", help=f"of {', '.join(METHODS)}")
    parser.add_argument("--cvar-targets", metavar="LIST",
                        help="target sets of the CVaR comparison ('' for none)")
    parser.add_argument("--seeds", type=int, help="tuning seeds (SEED, SEED + 1, ...)")
    parser.add_argument("--budget", type=float, help="tuning seconds per run")
    parser.add_argument("--test-size", type=int, help="held-out test realisations")
    parser.add_argument("--validation-size", type=int, help="validation realisations")
    parser.add_argument("--batch", type=int, help="training realisations per step/generation")
    parser.add_argument("--populations", metavar="LIST",
                        help="derivative-free population sizes to sweep (default 8)")
    parser.add_argument("--sigmas", metavar="LIST",
                        help="derivative-free initial step sizes to sweep (default 0.1)")
    parser.add_argument("--learning-rates", metavar="LIST",
                        help=f"the gradient's learning rates to sweep (default "
                             f"{tune_paper.LEARNING_RATE})")
    parser.add_argument("--gradient-batches", metavar="LIST",
                        help="the gradient's batch sizes to sweep (default --batch)")
    parser.add_argument("--lr-schedules", metavar="LIST",
                        help=f"the gradient's learning-rate schedules to sweep, of "
                             f"{', '.join(SCHEDULES)} (default constant)")
    parser.add_argument("--segments", metavar="LIST",
                        help="the gradient's truncations to sweep, in samples (0: the whole "
                             "horizon, the default)")
    parser.add_argument("--clips", metavar="LIST",
                        help=f"the global norms the gradient is clipped to, to sweep (0: not "
                             f"clipped; default {CLIP:g}, the default optimizer's)")
    parser.add_argument("--hybrid-searches", metavar="LIST",
                        help=f"the hybrid's first stage, of {', '.join(optimize.METHODS)} "
                             f"(default {HYBRID['search']}; its population and step size "
                             f"from --populations and --sigmas)")
    parser.add_argument("--hybrid-shares", metavar="LIST",
                        help=f"the shares of the budget the hybrid's first stage runs for, "
                             f"in (0, 1) (default {HYBRID['share']})")
    parser.add_argument("--defuzz", metavar="NAME",
                        help=f"the defuzzifier tuned with, of {', '.join(DEFUZZ_METHODS)} "
                             f"(default {tune_paper.DEFUZZ})")
    parser.add_argument("--test-defuzz", metavar="NAME",
                        help="the defuzzifier the held-out test runs with (default --defuzz)")
    parser.add_argument("--fractions", metavar="LIST",
                        help="fractions of the budget at which the bests are tested (0 ... 1)")
    parser.add_argument("--resume", action="store_true",
                        help="add this command's runs to the study in --out (same settings), "
                             "skipping those it has")
    args = parser.parse_args()
    settings = dict(QUICK if args.quick else FULL)
    for name, allowed in CHOICES.items():
        value = getattr(args, name)
        if value is not None:
            settings[name] = _names(value, allowed, "--" + name.replace("_", "-"))
    for name, lo in (("seeds", 1), ("test_size", 1), ("validation_size", 1), ("batch", 1)):
        value = getattr(args, name)
        if value is not None:
            if value < lo:
                _refuse(f"--{name.replace('_', '-')} is {value}; expected an integer >= {lo}")
            settings[name] = value
    for name, kind in (("populations", int), ("sigmas", float), ("learning_rates", float),
                       ("gradient_batches", int), ("segments", int), ("clips", float)):
        value = getattr(args, name)
        if value is not None:
            settings[name] = _numbers(value, kind, "--" + name.replace("_", "-"),
                                      zero=name in ("segments", "clips"))
    if args.hybrid_shares is not None:
        shares = _numbers(args.hybrid_shares, float, "--hybrid-shares")
        if not all(v < 1 for v in shares):
            _refuse(f"--hybrid-shares is {args.hybrid_shares!r}; expected numbers in (0, 1), "
                    "comma-separated")
        settings["hybrid_shares"] = shares
    if args.fractions is not None:
        try:
            fractions = tuple(sorted(float(x) for x in args.fractions.split(",") if x))
        except ValueError:
            fractions = ()
        if not fractions or not all(0 <= f <= 1 for f in fractions):
            _refuse(f"--fractions is {args.fractions!r}; expected numbers in 0 ... 1, "
                    "comma-separated")
        settings["fractions"] = fractions
    for name in ("defuzz", "test_defuzz"):
        value = getattr(args, name)
        if value is not None:
            if value not in DEFUZZ_METHODS:
                _refuse(f"--{name.replace('_', '-')} is {value!r}; expected one of "
                        f"{', '.join(DEFUZZ_METHODS)}")
            settings[name] = value
    if args.defuzz is not None and args.test_defuzz is None:
        settings["test_defuzz"] = args.defuzz
    if args.budget is not None:
        if not (math.isfinite(args.budget) and args.budget > 0):
            _refuse(f"--budget is {args.budget!r}; expected seconds > 0")
        settings["budget"] = args.budget
    sizes = differences(settings, QUICK if args.quick else FULL)
    out = pathlib.Path(args.out or (QUICK_OUT if args.quick else OUT))
    out.mkdir(parents=True, exist_ok=True)
    command = "python experiments/compare_methods.py " + " ".join(sys.argv[1:])
    record = run_study(settings, out, command.strip(), sizes, args.resume)
    print(markdown_table(record["summary"], settings["fractions"]))
    print(f"total {record['total_s']:.0f} s")


if __name__ == "__main__":
    main()
