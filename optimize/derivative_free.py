"""Derivative-free tuning over the same targets, raw parameters, realisations and validation
as ``tune``: a hand-written CSA evolution strategy, random search, and evosax's CMA-ES,
separable CMA-ES, SNES and OpenAI-ES.

Every method is an ask/tell search on the vector of tuned raw entries (``optimize.targets``:
logarithms of gains and scales, unconstrained encodings of centres, widths and rules, so any
candidate is a valid controller). A generation asks for P candidates, runs every one on the
same B fresh training realisations (training batch g is realisations g·B … (g+1)·B − 1 of the
training stream, as the gradient's step g; common random numbers make the ranking less noisy),
and tells the method their objective values. A diverged realisation counts as the objective's
penalty, which a derivative-free method, unlike the gradient, sees directly.

Every ``validation_every`` generations (and before the first) the method's current point is
validated on the fixed unseen realisations of ``tune``'s validation stream and the best kept;
then the method's state, the best point and the log are written atomically to
``out/checkpoint.npz``, so a resumed run continues bit for bit. The budget is counted in
simulated training realisation runs, P·B per generation, as ``tune``'s B per step.

The methods (``METHODS``):

- ``csa``: a (μ/μ_w, λ) evolution strategy with cumulative step-size adaptation (Hansen, *The
  CMA Evolution Strategy: A Tutorial*, 2016, eqs. 41–44 with C = I): CMA-ES without the
  covariance update, which suits the hundreds of raw parameters a rule base has; its current
  point is the mean.
- ``random``: candidates drawn around the initial point, x₀ + σ·z, every generation afresh; its
  current point is the generation's best candidate on its training batch.
- ``cmaes``, ``sep_cmaes``, ``snes``, ``openes``: ``evosax.algorithms.CMA_ES``, ``Sep_CMA_ES``,
  ``SNES`` and ``Open_ES`` (the optional ``baselines`` dependency), with evosax's default
  hyper-parameters except the initial step size σ; OpenAI-ES (whose σ stays fixed) moves its
  mean with Adam at ``OPENES_LEARNING_RATE``. Their current point is the distribution's mean.
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import pathlib
import time
from collections.abc import Callable, Iterable

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import outputs
from jaxauv.progress import CompileTimer, duration, significant
from jaxauv.scenario import Scenario
from jaxauv.uncertainty import MAX_N, UncertaintySpec
from optimize import checkpoint as ckpt
from optimize.objective import Objective, population_losses
from optimize.setup import (
    _check_counts,
    _validation_template,
    check_batch_memory,
    make_setup,
    penalty_part,
    stream_key,
    validate,
    validation_row,
)
from optimize.targets import combine, count, partition
from optimize.training import (
    CHECKPOINT_FILE,
    LOG_FIELDS,
    LOG_FILE,
    MAX_STEPS,
    TuneResult,
    TuningClock,
    _checked_state,
    _fields,
    _note,
    _progress,
    _validations,
    check_fingerprint,
    check_not_behind,
    check_time_budget,
    end_step,
    note_resume,
    write_log,
)

EVOSAX_METHODS = {"cmaes": "CMA_ES", "sep_cmaes": "Sep_CMA_ES", "snes": "SNES",
                  "openes": "Open_ES"}
METHODS = ("csa", "random", *EVOSAX_METHODS)
"""The derivative-free methods of ``tune_derivative_free`` (the last four need evosax)."""
SEARCH_STREAM = 3  # the key stream of the methods' own sampling (training 0, validation 1, test 2)
OPENES_LEARNING_RATE = 0.05  # Adam on the raw parameters, as tune's default
BASELINES_HINT = 'pip install "jaxauv[baselines]"'
# sigma: the method's step size after the generation (the mean over entries where it is a
# vector); population_loss: the mean over the generation's candidates of their batch loss.
DF_LOG_FIELDS = (*LOG_FIELDS, "sigma", "population_loss")


def import_evosax(method: str):
    """The ``evosax`` module, or ``ImportError`` saying how to install it."""
    try:
        import evosax
        import evosax.algorithms  # noqa: F401
    except ImportError:
        raise ImportError(f"method {method!r} needs evosax, which is not installed: "
                          f"{BASELINES_HINT}") from None
    return evosax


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


def _numpy(tree):
    """Every leaf a NumPy array: the same inputs to the compiled steps whether a state comes
    from the previous generation or from a checkpoint, so a resume is bit for bit."""
    return jax.tree_util.tree_map(np.asarray, tree)


# --------------------------------------------------------------------------------------------
# The methods: init(x0) -> state; ask(state, g) -> (candidates (P, d), state, aux);
# tell(state, candidates, aux, losses, g) -> state; point(state) -> (d,); step_size(state).


class CSA:
    """(μ/μ_w, λ)-ES with cumulative step-size adaptation, μ = λ // 2 (Hansen 2016, Table 1).

    Its normal draws come from a NumPy generator seeded by the run's key; its state (mean,
    evolution path, σ) is arrays, the generator's state is checkpointed beside them.
    """

    def __init__(self, dim: int, population: int, sigma: float, key_data: np.ndarray):
        self.dim, self.population, self.sigma = dim, population, sigma
        self.mu = population // 2
        w = np.log(self.mu + 0.5) - np.log(np.arange(1, self.mu + 1))
        self.weights = w / w.sum()
        mu_eff = 1.0 / np.sum(self.weights**2)
        self.mu_eff = mu_eff
        self.c_sigma = (mu_eff + 2.0) / (dim + mu_eff + 5.0)
        self.d_sigma = (1.0 + 2.0 * max(0.0, math.sqrt((mu_eff - 1.0) / (dim + 1.0)) - 1.0)
                        + self.c_sigma)
        self.chi_d = math.sqrt(dim) * (1.0 - 1.0 / (4.0 * dim) + 1.0 / (21.0 * dim * dim))
        self.rng = np.random.default_rng(np.asarray(key_data).astype(np.uint64))

    def settings(self) -> dict:
        return {}

    def init(self, x0: np.ndarray) -> dict:
        return {"mean": np.asarray(x0, float), "path": np.zeros(self.dim),
                "sigma": np.asarray(float(self.sigma))}

    def ask(self, state, generation):
        z = self.rng.standard_normal((self.population, self.dim))
        return state["mean"] + state["sigma"] * z, state, z

    def tell(self, state, candidates, z, losses, generation) -> dict:
        sigma = float(state["sigma"])
        order = np.argsort(losses, kind="stable")[:self.mu]
        step = self.weights @ z[order]
        mean = state["mean"] + sigma * step
        path = (1.0 - self.c_sigma) * state["path"] + math.sqrt(
            self.c_sigma * (2.0 - self.c_sigma) * self.mu_eff) * step
        sigma *= math.exp((self.c_sigma / self.d_sigma) * (np.linalg.norm(path) / self.chi_d
                                                           - 1.0))
        return {"mean": mean, "path": path, "sigma": np.asarray(sigma)}

    def point(self, state) -> np.ndarray:
        return state["mean"]

    def step_size(self, state) -> float:
        return float(state["sigma"])

    def rng_state(self):
        return self.rng.bit_generator.state

    def restore_rng(self, saved, path) -> None:
        try:
            self.rng.bit_generator.state = saved
        except (TypeError, ValueError, KeyError) as err:
            raise ckpt.CheckpointError(f"{path}: its rng state cannot be restored ({err}); "
                                       "it cannot be resumed") from None


class RandomSearch:
    """Candidates x₀ + σ·z around the initial point, drawn afresh each generation from the
    run's search stream; the current point is the last generation's best candidate."""

    def __init__(self, dim: int, population: int, sigma: float, key: jax.Array):
        self.dim, self.population, self.sigma, self.key = dim, population, sigma, key

    def settings(self) -> dict:
        return {}

    def init(self, x0: np.ndarray) -> dict:
        x0 = np.asarray(x0, float)
        return {"centre": x0, "point": x0.copy()}

    def ask(self, state, generation):
        z = np.asarray(jax.random.normal(jax.random.fold_in(self.key, generation),
                                         (self.population, self.dim)))
        return state["centre"] + self.sigma * z, state, None

    def tell(self, state, candidates, aux, losses, generation) -> dict:
        best = int(np.argsort(losses, kind="stable")[0])
        return {"centre": state["centre"], "point": np.array(candidates[best])}

    def point(self, state) -> np.ndarray:
        return state["point"]

    def step_size(self, state) -> float:
        return float(self.sigma)


class Evosax:
    """An evosax distribution-based algorithm on the flat vector of tuned entries, with its
    explicit ``params`` (evosax's defaults, σ set) and a key per generation."""

    def __init__(self, method: str, dim: int, population: int, sigma: float, key: jax.Array):
        self.algorithm, self.params, self.version = _evosax_algorithm(method, dim, population,
                                                                      sigma)
        self.method, self.key = method, key

    def settings(self) -> dict:
        extra = {"learning_rate": OPENES_LEARNING_RATE} if self.method == "openes" else {}
        return {"evosax": self.version, **extra}

    def init(self, x0: np.ndarray):
        return _numpy(self.algorithm.init(self.key, jnp.asarray(x0, float), self.params))

    def ask(self, state, generation):
        key = jax.random.fold_in(self.key, generation)
        candidates, state = self.algorithm.ask(key, state, self.params)
        return np.asarray(candidates), state, key

    def tell(self, state, candidates, key, losses, generation):
        state, _ = self.algorithm.tell(key, jnp.asarray(candidates), jnp.asarray(losses),
                                       state, self.params)
        return _numpy(state)

    def point(self, state) -> np.ndarray:
        return np.asarray(state.mean)

    def step_size(self, state) -> float:
        return float(np.mean(state.std))


@functools.lru_cache(maxsize=32)
def _evosax_algorithm(method: str, dim: int, population: int, sigma: float):
    """(algorithm, params, evosax version); one algorithm object per setting, so that its
    compiled ask and tell (static in the algorithm) serve every run of a process."""
    import optax

    evosax = import_evosax(method)
    cls = getattr(evosax.algorithms, EVOSAX_METHODS[method])
    solution = jnp.zeros(dim)
    if method == "openes":
        algorithm = cls(population, solution, optimizer=optax.adam(OPENES_LEARNING_RATE),
                        std_schedule=optax.constant_schedule(sigma))
        params = algorithm.default_params
    else:
        algorithm = cls(population, solution)
        params = algorithm.default_params.replace(std_init=jnp.asarray(sigma))
    return algorithm, params, importlib.metadata.version("evosax")


def make_method(method: str, dim: int, population: int, sigma: float, key_data: np.ndarray):
    """The ask/tell object of ``method`` (one of ``METHODS``) on ``dim`` tuned entries."""
    key = stream_key(jax.random.wrap_key_data(jnp.asarray(key_data)), SEARCH_STREAM)
    if method == "csa":
        return CSA(dim, population, sigma, key_data)
    if method == "random":
        return RandomSearch(dim, population, sigma, key)
    return Evosax(method, dim, population, sigma, key)


def _check_method(method, population, sigma) -> None:
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; expected one of {', '.join(METHODS)}")
    _check_counts(population=(population, 2, MAX_N))
    if method == "openes" and population % 2:
        raise ValueError(f"population is {population}; expected an even number for 'openes' "
                         "(its candidates come in mirrored pairs)")
    if isinstance(sigma, bool) or not (isinstance(sigma, (int, float, np.number))
                                       and math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma is {sigma!r}; expected a step size > 0 in raw units")


# --------------------------------------------------------------------------------------------
# The driver


def tune_derivative_free(
    scenario: Scenario,
    targets: str | Iterable[str] = "gains",
    objective: Objective | None = None,
    key: jax.Array | int = 0,
    *,
    method: str = "csa",
    generations: int = 100,
    population: int = 8,
    batch_size: int = 16,
    sigma: float = 0.1,
    uncertainty: UncertaintySpec | None = None,
    validation_uncertainty: UncertaintySpec | None = None,
    train_duration: float | None = None,
    validation_duration: float | None = None,
    validation_size: int = 256,
    validation_every: int = 10,
    defuzz: str | None = None,
    rules: str = "value",
    out: str | pathlib.Path | None = None,
    resume: bool = False,
    progress: bool | Callable | None = None,
    callback: Callable[[dict], None] | None = None,
    time_budget: float | None = None,
) -> TuneResult:
    """Tune ``targets`` of ``scenario`` with a derivative-free ``method``.

    Args:
        scenario, targets, objective, key, uncertainty, validation_uncertainty,
        train_duration, validation_duration, validation_size, defuzz, rules, out, resume,
        progress, callback, time_budget: as ``tune``'s (same streams: the same key gives the
            same training batches and validation realisations; the budget counts generations'
            seconds without compilation or validation).
        method: one of ``METHODS``: ``"csa"``, ``"random"``, ``"cmaes"``, ``"sep_cmaes"``,
            ``"snes"``, ``"openes"`` (the last four need evosax).
        generations: generations to run (a resumed run may ask for more).
        population: P candidates per generation (>= 2; even for ``"openes"``).
        batch_size: B training realisations per generation, shared by its candidates.
        sigma: initial step size in raw units (0.1 ≈ a 10 % change of a log-scaled gain); the
            fixed one of ``"openes"`` and ``"random"``.
        validation_every: validate the current point, keep the best and checkpoint every k
            generations (and at the last).

    Returns:
        A ``TuneResult`` (``method`` set) whose log rows are generations (``DF_LOG_FIELDS``):
        ``step`` counts generations, ``realisation_runs`` the P·B runs per generation so far,
        ``train_loss`` is the generation's best candidate's batch loss.

    Raises:
        ValueError: bad settings, or a checkpoint from a different setup or method.
        ImportError: an evosax method without evosax installed.
    """
    _check_counts(generations=(generations, 0, MAX_STEPS), batch_size=(batch_size, 1, MAX_N),
                  validation_every=(validation_every, 1, MAX_STEPS))
    _check_method(method, population, sigma)
    check_time_budget(time_budget)
    if method in EVOSAX_METHODS:
        import_evosax(method)  # before anything is compiled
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
    check_batch_memory("population x batch_size", population * batch_size, setup.train_base,
                       setup.train_spec)
    out_dir = pathlib.Path(out) if out is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        outputs.remove_temporaries(out_dir, (CHECKPOINT_FILE, LOG_FILE))
    strategy = make_method(method, d, population, float(sigma), setup.key_data)
    run = _SearchRun(setup, strategy, method=method, generations=generations,
                     population=population, sigma=float(sigma), batch_size=batch_size,
                     validation_every=validation_every, out_dir=out_dir, callback=callback,
                     time_budget=time_budget)
    if resume and run.path is not None and run.path.exists():
        run.restore(validation_size)
    run.start(_progress(progress, generations, batch_size, objective))
    if run.state["step"] == 0 and not run.state["log"]:
        run.first_validation()
    while run.state["step"] < generations and not run.clock.spent():
        run.generation(run.state["step"])
    return run.result()


class _SearchRun:
    """The state of one ``tune_derivative_free`` call as it runs: the method's state, the best
    point so far, the log and checkpoint state, and this session's timings (without
    compilation)."""

    def __init__(self, setup, strategy, *, method: str, generations: int, population: int,
                 sigma: float, batch_size: int, validation_every: int,
                 out_dir: pathlib.Path | None, callback: Callable[[dict], None] | None,
                 time_budget: float | None = None) -> None:
        self.setup, self.objective, self.strategy, self.method = (setup, setup.objective,
                                                                  strategy, method)
        self.generations, self.population, self.batch_size = generations, population, batch_size
        self.validation_every, self.out_dir, self.callback = validation_every, out_dir, callback
        self.runs = population * batch_size  # per generation
        self.initial_raw = setup.space.encode()
        self.trainable, self.frozen = partition(self.initial_raw, setup.mask)
        self.index = _flat_index(setup.mask)
        self.es_state = strategy.init(_to_vector(self.trainable, self.index))
        self.state = {"step": 0, "best_step": 0, "best_validation": math.inf, "log": [],
                      "elapsed": 0.0}
        self.best = self.as_tree(strategy.point(self.es_state))
        self.validation_before = self.validation_best = None
        self.path = out_dir / CHECKPOINT_FILE if out_dir is not None else None
        self.fingerprint = setup.fingerprint() | {
            "method": method, "population": population, "sigma": sigma,
            "batch_size": batch_size, "validation_every": validation_every,
            "method_settings": strategy.settings(),
        }
        self.timing = {"steps": 0, "step_s": 0.0, "validations": 0, "validation_s": 0.0}
        self.clock = TuningClock(time_budget)

    def as_tree(self, vector: np.ndarray) -> dict:
        """The tuned entries' tree of one vector (d,)."""
        return {n: x[0] for n, x in _from_vectors(vector[None], self.trainable,
                                                    self.index).items()}

    def restore(self, validation_size: int) -> None:
        """Continue from the checkpoint at ``self.path`` (of this same setup and method)."""
        path = self.path
        template_val = _validation_template(validation_size)
        meta = ckpt.read_meta(path)
        check_fingerprint(meta["fingerprint"], self.fingerprint, path)
        trees, meta = ckpt.load(path, {
            "strategy": self.es_state, "best": self.best,
            "validation_before": template_val, "validation_best": template_val,
            "history_best": self.clock.templates(meta, self.best),
        }, finite=("best",))
        self.state = _checked_state(meta["state"], path)
        self.clock.restore(meta, trees["history_best"], self.state["log"], path)
        check_not_behind(self.generations, self.state["step"], "generations", "generation", path)
        self.es_state, self.best = _numpy(trees["strategy"]), trees["best"]
        if isinstance(self.strategy, CSA):
            self.strategy.restore_rng(meta.get("rng"), path)
        self.validation_before = {k: np.asarray(v) for k, v in trees["validation_before"].items()}
        self.validation_best = {k: np.asarray(v) for k, v in trees["validation_best"].items()}

    def start(self, report) -> None:
        """Start the clock (counting a resumed run's earlier time) and the progress report."""
        self.report = report
        self.started = time.perf_counter() - self.state["elapsed"]
        note_resume(report, self.state, self.path, "generation", self.generations)

    def save(self) -> None:
        if self.out_dir is None:
            return
        self.state["elapsed"] = time.perf_counter() - self.started
        meta = {"fingerprint": self.fingerprint, "state": self.state,
                "clock": self.clock.meta()}
        if isinstance(self.strategy, CSA):
            meta["rng"] = self.strategy.rng_state()
        ckpt.save(self.path, {
            "strategy": self.es_state, "best": self.best,
            "validation_before": _fields(self.validation_before),
            "validation_best": _fields(self.validation_best),
            "history_best": self.clock.bests,
        }, meta)
        write_log(self.out_dir / LOG_FILE, self.state["log"], DF_LOG_FIELDS)

    def remaining(self, step: int) -> float:
        """Seconds left after ``step``: its mean generation and validation times, to come."""
        timing = self.timing
        if not timing["steps"]:
            return math.nan
        per_validation = timing["validation_s"] / max(timing["validations"], 1)
        return ((self.generations - step) * timing["step_s"] / timing["steps"]
                + _validations(step, self.generations, self.validation_every) * per_validation)

    def record(self, row: dict) -> None:
        row["elapsed_s"] = time.perf_counter() - self.started
        self.state["log"].append(row)
        if self.report is not None:
            timing = self.timing
            per = timing["step_s"] / timing["steps"] if timing["steps"] else math.nan
            self.report(row, (self.state["best_step"], self.state["best_validation"]), per,
                        self.runs / per if per > 0 else math.nan, self.remaining(row["step"]))
        if self.callback is not None:
            self.callback(row)

    def validate_now(self, row: dict) -> float:
        """Validate the method's current point; returns the seconds spent compiling."""
        begin = time.perf_counter()
        current = self.as_tree(self.strategy.point(self.es_state))
        with CompileTimer() as compiling:
            results = validate(self.setup, current, self.frozen)
        self.timing["validations"] += 1
        self.timing["validation_s"] += time.perf_counter() - begin - compiling.seconds
        row.update(validation_row(results, self.objective))
        if self.validation_before is None:
            self.validation_before = results
        if row["val_loss"] < self.state["best_validation"]:
            self.state["best_validation"], self.state["best_step"] = row["val_loss"], row["step"]
            self.best, self.validation_best = current, results
        self.clock.validated(row, self.state, self.best)
        return compiling.seconds

    def first_validation(self) -> None:
        """Generation 0: validate the initial point, log and checkpoint it."""
        row = {"step": 0, "realisation_runs": 0,
               "sigma": self.strategy.step_size(self.es_state)}
        n_val = int(self.setup.validation_batch.initial_state.shape[0])
        _note(self.report, f"compiling the validation ({n_val} realisations of "
                           f"{self.setup.validation_base.n_samples} samples) ...")
        row["compile_s"] = self.validate_now(row)
        self.record(row)
        self.save()

    def generation(self, g: int) -> None:
        """Generation g + 1 on training batch g; validate and checkpoint when it is due."""
        setup, strategy, batch_size, timing = (self.setup, self.strategy, self.batch_size,
                                               self.timing)
        first = timing["steps"] == 0
        if first:
            _note(self.report, f"compiling the {self.method} generation ({self.population} "
                               f"candidates x {batch_size} realisations of "
                               f"{setup.train_base.n_samples} samples) ...")
        begin = time.perf_counter()
        with CompileTimer() as compiling:
            candidates, asked, aux = strategy.ask(self.es_state, g)
            batch = setup.train_batch(g * batch_size, batch_size)
            losses, member_losses, bad = population_losses(
                _from_vectors(candidates, self.trainable, self.index), self.frozen, setup.mask,
                setup.space, batch, self.objective)
            losses, bad = np.asarray(losses), np.asarray(bad)
            self.es_state = strategy.tell(asked, candidates, aux, losses, g)
            i = int(np.argsort(losses, kind="stable")[0])
            row = {
                "step": g + 1,
                "train_loss": float(losses[i]),
                "train_penalty": penalty_part(np.asarray(member_losses)[i], bad[i],
                                              self.objective),
                "train_failures": int(bad[i].sum()),
                "realisation_runs": (g + 1) * self.runs,
                "sigma": strategy.step_size(self.es_state),
                "population_loss": float(np.mean(losses)),
            }
        note = (functools.partial(self._note_first_generation, g, compiling.seconds) if first
                else None)
        end_step(self, row, g + 1, self.generations,
                 time.perf_counter() - begin - compiling.seconds, compiling.seconds, note)

    def _note_first_generation(self, g: int, compile_s: float, step_s: float) -> None:
        rate = significant(self.runs / step_s) if step_s > 0 else "-"
        text = (f"{self.method} generation compiled in {compile_s:.1f} s; a generation takes "
                f"{significant(step_s)} s ({rate} runs/s)")
        if g + 1 < self.generations:
            text += (f": estimated {duration(self.remaining(g + 1))} for the "
                     f"{self.generations - g - 1} generations left")
        _note(self.report, text)

    def result(self) -> TuneResult:
        mask, state = self.setup.mask, self.state
        return TuneResult(
            setup=self.setup,
            initial_raw=self.initial_raw,
            best_raw=combine(self.best, self.frozen, mask),
            final_raw=combine(self.as_tree(self.strategy.point(self.es_state)), self.frozen,
                              mask),
            best_step=state["best_step"],
            best_validation=state["best_validation"],
            log=state["log"],
            validation_before=self.validation_before,
            validation_best=self.validation_best,
            method=self.method,
            history=self.clock.entries(lambda best: combine(best, self.frozen, mask)),
        )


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
    validation_every: int = 2,
    **kwargs,
) -> TuneResult:
    """Tune ``targets`` with the CSA evolution strategy within ``budget`` simulated runs.

    ``tune_derivative_free`` with ``method="csa"`` and generations = budget // (population ×
    realisations).

    Args:
        budget: realisation runs of the training horizon, e.g. ``steps * batch_size`` of the
            gradient run it is compared with.
        population: λ candidates per generation (μ = λ // 2 are recombined).
        realisations: M training realisations per generation, shared by its candidates.
        sigma: initial step size in raw units.
        validation_every: validate the mean every k generations (and before the first).
        **kwargs: the other arguments of ``tune_derivative_free`` (``uncertainty``,
            ``train_duration``, ``validation_size``, ``defuzz``, ``rules``, ``progress``, …).
    """
    generations = budget // (population * realisations)
    if generations < 1:
        raise ValueError(f"budget {budget!r} runs is less than one generation of "
                         f"{population} candidates x {realisations} realisations")
    return tune_derivative_free(
        scenario, targets, objective, key, method="csa", generations=generations,
        population=population, batch_size=realisations, sigma=sigma,
        validation_every=validation_every, **kwargs,
    )

