"""A derivative-free baseline: a (μ/μ_w, λ) evolution strategy with cumulative step-size
adaptation (CSA), over the same targets and raw parameters as ``tune``.

This is CMA-ES without the covariance update (Hansen, *The CMA Evolution Strategy: A
Tutorial*, 2016, eqs. 41–44 with C = I), which suits the hundreds of raw parameters a rule
base has: the covariance would need far more generations than the budget allows. Each
generation draws λ candidates m + σ·z, runs every one on the same M fresh training
realisations (common random numbers make the ranking less noisy), and moves the mean to the
weighted mean of the best μ. Diverged runs count as the objective's penalty, which the ES,
unlike the gradient, sees directly.

The budget is counted in simulated realisation runs of the training horizon, as ``tune``'s
``steps × batch_size``, so the two can be compared at equal simulation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv.progress import CompileTimer
from jaxauv.scenario import Scenario
from jaxauv.uncertainty import UncertaintySpec
from optimize.objective import Objective, population_losses
from optimize.targets import combine, count, partition
from optimize.training import (
    TuneResult,
    _progress,
    make_setup,
    validate,
    validation_row,
)


def _flat_index(mask: dict) -> dict[str, np.ndarray]:
    return {n: np.flatnonzero(np.asarray(m)) for n, m in mask.items()}


def _to_vector(tree: dict, index: dict) -> np.ndarray:
    return np.concatenate([np.asarray(tree[n]).ravel()[i] for n, i in index.items()])


def _from_vectors(vectors: np.ndarray, template: dict, index: dict) -> dict:
    """A tree of stacked candidates (P, ...) from vectors (P, d), template values elsewhere."""
    out, offset = {}, 0
    for n, i in index.items():
        flat = np.asarray(template[n]).ravel()
        leaf = np.broadcast_to(flat, (len(vectors), flat.size)).copy()
        leaf[:, i] = vectors[:, offset:offset + len(i)]
        offset += len(i)
        out[n] = jnp.asarray(leaf.reshape((len(vectors),) + np.shape(template[n])))
    return out


def evolution_strategy(
    scenario: Scenario,
    targets: str | Iterable[str] = "gains",
    objective: Objective | None = None,
    key: jax.Array | int = 0,
    *,
    budget: int,
    population: int = 8,
    realisations: int = 8,
    sigma: float = 0.1,
    uncertainty: UncertaintySpec | None = None,
    validation_uncertainty: UncertaintySpec | None = None,
    train_duration: float | None = None,
    validation_duration: float | None = None,
    validation_size: int = 256,
    validation_every: int = 2,
    defuzz: str | None = None,
    rules: str = "value",
    progress=None,
) -> TuneResult:
    """Tune ``targets`` with a (μ/μ_w, λ)-ES within ``budget`` simulated realisation runs.

    Args:
        scenario, targets, objective, key, uncertainty, validation_uncertainty,
        train_duration, validation_duration, validation_size, defuzz, rules: as ``tune``'s
            (same streams: the same key gives the same validation realisations).
        budget: realisation runs of the training horizon, e.g. ``steps * batch_size`` of the
            gradient run it is compared with; generations = budget // (population ×
            realisations).
        population: λ candidates per generation (μ = λ // 2 are recombined).
        realisations: M training realisations per generation, shared by its candidates.
        sigma: initial step size in raw units (0.1 ≈ a 10 % change of a log-scaled gain).
        validation_every: validate the mean every k generations (and before the first).

    Returns:
        A ``TuneResult`` (``method = "es"``) whose log rows are generations; ``step`` counts
        generations and ``realisation_runs`` the budget used so far.
    """
    objective = objective if objective is not None else Objective()
    setup = make_setup(
        scenario, targets, objective, key, uncertainty=uncertainty,
        validation_uncertainty=validation_uncertainty, train_duration=train_duration,
        validation_duration=validation_duration, validation_size=validation_size,
        defuzz=defuzz, rules=rules,
    )
    d = count(setup.mask)
    if d == 0:
        raise ValueError(f"targets {targets!r} select nothing to tune")
    generations = budget // (population * realisations)
    if generations < 1:
        raise ValueError(f"budget {budget!r} runs is less than one generation of "
                         f"{population} candidates x {realisations} realisations")

    # Recombination weights and CSA constants (Hansen 2016, Table 1).
    mu = population // 2
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    mu_eff = 1.0 / np.sum(w**2)
    c_sigma = (mu_eff + 2.0) / (d + mu_eff + 5.0)
    d_sigma = 1.0 + 2.0 * max(0.0, math.sqrt((mu_eff - 1.0) / (d + 1.0)) - 1.0) + c_sigma
    chi_d = math.sqrt(d) * (1.0 - 1.0 / (4.0 * d) + 1.0 / (21.0 * d * d))

    initial_raw = setup.space.encode()
    trainable, frozen = partition(initial_raw, setup.mask)
    index = _flat_index(setup.mask)
    mean = _to_vector(trainable, index)
    path = np.zeros(d)
    rng = np.random.default_rng(np.asarray(setup.key_data).astype(np.uint64))
    report = _progress(progress, generations)

    log: list[dict] = []
    started = time.perf_counter()
    as_tree = lambda v: {n: x[0] for n, x in _from_vectors(v[None], trainable, index).items()}  # noqa: E731
    best_tree = current = as_tree(mean)
    with CompileTimer() as timer:
        results = validate(setup, current, frozen)
    compile_s = timer.seconds  # excluded from the reported time per generation
    before = best_results = results
    row = {"step": 0, "realisation_runs": 0, **validation_row(results, objective)}
    best_step, best_val = 0, row["val_loss"]
    row["elapsed_s"] = time.perf_counter() - started
    log.append(row)

    for g in range(generations):
        with CompileTimer() as timer:
            z = rng.standard_normal((population, d))
            candidates = _from_vectors(mean + sigma * z, trainable, index)
            batch = setup.train_batch(g * realisations, realisations)
            losses, _, bad = population_losses(candidates, frozen, setup.mask, setup.space, batch,
                                               objective)
            losses = np.asarray(losses)
            order = np.argsort(losses, kind="stable")[:mu]
            step = w @ z[order]
            mean = mean + sigma * step
            path = (1.0 - c_sigma) * path + math.sqrt(c_sigma * (2.0 - c_sigma) * mu_eff) * step
            sigma *= math.exp((c_sigma / d_sigma) * (np.linalg.norm(path) / chi_d - 1.0))
            row = {
                "step": g + 1,
                "train_loss": float(losses[order[0]]),
                "train_failures": int(np.asarray(bad)[order[0]].sum()),
                "realisation_runs": (g + 1) * population * realisations,
            }
            if (g + 1) % validation_every == 0 or g + 1 == generations:
                current = as_tree(mean)
                results = validate(setup, current, frozen)
                row.update(validation_row(results, objective))
                if row["val_loss"] < best_val:
                    best_step, best_val = g + 1, row["val_loss"]
                    best_tree, best_results = current, results
        compile_s += timer.seconds
        row["elapsed_s"] = time.perf_counter() - started
        log.append(row)
        if report is not None:
            running = max(row["elapsed_s"] - compile_s, 1e-9)
            report(row, (best_step, best_val), running / (g + 1),
                   row["realisation_runs"] / running)

    return TuneResult(
        setup=setup,
        initial_raw=initial_raw,
        best_raw=combine(best_tree, frozen, setup.mask),
        final_raw=combine(as_tree(mean), frozen, setup.mask),
        best_step=best_step,
        best_validation=best_val,
        log=log,
        validation_before=before,
        validation_best=best_results,
        method="es",
    )
