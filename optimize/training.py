"""Gradient-based tuning with held-out validation, checkpoints and exact resume.

``tune`` minimises an ``Objective`` over fresh batches of training realisations drawn from the
Monte Carlo uncertainty models (``jaxauv.uncertainty``), with any optax optimizer. Training
and validation realisations come from disjoint keys (``fold_in(key, 0)`` and
``fold_in(key, 1)``); training batch t is realisations ``t·B … (t+1)·B − 1`` of the training
stream, so a batch depends only on the key and the step, never on what ran before: that is
what makes a resumed run give exactly the losses of an uninterrupted one.

Every ``validation_every`` steps (and before the first) the validation objective is computed on
``validation_size`` fixed unseen realisations, logged, and the best parameters kept; then the
parameters, optimizer state, best parameters, key and log are written atomically to
``out/checkpoint.npz`` (and ``out/log.csv``), so a killed run loses at most
``validation_every`` steps.

A ``time_budget`` stops a run by its tuning clock (``TuningClock``: the steps' seconds without
compilation or validation, continued by a resumed run), and every validation adds the best so
far to the result's ``history``, so tuners can be compared at equal time.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math
import pathlib
import sys
import time
from collections.abc import Callable, Iterable, Mapping

import jax
import numpy as np
import optax

from jaxauv import outputs
from jaxauv.progress import CompileTimer, clock, duration, significant
from jaxauv.scenario import Scenario
from jaxauv.scenario_file import MAX_SAMPLES
from jaxauv.uncertainty import (
    MAX_N,
    UncertaintySpec,
)
from optimize import checkpoint as ckpt
from optimize.objective import Objective, loss_and_grad
from optimize.setup import (
    VALIDATION_FIELDS,
    Setup,
    _check_counts,
    _validation_template,
    check_batch_memory,
    default_optimizer,
    make_setup,
    optimizer_digest,
    penalty_part,
    validate,
    validation_row,
    with_duration,
)
from optimize.targets import (
    combine,
    count,
    partition,
    tuned_leaves,
)

CHECKPOINT_FILE = "checkpoint.npz"
LOG_FILE = "log.csv"
# train_penalty / val_penalty: the part of the loss that is the divergence penalty of the
# diverged members (the rest is the objective's run terms, e.g. the MSE). step_s: the step's
# time without compilation; compile_s: what it spent compiling.
LOG_FIELDS = (
    "step", "train_loss", "train_penalty", "train_failures", "grad_norm", "val_loss",
    "val_penalty", "val_mse", "val_mae", "val_failure_rate", "realisation_runs", "step_s",
    "compile_s", "elapsed_s",
)
MAX_STEPS = 10_000_000  # optimizer steps of one run
HISTORY_FIELDS = ("elapsed_s", "step", "realisation_runs", "val_loss", "best_validation",
                  "best_step")  # and best_raw, the parameters of that best


def check_time_budget(time_budget) -> None:
    """``time_budget`` is ``None`` or a finite number of seconds > 0, else ``ValueError``."""
    if time_budget is None:
        return
    if isinstance(time_budget, bool) or not (
        isinstance(time_budget, (int, float, np.number)) and math.isfinite(time_budget)
        and time_budget > 0
    ):
        raise ValueError(f"time_budget is {time_budget!r}; expected seconds of tuning > 0 "
                         "(or None for no limit)")


class TuningClock:
    """A run's tuning clock, its time budget and its best-so-far history.

    The clock counts the seconds spent in steps (or generations) without compilation or
    validation, so runs of different tuners are compared at equal time spent improving; a
    resumed run continues it from the checkpoint. ``spent()`` is true once the clock has
    reached ``time_budget`` (never when it is ``None``). Each validation appends an entry
    (``HISTORY_FIELDS``) and the best parameters then.
    """

    def __init__(self, time_budget: float | None) -> None:
        check_time_budget(time_budget)
        self.time_budget = time_budget
        self.seconds = 0.0
        self.history: list[dict] = []
        self.bests: list = []

    def spent(self) -> bool:
        return self.time_budget is not None and self.seconds >= self.time_budget

    def add(self, seconds: float) -> None:
        self.seconds += max(seconds, 0.0)

    def validated(self, row: dict, state: dict, best) -> None:
        """Record the validation of ``row`` and the best so far (``state``, ``best``)."""
        self.history.append({
            "elapsed_s": self.seconds, "step": row["step"],
            "realisation_runs": row["realisation_runs"], "val_loss": row["val_loss"],
            "best_validation": state["best_validation"], "best_step": state["best_step"],
        })
        self.bests.append(best)

    def meta(self) -> dict:
        """The checkpoint's record of the clock (the bests are saved as arrays beside it)."""
        return {"tuning_s": self.seconds, "history": self.history}

    def templates(self, meta: dict, best) -> list:
        """The arrays' templates of the bests a checkpoint's ``meta`` holds."""
        stored = meta.get("clock")
        history = stored.get("history") if isinstance(stored, dict) else None
        return [best] * len(history) if isinstance(history, list) else []

    def restore(self, meta: dict, bests: list, log: list, path) -> None:
        """Continue the clock and history of a checkpoint; one written without them (by an
        earlier version) continues from its log's step times with an empty history."""
        stored = meta.get("clock")
        if stored is None:
            self.seconds = float(sum(r.get("step_s") or 0.0 for r in log))
            return
        seconds = stored.get("tuning_s") if isinstance(stored, dict) else None
        history = stored.get("history") if isinstance(stored, dict) else None
        if (not isinstance(seconds, (int, float)) or isinstance(seconds, bool)
                or not math.isfinite(seconds) or seconds < 0
                or not isinstance(history, list)
                or not all(isinstance(e, dict) and set(e) == set(HISTORY_FIELDS)
                           for e in history)):
            raise ckpt.CheckpointError(f"{path}: its clock is {_shown(stored)}; expected "
                                       f"tuning_s >= 0 and a history of {HISTORY_FIELDS}")
        self.seconds, self.history, self.bests = float(seconds), history, list(bests)

    def entries(self, raw_of) -> list[dict]:
        """The history for ``TuneResult``: each entry with ``best_raw = raw_of(best)``."""
        return [e | {"best_raw": raw_of(b)} for e, b in zip(self.history, self.bests,
                                                             strict=True)]


# --------------------------------------------------------------------------------------------
# Results


@dataclasses.dataclass
class TuneResult:
    """What a tuning run returns.

    ``best_raw`` are the raw parameters with the lowest validation loss (at ``best_step``),
    ``final_raw`` those after the last step; ``log`` one dict per row of ``log.csv``;
    ``validation_before`` / ``validation_best`` the per-member validation results (arrays of
    ``VALIDATION_FIELDS``) of the initial and the best parameters.

    ``history`` has one dict per validation (``HISTORY_FIELDS``): ``elapsed_s``, the tuning
    clock then (seconds spent in steps or generations, compilation and validation excluded,
    a resumed run's earlier time included), ``step``, ``realisation_runs``, ``val_loss``, and
    the best so far: ``best_validation``, ``best_step`` and ``best_raw`` (the raw parameters
    of that best). It is what an equal-wall-time comparison of tuners reads: the best values
    a run had after t seconds of tuning.
    """

    setup: Setup
    initial_raw: dict
    best_raw: dict
    final_raw: dict
    best_step: int
    best_validation: float
    log: list
    validation_before: dict
    validation_best: dict
    method: str = "gradient"
    history: list = dataclasses.field(default_factory=list)

    def values(self, which: str = "best") -> dict[str, np.ndarray]:
        """The tuned leaves' values (constrained, as in a scenario), of ``best``, ``final`` or
        ``initial`` parameters."""
        raw = {"best": self.best_raw, "final": self.final_raw, "initial": self.initial_raw}[which]
        values = self.setup.space.decode(raw, self.setup.mask)
        return {n: np.asarray(values[n]) for n in tuned_leaves(self.setup.mask)}

    def scenario(self, which: str = "best", duration: float | None = None) -> Scenario:
        """The prepared base scenario (full duration, or ``duration``) with tuned values."""
        raw = {"best": self.best_raw, "final": self.final_raw, "initial": self.initial_raw}[which]
        tuned = self.setup.space.apply(self.setup.base, raw, self.setup.mask)
        return with_duration(tuned, duration)

    @property
    def train_losses(self) -> list[float]:
        return [r["train_loss"] for r in self.log if r.get("train_loss") is not None]

    @property
    def validation_losses(self) -> list[tuple[int, float]]:
        return [(r["step"], r["val_loss"]) for r in self.log if r.get("val_loss") is not None]


def write_log(path: str | pathlib.Path, log: list[dict],
              fields: tuple[str, ...] = LOG_FIELDS) -> None:
    """``log.csv`` with the columns ``fields`` (empty cells where a row has no value),
    atomically; ``tune``'s and ``calibrate``'s logs."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for row in log:
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in fields})
    ckpt.write_atomic(path, buffer.getvalue().encode("utf-8"))


class ProgressLine:
    """The tuner's progress on ``stream`` (stderr): one updating line on a terminal, a line per
    update elsewhere, and one-off notes (compile times, the estimate, a resume)."""

    def __init__(self, total: int, label: str = "tune", stream=None, batch_size: int | None = None,
                 objective: Objective | None = None):
        self.total, self.label, self.batch_size = total, label, batch_size
        self.objective = objective if objective is not None else Objective()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.open_line = False

    def note(self, text: str) -> None:
        """A line of its own (after a pending progress line)."""
        if self.open_line:
            self.stream.write("\n")
            self.open_line = False
        self.stream.write(f"{self.label}: {text}\n")
        self.stream.flush()

    def _split(self, loss, penalty, failures, size) -> str:
        """``loss`` and, when members diverged, its two parts: the run terms and the penalty."""
        if loss is None or not math.isfinite(loss):
            return "-"
        text = significant(loss, 4)
        if penalty:
            o = self.objective
            terms = "MSE" if (o.mse, o.mae, o.control_effort, o.pitch_barrier) == (1, 0, 0, 0) \
                else "run terms"
            diverged = f"{failures}/{size} diverged" if size else f"{failures} diverged"
            text += (f" = {terms} {significant(loss - penalty, 4)} + divergence penalty "
                     f"{significant(penalty, 4)} ({diverged})")
        return text

    def __call__(self, row: dict, best: tuple[int, float], seconds_per_step: float,
                 runs_per_second: float, eta: float = math.nan) -> None:
        """``seconds_per_step`` and ``runs_per_second`` without compilation; ``eta`` [s]."""
        text = f"{self.label} step {row['step']}/{self.total}"
        if row.get("train_loss") is not None:
            text += "  train " + self._split(row["train_loss"], row.get("train_penalty"),
                                             row.get("train_failures"), self.batch_size)
        if row.get("val_loss") is not None:
            rate = row.get("val_failure_rate") or 0.0
            text += "  val " + self._split(row["val_loss"], row.get("val_penalty"),
                                           f"{100 * rate:.3g} %", None)
        text += f"  (best {significant(best[1], 4)} @ {best[0]})"
        if math.isfinite(seconds_per_step):
            text += (f"  {significant(seconds_per_step)} s/step, "
                     f"{significant(runs_per_second)} runs/s")
        if math.isfinite(eta) and row["step"] < self.total:
            text += f"  ETA {clock(eta)}"
        final = row["step"] >= self.total
        if self.tty:
            self.stream.write("\r" + text.ljust(100) + ("\n" if final else ""))
            self.open_line = not final
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


# --------------------------------------------------------------------------------------------
# The gradient tuner


def tune(
    scenario: Scenario,
    targets: str | Iterable[str] = "gains",
    objective: Objective | None = None,
    optimizer: optax.GradientTransformation | None = None,
    key: jax.Array | int = 0,
    *,
    steps: int = 100,
    batch_size: int = 16,
    uncertainty: UncertaintySpec | None = None,
    validation_uncertainty: UncertaintySpec | None = None,
    train_duration: float | None = None,
    validation_duration: float | None = None,
    validation_size: int = 256,
    validation_every: int = 10,
    defuzz: str | None = None,
    rules: str = "value",
    checkpoint: bool = True,
    segment: int | None = None,
    out: str | pathlib.Path | None = None,
    resume: bool = False,
    progress: bool | Callable | None = None,
    callback: Callable[[dict], None] | None = None,
    time_budget: float | None = None,
) -> TuneResult:
    """Tune the ``targets`` of ``scenario`` by gradient descent on ``objective``.

    Args:
        scenario: the (unbatched) scenario to tune; its duration is the validation horizon
            unless ``validation_duration`` is given.
        targets: groups or leaves, see ``optimize.targets.expand_targets`` (e.g.
            ``"gains,scales,membership,rules"``); everything else is frozen.
        objective: the ``Objective`` (default: mean MSE, penalty 100 for a diverged member).
        optimizer: an optax ``GradientTransformation`` on the raw parameters (default
            ``default_optimizer()``).
        key: PRNG key or int seed; training and validation realisations use disjoint streams.
        steps: optimizer steps (a resumed run may ask for more than the run it continues).
        batch_size: training realisations per step (B).
        uncertainty: what is random in training (default ``default_uncertainty(scenario)``).
        validation_uncertainty: what is random in validation (default ``uncertainty``).
        train_duration: training horizon [s] (default the scenario's): short horizons train
            faster; validation still runs ``validation_duration``.
        validation_duration: validation horizon [s] (default the scenario's).
        validation_size: validation realisations (>= 256 recommended).
        validation_every: validate, keep the best and checkpoint every k steps.
        defuzz: replace the fuzzy system's defuzzifier (``"centre_of_sets"`` is the smooth
            surrogate; ``"exact"`` / ``"centroid"`` the Mamdani ones, whose gradients exist
            almost everywhere); ``None`` keeps the scenario's.
        rules: rule encoding, ``"value"`` or ``"softmax"`` (see ``optimize.targets``).
        checkpoint: ``jax.checkpoint`` each sample in the backward pass (memory independent of
            the horizon's length, for ~1.3x the compute).
        segment: truncate the gradient every ``segment`` samples (truncated backpropagation
            through time), ``None`` for the full gradient.
        out: directory for ``checkpoint.npz`` and ``log.csv`` (``None``: nothing written).
        resume: continue from ``out/checkpoint.npz`` if it exists.
        progress: ``True`` for a progress line on stderr, or a callable like ``ProgressLine``.
        callback: called with each log row after it is made (e.g. to stop a run).
        time_budget: seconds of tuning (``TuningClock``: steps without compilation or
            validation, a resumed run's earlier ones included); the run stops at the first step
            past it, validated there, if not at ``steps`` first. ``None``: no limit.

    Returns:
        A ``TuneResult``; ``result.values()`` are the best-validation tuned values and
        ``result.history`` the best so far at each validation, against the tuning clock.

    Raises:
        ValueError: bad targets, durations or sizes, or a checkpoint from a different setup.
    """
    _check_counts(steps=(steps, 0, MAX_STEPS), batch_size=(batch_size, 1, MAX_N),
                  validation_every=(validation_every, 1, MAX_STEPS))
    if segment is not None:
        _check_counts(segment=(segment, 1, MAX_SAMPLES))
    check_time_budget(time_budget)
    objective = objective if objective is not None else Objective()
    optimizer = optimizer if optimizer is not None else default_optimizer()
    setup = make_setup(
        scenario, targets, objective, key, uncertainty=uncertainty,
        validation_uncertainty=validation_uncertainty, train_duration=train_duration,
        validation_duration=validation_duration, validation_size=validation_size,
        defuzz=defuzz, rules=rules,
    )
    if count(setup.mask) == 0:
        raise ValueError(f"targets {targets!r} select nothing to tune")
    check_batch_memory("batch_size", batch_size, setup.train_base, setup.train_spec)
    out_dir = pathlib.Path(out) if out is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        outputs.remove_temporaries(out_dir, (CHECKPOINT_FILE, LOG_FILE))  # of a killed write
    run = _TuneRun(setup, optimizer, steps=steps, batch_size=batch_size,
                   validation_every=validation_every, segment=segment, out_dir=out_dir,
                   callback=callback, time_budget=time_budget)
    if resume and run.path is not None and run.path.exists():
        run.restore(validation_size)
    run.start(_progress(progress, steps, batch_size, objective))
    if run.state["step"] == 0 and not run.state["log"]:
        run.first_validation()
    while run.state["step"] < steps and not run.clock.spent():
        run.train_step(run.state["step"], checkpoint)
    return run.result()


class _TuneRun:
    """The state of one ``tune`` call as it runs: the parameters and optimizer state, the best
    so far, the log and checkpoint state, and this session's timings (without compilation)."""

    def __init__(self, setup: Setup, optimizer, *, steps: int, batch_size: int,
                 validation_every: int, segment: int | None, out_dir: pathlib.Path | None,
                 callback: Callable[[dict], None] | None,
                 time_budget: float | None = None) -> None:
        self.setup, self.objective = setup, setup.objective
        self.steps, self.batch_size, self.validation_every = steps, batch_size, validation_every
        self.segment, self.out_dir, self.callback = segment, out_dir, callback
        self.initial_raw = setup.space.encode()
        self.trainable, self.frozen = partition(self.initial_raw, setup.mask)
        self.opt_state = optimizer.init(self.trainable)
        self.update = jax.jit(optimizer.update)
        self.state = {"step": 0, "best_step": 0, "best_validation": math.inf, "log": [],
                      "elapsed": 0.0}
        self.best = self.trainable
        self.validation_before = self.validation_best = None
        self.path = out_dir / CHECKPOINT_FILE if out_dir is not None else None
        self.fingerprint = setup.fingerprint() | {
            "optimizer_digest": optimizer_digest(optimizer, self.trainable),
            "batch_size": batch_size, "validation_every": validation_every, "segment": segment,
        }
        self.timing = {"steps": 0, "step_s": 0.0, "validations": 0, "validation_s": 0.0}
        self.clock = TuningClock(time_budget)

    def restore(self, validation_size: int) -> None:
        """Continue from the checkpoint at ``self.path`` (of this same setup)."""
        path = self.path
        template_val = _validation_template(validation_size)
        meta = ckpt.read_meta(path)  # a foreign setup is named before its arrays are read
        check_fingerprint(meta["fingerprint"], self.fingerprint, path)
        trees, meta = ckpt.load(path, {
            "trainable": self.trainable, "opt_state": self.opt_state, "best": self.trainable,
            "validation_before": template_val, "validation_best": template_val,
            "history_best": self.clock.templates(meta, self.trainable),
        }, finite=("trainable", "opt_state", "best"))
        self.state = _checked_state(meta["state"], path)
        self.clock.restore(meta, trees["history_best"], self.state["log"], path)
        check_not_behind(self.steps, self.state["step"], "steps", "step", path)
        self.trainable, self.opt_state = trees["trainable"], trees["opt_state"]
        self.best = trees["best"]
        self.validation_before = {k: np.asarray(v) for k, v in trees["validation_before"].items()}
        self.validation_best = {k: np.asarray(v) for k, v in trees["validation_best"].items()}

    def start(self, report) -> None:
        """Start the clock (counting a resumed run's earlier time) and the progress report."""
        self.report = report
        self.started = time.perf_counter() - self.state["elapsed"]
        note_resume(report, self.state, self.path, "step", self.steps)

    def save(self) -> None:
        if self.out_dir is None:
            return
        self.state["elapsed"] = time.perf_counter() - self.started
        ckpt.save(self.path, {
            "trainable": self.trainable, "opt_state": self.opt_state, "best": self.best,
            "validation_before": _fields(self.validation_before),
            "validation_best": _fields(self.validation_best),
            "history_best": self.clock.bests,
        }, {"fingerprint": self.fingerprint, "state": self.state, "clock": self.clock.meta()})
        write_log(self.out_dir / LOG_FILE, self.state["log"])

    def remaining(self, step: int) -> float:
        """Seconds left after ``step``: its mean step and validation times, still to come."""
        timing = self.timing
        if not timing["steps"]:
            return math.nan
        per_step = timing["step_s"] / timing["steps"]
        per_validation = timing["validation_s"] / max(timing["validations"], 1)
        return (self.steps - step) * per_step + _validations(
            step, self.steps, self.validation_every) * per_validation

    def record(self, row: dict) -> None:
        row["elapsed_s"] = time.perf_counter() - self.started
        self.state["log"].append(row)
        if self.report is not None:
            timing = self.timing
            per_step = timing["step_s"] / timing["steps"] if timing["steps"] else math.nan
            self.report(row, (self.state["best_step"], self.state["best_validation"]), per_step,
                        self.batch_size / per_step if per_step > 0 else math.nan,
                        self.remaining(row["step"]))
        if self.callback is not None:
            self.callback(row)

    def validate_now(self, row: dict) -> float:
        """Validate; returns the seconds it spent compiling."""
        begin = time.perf_counter()
        with CompileTimer() as compiling:
            results = validate(self.setup, self.trainable, self.frozen)
        self.timing["validations"] += 1
        self.timing["validation_s"] += time.perf_counter() - begin - compiling.seconds
        row.update(validation_row(results, self.objective))
        if self.validation_before is None:
            self.validation_before = results
        if row["val_loss"] < self.state["best_validation"]:
            self.state["best_validation"], self.state["best_step"] = row["val_loss"], row["step"]
            self.best, self.validation_best = self.trainable, results
        self.clock.validated(row, self.state, self.best)
        return compiling.seconds

    def first_validation(self) -> None:
        """Step 0: validate the input, log and checkpoint it."""
        row = {"step": 0, "realisation_runs": 0}
        n_val = int(self.setup.validation_batch.initial_state.shape[0])
        _note(self.report, f"compiling the validation ({n_val} realisations of "
                           f"{self.setup.validation_base.n_samples} samples) ...")
        row["compile_s"] = self.validate_now(row)
        _note(self.report, f"validation compiled in {row['compile_s']:.1f} s, ran in "
                           f"{self.timing['validation_s']:.2f} s")
        self.record(row)
        self.save()

    def train_step(self, t: int, checkpoint: bool) -> None:
        """Optimizer step t + 1 on training batch t; validate and checkpoint when it is due."""
        setup, batch_size, timing = self.setup, self.batch_size, self.timing
        first = timing["steps"] == 0
        if first:
            _note(self.report, f"compiling the gradient ({batch_size} realisations of "
                               f"{setup.train_base.n_samples} samples) ...")
        begin = time.perf_counter()
        with CompileTimer() as compiling:
            batch = setup.train_batch(t * batch_size, batch_size)
            loss, grad, info = loss_and_grad(self.trainable, self.frozen, setup.mask,
                                             setup.space, batch, self.objective, checkpoint,
                                             self.segment)
            updates, self.opt_state = self.update(grad, self.opt_state, self.trainable)
            self.trainable = optax.apply_updates(self.trainable, updates)
            row = {
                "step": t + 1,
                "train_loss": float(loss),
                "train_penalty": penalty_part(info["loss"], info["bad"], self.objective),
                "train_failures": int(np.sum(np.asarray(info["bad"]))),
                "grad_norm": float(optax.tree.norm(grad)),
                "realisation_runs": (t + 1) * batch_size,
            }
        note = functools.partial(self._note_first_step, t, compiling.seconds) if first else None
        end_step(self, row, t + 1, self.steps, time.perf_counter() - begin - compiling.seconds,
                 compiling.seconds, note)

    def _note_first_step(self, t: int, compile_s: float, step_s: float) -> None:
        rate = significant(self.batch_size / step_s) if step_s > 0 else "-"
        text = (f"gradient compiled in {compile_s:.1f} s; a step takes "
                f"{significant(step_s)} s ({rate} runs/s)")
        if t + 1 < self.steps:
            text += (f": estimated {duration(self.remaining(t + 1))} for the "
                     f"{self.steps - t - 1} steps and "
                     f"{_validations(t + 1, self.steps, self.validation_every)} validations left")
        _note(self.report, text)

    def result(self) -> TuneResult:
        mask, state = self.setup.mask, self.state
        return TuneResult(
            setup=self.setup, initial_raw=self.initial_raw,
            best_raw=combine(self.best, self.frozen, mask),
            final_raw=combine(self.trainable, self.frozen, mask),
            best_step=state["best_step"], best_validation=state["best_validation"],
            log=state["log"], validation_before=self.validation_before,
            validation_best=self.validation_best,
            history=self.clock.entries(lambda best: combine(best, self.frozen, mask)),
        )


def check_not_behind(requested: int, done: int, name: str, unit: str, path) -> None:
    """A resumed run asks for ``requested`` steps (or generations) and its checkpoint at
    ``path`` has ``done``: ``ValueError`` naming ``name`` if it would have to go back."""
    if requested < done:
        raise ValueError(
            f"{name} is {requested}, but {path} is at {unit} {done}; expected {name} >= {done} "
            "(a resumed run continues from its checkpoint; it cannot go back)"
        )


def note_resume(report, state: dict, path, unit: str, total: int) -> None:
    """The progress note of a run resumed from ``path`` (nothing for a fresh run)."""
    if state["step"] > 0:
        _note(report, f"resuming from {unit} {state['step']} of {path} (best validation "
                      f"{significant(state['best_validation'], 4)} at {unit} "
                      f"{state['best_step']}); running to {unit} {total}")


def end_step(run, row: dict, done: int, total: int, step_s: float, compile_s: float,
             note: Callable[[float], None] | None = None) -> None:
    """What either tuner does after a step or generation (``done`` of ``total``): its time
    without compilation on the row, the timings and the tuning clock, the step count; at a
    validation step (every ``validation_every``, the last, or the budget spent) the
    validation, the row logged, then the checkpoint. ``note`` is called with the step's time
    before the row is logged (the first step's estimate). ``run`` is a ``_TuneRun`` or a
    ``derivative_free._SearchRun``."""
    row["step_s"], row["compile_s"] = step_s, compile_s
    run.timing["steps"] += 1
    run.timing["step_s"] += step_s
    run.clock.add(step_s)
    run.state["step"] = done
    validating = done % run.validation_every == 0 or done == total or run.clock.spent()
    if validating:
        row["compile_s"] += run.validate_now(row)
    if note is not None:
        note(step_s)
    run.record(row)
    if validating:
        run.save()


def _fields(results: Mapping | None) -> dict:
    keys = (*VALIDATION_FIELDS, "batch_loss")
    return {k: np.asarray(results[k]) for k in keys} if results is not None else {}


def _progress(progress, total: int, batch_size: int | None = None,
              objective: Objective | None = None):
    if progress is True:
        return ProgressLine(total, batch_size=batch_size, objective=objective)
    return progress or None


def _note(report, text: str) -> None:
    """A one-off line on a progress reporter that takes notes (``ProgressLine``)."""
    if report is not None and hasattr(report, "note"):
        report.note(text)


def _validations(step: int, steps: int, every: int) -> int:
    """Validations after ``step`` up to ``steps``: every ``every`` steps, and at the last."""
    if step >= steps:
        return 0
    return steps // every - step // every + (0 if steps % every == 0 else 1)


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_fingerprint(stored, current: dict, path, what: str = "tuning setup") -> None:
    """Refuse a checkpoint whose fingerprint differs from ``current``, naming each setting
    that differs (``what`` wrote it: "tuning setup", "calibration")."""
    if not isinstance(stored, dict):
        raise ckpt.CheckpointError(f"{path}: its fingerprint is {_shown(stored)}; expected a "
                                   "table (a damaged or foreign checkpoint)")
    # A gradient run's fingerprint has no method (it predates the derivative-free ones).
    methods = stored.get("method", "gradient"), current.get("method", "gradient")
    if methods[0] != methods[1]:
        raise ckpt.CheckpointError(
            f"{path} was written by a different tuning method (method: checkpoint "
            f"{_shown(methods[0])}, now {_shown(methods[1])}); resume with the same method, or "
            "use a new output directory")
    differ = [k for k in current if stored.get(k) != current[k]]
    if differ:
        details = "; ".join(
            f"{k} differs" if k.endswith("_digest") else
            f"{k}: checkpoint {_shown(stored.get(k))}, now {_shown(current[k])}"
            for k in differ
        )
        raise ckpt.CheckpointError(
            f"{path} was written by a different {what} ({details}); resume with the same "
            "settings and files, or use a new output directory")


_STATE_KEYS = {"step": int, "best_step": int, "best_validation": (int, float),
               "log": list, "elapsed": (int, float)}


def _checked_state(state, path) -> dict:
    """The checkpoint's loop state, refused if any entry is missing or out of range."""
    ckpt.checked_state_keys(state, path, _STATE_KEYS)
    step, best_step = state["step"], state["best_step"]
    if not (0 <= best_step <= step <= MAX_STEPS):
        raise ckpt.CheckpointError(f"{path}: state.step is {step} and best_step {best_step}; "
                                   f"expected 0 <= best_step <= step <= {MAX_STEPS}")
    if not (math.isfinite(state["elapsed"]) and state["elapsed"] >= 0):
        raise ckpt.CheckpointError(f"{path}: state.elapsed is {state['elapsed']!r}; expected "
                                   "a finite time >= 0")
    if not (state["best_validation"] == math.inf or math.isfinite(state["best_validation"])):
        raise ckpt.CheckpointError(f"{path}: state.best_validation is "
                                   f"{state['best_validation']!r}; expected a number")
    if len(state["log"]) != step + 1 or not all(isinstance(r, dict) for r in state["log"]):
        raise ckpt.CheckpointError(f"{path}: its log has {len(state['log'])} rows at step "
                                   f"{step}; expected {step + 1} (one a step and step 0)")
    return state
