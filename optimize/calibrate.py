"""Calibration: fit parameters shared across several scenario files to per-run targets.

The loss of a parameter set θ (``loss_terms``) is

    L(θ)  = Σ_runs Σ_{metric with a target} (ln ours − ln target)²        (the fit)
            + P · [run diverged], per target term and per ``converges`` target
    R(θ)  = w_f · Σ_runs failure rate of the run's Monte Carlo batch
            + w_c · Σ_runs max(0, ln(CVaR_α(MSE of the batch) / MSE of the nominal run))²
    total = L + R

so that the fit cannot buy the printed numbers with fragility: every run is also simulated on
a fixed Monte Carlo batch of its uncertainty (the scenario file's ``[montecarlo]`` table, or
``jaxauv.uncertainty``'s default study), and a set that fails there, or whose worst α-tail of
MSE grows, pays for it. The batch is the same at every evaluation (common random numbers),
which makes the loss a deterministic function of θ.

Every parameter entry lives in the unit interval, u ∈ (0, 1): value = lower·(upper/lower)^u
(log scale) or lower + (upper − lower)·u (linear); membership centres are calibrated as the
gaps between neighbours relative to the scenario's own gaps, so they ascend and keep their
end points by construction. The *global stage* evaluates the start point, the file's seeds
and quasi-random points (an R₂ sequence, part of them in a box around the best seed) by the
fit alone, in batches vmapped over candidates (one compile per run and T choice), then the
``keep`` best by the total loss; the *gradient stage* runs optax's Adam on z = logit(u)
from the best of them, with gradients of the whole loop (``jax.vjp`` per realisation, a
realisation whose gradient is not finite contributes none). The state is checkpointed
atomically (``optimize.checkpoint``) after every global batch and every k gradient steps;
``resume`` continues bit for bit.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import pathlib
import sys
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxauv import outputs
from jaxauv.controllers import BacksteppingController
from jaxauv.scenario import Scenario, build_scenario
from jaxauv.uncertainty import sample_scenarios, spec_from_table
from optimize import checkpoint as ckpt
from optimize.calibration_file import MEMBERSHIP, CalibrationSpec, ParameterSpec
from optimize.objective import run_summary
from optimize.targets import with_values
from optimize.training import check_fingerprint, write_log

CHECKPOINT_FILE = "checkpoint.npz"
LOG_FILE = "log.csv"
LOG_FIELDS = ("stage", "step", "T", "total", "fit", "numbers", "failure", "cvar", "grad_norm",
              "elapsed_s")
BACKSTEPPING_LEAVES = ("c_theta", "c_psi", "k")
# u is kept this far inside (0, 1) so that logit(u) is finite.
U_MARGIN = 1e-6


# --------------------------------------------------------------------------------------------
# Quasi-random points


def r2_sequence(n: int, d: int, start: int = 0, shift: np.ndarray | None = None) -> np.ndarray:
    """Points ``start … start+n−1`` of the R₂ low-discrepancy sequence in [0, 1)^d (n, d).

    u_i = frac(shift + (i + 1)·α), α_j = φ_d^−(j+1), φ_d the positive root of x^(d+1) = x + 1
    (Roberts' generalised golden ratio); ``shift`` (d,) randomises it (default 0.5).
    """
    phi = 2.0
    for _ in range(64):  # fixed point of x = (1 + x)^(1/(d+1)), converges from 2
        phi = (1.0 + phi) ** (1.0 / (d + 1))
    alpha = phi ** -np.arange(1, d + 1, dtype=float)
    shift = np.full(d, 0.5) if shift is None else np.asarray(shift, dtype=float)
    i = np.arange(start + 1, start + n + 1, dtype=float)[:, None]
    return np.mod(shift + i * alpha, 1.0)


# --------------------------------------------------------------------------------------------
# The parameter vector


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where each parameter's entries sit in the flat unit vector u (d,)."""

    parameters: tuple[ParameterSpec, ...]
    offsets: tuple[int, ...]
    shapes: tuple[tuple[int, ...], ...]

    @classmethod
    def of(cls, parameters) -> Layout:
        shapes = tuple(np.shape(np.asarray(p.start, dtype=float)) for p in parameters)
        sizes = [int(np.prod(s)) for s in shapes]
        offsets = tuple(int(x) for x in np.cumsum([0, *sizes[:-1]]))
        return cls(tuple(parameters), offsets, shapes)

    @property
    def size(self) -> int:
        return int(sum(np.prod(s) for s in self.shapes))

    def values(self, u) -> dict:
        """Parameter name → value (shaped like its entries) of a unit vector ``u`` (d,)."""
        out = {}
        for p, off, shape in zip(self.parameters, self.offsets, self.shapes, strict=True):
            x = u[off:off + int(np.prod(shape))].reshape(shape)
            lo, hi = jnp.asarray(p.lower, float), jnp.asarray(p.upper, float)
            if p.scale == "log":
                out[p.name] = lo * jnp.exp(x * jnp.log(hi / lo))
            else:
                out[p.name] = lo + (hi - lo) * x
        return out

    def unit(self, values: dict) -> np.ndarray:
        """The unit vector of parameter values (missing names: their start)."""
        u = np.zeros(self.size)
        for p, off in zip(self.parameters, self.offsets, strict=True):
            v = np.asarray(values.get(p.name, p.start), dtype=float)
            lo, hi = np.asarray(p.lower, float), np.asarray(p.upper, float)
            x = np.log(v / lo) / np.log(hi / lo) if p.scale == "log" else (v - lo) / (hi - lo)
            u[off:off + x.size] = x.ravel()
        return np.clip(u, 0.0, 1.0)


def _centres(ratios: jax.Array, original: jax.Array) -> jax.Array:
    """Centres whose gaps are ``ratios`` × the original gaps, rescaled to keep the end points."""
    gaps = jnp.diff(original, axis=-1) * ratios
    fractions = jnp.cumsum(gaps, axis=-1) / jnp.sum(gaps, axis=-1, keepdims=True)
    first, last = original[..., :1], original[..., -1:]
    return jnp.concatenate([first, first + (last - first) * fractions[..., :-1], last], axis=-1)


def apply_values(scenario: Scenario, leaves: dict) -> Scenario:
    """``scenario`` with calibrated leaves (leaf name → value; centres as gap ratios) set."""
    leaves = dict(leaves)
    bs = {k: leaves.pop(k) for k in BACKSTEPPING_LEAVES if k in leaves}
    if bs:
        if not isinstance(scenario.controller, BacksteppingController):
            raise ValueError(f"{scenario.name}: {', '.join(bs)} need a backstepping controller")
        scenario = dataclasses.replace(
            scenario, controller=dataclasses.replace(scenario.controller, **bs)
        )
    for leaf in MEMBERSHIP:
        if leaf in leaves:
            leaves[leaf] = _centres(leaves[leaf], getattr(scenario.controller.system, leaf))
    return with_values(scenario, leaves) if leaves else scenario


# --------------------------------------------------------------------------------------------
# The problem: runs, their Monte Carlo batches and the compiled evaluations


@dataclasses.dataclass
class Problem:
    """A calibration file made ready to evaluate: per T choice and run, the nominal scenario
    and its Monte Carlo batch; the parameter layout; which parameters reach which run."""

    spec: CalibrationSpec
    layout: Layout
    periods: tuple[float, ...]
    nominal: dict  # (T index, run index) → Scenario
    batches: dict  # (T index, run index) → batched Scenario (M members) or None
    duration: float | None
    size: int
    losses: tuple  # per run, its RunLoss

    joined: dict = dataclasses.field(default_factory=dict)

    def members(self, t: int, r: int) -> Scenario:
        """Run ``r`` at T choice ``t``: the nominal run then its Monte Carlo batch."""
        if (t, r) not in self.joined:
            self.joined[t, r] = _joined(self.nominal[t, r], self.batches[t, r])
        return self.joined[t, r]

    def run_leaves(self, values: dict, r: int) -> dict:
        """Leaf → value of the parameters that reach run ``r``."""
        name = self.spec.runs[r].name
        return {p.leaf: values[p.name] for p in self.layout.parameters if name in p.runs}


def make_problem(spec: CalibrationSpec, quick: bool = False) -> Problem:
    """Build the scenarios and Monte Carlo batches of ``spec`` (``quick``: the [quick] horizon
    and Monte Carlo size)."""
    q = spec.settings["quick"]
    duration = q["duration"] if quick else None
    size = q["size"] if quick else spec.settings["montecarlo"]["size"]
    key = jax.random.key(spec.settings["montecarlo"]["seed"])
    periods = spec.control_periods or (None,)
    nominal, batches = {}, {}
    for t, T in enumerate(periods):
        for r, run in enumerate(spec.runs):
            config = dict(run.config)
            config.pop("montecarlo", None)
            if T is not None:
                config["control_period"] = T
            if duration is not None:
                config["duration"] = duration
            scenario = build_scenario(config)
            nominal[t, r] = scenario
            if size:
                uncertainty = spec_from_table(run.config.get("montecarlo"), scenario)
                batches[t, r], _ = sample_scenarios(scenario, uncertainty,
                                                    jax.random.fold_in(key, r), size)
            else:
                batches[t, r] = None
    resolved = tuple(float(nominal[t, 0].control_period) for t in range(len(periods)))
    losses = tuple(RunLoss.of(run, spec.settings) for run in spec.runs)
    return Problem(spec, Layout.of(spec.parameters), resolved, nominal, batches, duration, size,
                   losses)


def _member_metrics(leaves, scenario, checkpoint=False):
    s = run_summary(apply_values(scenario, leaves), checkpoint)
    return s.mse, s.mae, s.status.diverged


@functools.partial(jax.jit, static_argnames="size")
def _population_metrics(leaves, batch, size: int):
    """(mse, mae, diverged), each (P, B), of P = ``size`` leaf sets (leading axis) on a batch
    (B); a run none of whose leaves is fitted (``leaves`` empty) gives P equal rows."""
    member = jax.vmap(_member_metrics, in_axes=(None, 0))
    return jax.vmap(member, in_axes=(0, None), axis_size=size)(leaves, batch)


def _one(scenario: Scenario) -> Scenario:
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], scenario)


def _joined(nominal: Scenario, batch: Scenario | None) -> Scenario:
    """The nominal run (member 0) followed by its Monte Carlo batch, one batched scenario."""
    one = _one(nominal)
    if batch is None:
        return one
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, jnp.asarray(b)]), one, batch)


def _padded(units: np.ndarray, size: int) -> np.ndarray:
    """``units`` (P, d) padded with copies of its last row to ``size`` rows (one compile)."""
    return np.concatenate([units, np.repeat(units[-1:], size - len(units), axis=0)])


def evaluate(problem: Problem, units: np.ndarray, t: int, robust: bool = True,
             pad: int | None = None) -> list:
    """Metrics of P unit vectors ``units`` (P, d) at T choice ``t``: per run, a triple
    (mse, mae, diverged) of arrays (P, B), member 0 the nominal run and, with ``robust``,
    members 1 … M its Monte Carlo batch. ``pad`` rows are computed and dropped (so that
    batches of any size share one compiled program)."""
    n = len(units)
    units = _padded(np.asarray(units, float), pad) if pad and pad > n else units
    values = jax.vmap(problem.layout.values)(jnp.asarray(units, float))
    out = []
    for r in range(len(problem.spec.runs)):
        leaves = problem.run_leaves(values, r)
        batch = problem.members(t, r) if robust else _one(problem.nominal[t, r])
        metrics = _population_metrics(leaves, batch, len(units))
        out.append(tuple(np.asarray(x)[:n] for x in metrics))
    return out


# --------------------------------------------------------------------------------------------
# The loss


@dataclasses.dataclass(frozen=True)
class RunLoss:
    """The loss settings of one run (hashable: a static argument of the compiled gradient)."""

    mse: float | None
    mae: float | None
    converges: bool
    divergence_penalty: float
    failure_weight: float
    cvar_weight: float
    cvar_fraction: float

    @classmethod
    def of(cls, run, settings: dict) -> RunLoss:
        s = settings["loss"]
        return cls(run.mse, run.mae, run.converges, s["divergence_penalty"],
                   s["failure_weight"], s["cvar_weight"], s["cvar_fraction"])


def _safe_log(x, bad):
    return jnp.log(jnp.where(bad | ~jnp.isfinite(x), 1.0, x))


def _cvar(mse, bad, fraction: float):
    """Mean of the worst ⌈α·M⌉ MSEs among the members that did not diverge (0 if none)."""
    k = max(1, math.ceil(fraction * mse.shape[-1]))
    ok = ~bad & jnp.isfinite(mse)
    worst, _ = jax.lax.top_k(jnp.where(ok, mse, -jnp.inf), k)
    valid = jnp.isfinite(worst)
    return jnp.sum(jnp.where(valid, worst, 0.0)) / jnp.maximum(jnp.sum(valid), 1)


def run_terms(settings: RunLoss, mse, mae, bad) -> dict:
    """(fit, failure, cvar, numbers) of one run from its members' metrics (B,): member 0 is
    the nominal run, members 1 … M (if any) its Monte Carlo batch. ``numbers`` is the fit
    of the MSE/MAE targets alone (the fit less the ``converges`` term)."""
    mse, mae = jnp.asarray(mse), jnp.asarray(mae)
    bad = jnp.asarray(bad) | ~jnp.isfinite(mse) | ~jnp.isfinite(mae)
    p = settings.divergence_penalty
    fit = 0.0
    for ours, target in ((mse[0], settings.mse), (mae[0], settings.mae)):
        if target is not None:
            fit = fit + jnp.where(bad[0], p, (_safe_log(ours, bad[0]) - math.log(target)) ** 2)
    numbers = fit
    if settings.converges:
        fit = fit + jnp.where(bad[0], p, 0.0)
    failure = cvar_term = jnp.zeros(())
    if mse.shape[0] > 1:
        mc_mse, mc_bad = mse[1:], bad[1:]
        failure = settings.failure_weight * jnp.mean(mc_bad)
        # Relative to the nominal run's own MSE: the term measures how much worse the batch's
        # tail is than the run the targets fit, not a second distance to the target.
        reference = _safe_log(mse[0], bad[0])
        cvar = _cvar(mc_mse, mc_bad, settings.cvar_fraction)
        excess = jnp.maximum(0.0, _safe_log(cvar, cvar <= 0) - reference)
        cvar_term = settings.cvar_weight * excess**2
    return {"fit": fit, "failure": failure, "cvar": cvar_term, "numbers": numbers}


def loss_terms(problem: Problem, metrics: list) -> dict:
    """The loss's parts of one candidate (floats) from its per-run (mse, mae, bad) (B,):
    ``fit``, ``failure``, ``cvar``, ``total``, ``numbers`` (L over the MSE/MAE targets) and
    per run ``fit_<name>``."""
    out = {"fit": 0.0, "failure": 0.0, "cvar": 0.0, "numbers": 0.0}
    for run, settings, m in zip(problem.spec.runs, problem.losses, metrics, strict=True):
        terms = {k: float(v) for k, v in run_terms(settings, *m).items()}
        out[f"fit_{run.name}"] = terms["fit"]
        for k in ("fit", "failure", "cvar", "numbers"):
            out[k] += terms[k]
    out["total"] = out["fit"] + out["failure"] + out["cvar"]
    return out


def candidate_losses(problem: Problem, metrics: list, n: int) -> list[dict]:
    """``loss_terms`` of each of ``n`` evaluated candidates (``evaluate``'s result)."""
    return [loss_terms(problem, [tuple(x[i] for x in m) for m in metrics]) for i in range(n)]


# --------------------------------------------------------------------------------------------
# The gradient


def _finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _logit(u):
    u = np.clip(u, U_MARGIN, 1.0 - U_MARGIN)
    return np.log(u) - np.log1p(-u)


def _run_total(terms: dict):
    return terms["fit"] + terms["failure"] + terms["cvar"]


@functools.partial(jax.jit, static_argnums=(2, 3))
def _run_value_and_grad(leaves, batch, settings: RunLoss, checkpoint: bool = True):
    """One run's loss terms and the gradient of their sum with respect to ``leaves``.

    Each member's (mse, mae) is differentiated by its own ``jax.vjp`` (vmapped), so that a
    member whose backward pass is not finite (a run that overflowed) is dropped alone
    rather than turning the batch's gradient into NaN; returns also how many were dropped.
    """

    def member(scenario):
        def metrics(lv):
            mse, mae, bad = _member_metrics(lv, scenario, checkpoint)
            return (mse, mae), bad

        out, pull, bad = jax.vjp(metrics, leaves, has_aux=True)
        return out, bad, pull

    (mse, mae), bad, pulls = jax.vmap(member)(batch)
    terms = run_terms(settings, mse, mae, bad)
    ct_mse, ct_mae = jax.grad(
        lambda a, b: _run_total(run_terms(settings, a, b, bad)), argnums=(0, 1)
    )(mse, mae)

    def pull_back(pull, a, b):
        (g,) = pull((a, b))
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x))
                                    for x in jax.tree_util.tree_leaves(g)]))
        return jax.tree_util.tree_map(lambda x: jnp.where(finite, x, 0.0), g), ~finite

    g, dropped = jax.vmap(pull_back)(pulls, jnp.nan_to_num(ct_mse), jnp.nan_to_num(ct_mae))
    grad = jax.tree_util.tree_map(lambda x: jnp.sum(x, axis=0), g)
    return terms, (mse, mae, bad), grad, jnp.sum(dropped)


def loss_and_grad(problem: Problem, z: np.ndarray, t: int) -> tuple[dict, np.ndarray, int]:
    """The loss terms at z = logit(u) (d,), T choice ``t``, and the gradient of the total
    with respect to z; also the number of realisations whose gradient was dropped."""
    z = jnp.asarray(z, float)
    values, pull_values = jax.vjp(lambda zz: problem.layout.values(jax.nn.sigmoid(zz)), z)
    grads = {name: jnp.zeros_like(v) for name, v in values.items()}
    metrics, dropped = [], 0
    for r, run in enumerate(problem.spec.runs):
        leaves = problem.run_leaves(values, r)
        _, m, g, n_dropped = _run_value_and_grad(leaves, problem.members(t, r),
                                                 problem.losses[r], True)
        metrics.append(tuple(np.asarray(x) for x in m))
        dropped += int(n_dropped)
        for p in problem.layout.parameters:
            if run.name in p.runs:
                grads[p.name] = grads[p.name] + g[p.leaf]
    (grad_z,) = pull_values(grads)
    return loss_terms(problem, metrics), np.asarray(grad_z), dropped


# --------------------------------------------------------------------------------------------
# The run: global stage, gradient stage, checkpoints


@dataclasses.dataclass
class CalibrationResult:
    """``best_unit`` (d,) and its T (``best_period``), its loss terms ``best``, the ``start``
    point's terms, every screened global candidate (``candidates``: T, fit, unit vector and
    per run [MSE, MAE], None where it diverged) and the log rows."""

    problem: Problem
    start_unit: np.ndarray
    start: dict
    best_unit: np.ndarray
    best_period: float
    best: dict
    candidates: list
    log: list

    def values(self, which: str = "best") -> dict[str, np.ndarray]:
        """Parameter name → value of the result (``best``) or of the start point."""
        if which == "start":
            return {p.name: np.asarray(p.start, float) for p in self.problem.layout.parameters}
        u = jnp.asarray(self.best_unit)
        return {k: np.asarray(v) for k, v in self.problem.layout.values(u).items()}


def _digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def fingerprint(problem: Problem, quick: bool) -> dict:
    """What a resumed calibration must share with the run that wrote its checkpoint: the
    calibration file (targets, parameters, bounds, seeds, every stage's settings), the content
    of each run's scenario file, the horizon, the Monte Carlo size and ``quick``."""
    return {
        "calibration_digest": _digest(problem.spec.raw),
        **{f"{r.name}.scenario_digest": _digest(r.config) for r in problem.spec.runs},
        "quick": bool(quick),
        "duration": problem.duration,
        "montecarlo_size": problem.size,
    }


_STATE_KEYS = {"screen": list, "screen_runs": list, "robust": dict, "step": int,
               "best_total": (int, float), "best_t": int, "log": list, "elapsed": (int, float),
               "global_done": bool, "checkpoints": int}


def _checked_state(state, path, n_t: int, n_units: int, steps: int) -> dict:
    """The checkpoint's loop state, refused if an entry is missing, mistyped or out of range."""
    def refuse(what: str):
        return ckpt.CheckpointError(f"{path}: {what}")

    ckpt.checked_state_keys(state, path, _STATE_KEYS, optional={"best_terms": dict})
    for key in ("screen", "screen_runs"):
        rows = state[key]
        if len(rows) != n_t or any(not isinstance(row, list) or len(row) != n_units
                                   for row in rows):
            raise refuse(f"state.{key} does not hold {n_t} x {n_units} candidates (a checkpoint "
                         "of another calibration?)")
    if not all(x is None or (isinstance(x, (int, float)) and not math.isnan(x))
               for row in state["screen"] for x in row):
        raise refuse("state.screen holds a value that is not a number")
    if not 0 <= state["step"] <= steps:
        raise refuse(f"state.step is {state['step']}; expected 0 ... {steps}")
    if not 0 <= state["best_t"] < n_t:
        raise refuse(f"state.best_t is {state['best_t']}; expected 0 ... {n_t - 1}")
    if not (math.isfinite(state["elapsed"]) and state["elapsed"] >= 0):
        raise refuse(f"state.elapsed is {state['elapsed']!r}; expected a finite time >= 0")
    if state["global_done"] and "best_terms" not in state:
        raise refuse("its state finished the global stage but holds no best_terms")
    return state


def robust_batch(problem: Problem, quick: bool) -> int:
    """How many candidates the global stage evaluates with their Monte Carlo batches."""
    settings = problem.spec.settings
    keep = settings["quick"]["keep"] if quick else settings["global"]["keep"]
    return keep + 1 + len(problem.spec.seeds)


def global_candidates(problem: Problem, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The global stage's unit vectors: the start point, the seeds, then ``n`` R₂ points
    (a ``local_fraction`` of them in a box of half-width ``local_radius`` around the last
    seed, else around the start). Returns (units (S + n, d), is_seed (S + n,))."""
    layout, g = problem.layout, problem.spec.settings["global"]
    fixed = [layout.unit({})] + [layout.unit(s) for s in problem.spec.seeds]
    rng = np.random.default_rng(g["seed"])
    points = r2_sequence(n, layout.size, shift=rng.uniform(size=layout.size))
    n_local = int(round(g["local_fraction"] * n))
    centre = fixed[-1]
    points[:n_local] = np.clip(centre + g["local_radius"] * (2 * points[:n_local] - 1), 0, 1)
    units = np.concatenate([np.asarray(fixed), points]) if n else np.asarray(fixed)
    return units, np.arange(len(units)) < len(fixed)


class Progress:
    """One updating line on a terminal (one line per update elsewhere)."""

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, text: str, done: bool = False) -> None:
        if self.tty:
            self.stream.write("\r" + text.ljust(110) + ("\n" if done else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def calibrate(
    spec: CalibrationSpec,
    *,
    quick: bool = False,
    out: str | pathlib.Path | None = None,
    resume: bool = False,
    progress: bool | Callable | None = None,
    stop_after: int | None = None,
) -> CalibrationResult:
    """Run the global and gradient stages of a checked calibration file.

    Args:
        spec: ``optimize.calibration_file.load_calibration``'s result.
        quick: the [quick] horizon, Monte Carlo size, candidates and steps (a smoke run).
        out: directory for ``checkpoint.npz`` and ``log.csv`` (``None``: nothing written).
        resume: continue from ``out/checkpoint.npz`` (same file, same ``quick``).
        progress: ``True`` for a progress line on stderr, or a callable ``(text, done)``.
        stop_after: stop (as if killed) after this many checkpoints; for tests of resume.

    Returns:
        A ``CalibrationResult``.

    Raises:
        ValueError: a checkpoint written by another calibration (a different file, scenario
            file or ``quick``), or damaged (``optimize.checkpoint.CheckpointError``).
    """
    problem = make_problem(spec, quick)
    g, gd = spec.settings["global"], spec.settings["gradient"]
    q = spec.settings["quick"]
    n_candidates = q["candidates"] if quick else g["candidates"]
    steps = q["steps"] if quick else gd["steps"]
    units, is_seed = global_candidates(problem, n_candidates)
    n_t = len(problem.periods)
    optimizer = optax.adam(gd["learning_rate"])
    out_dir = pathlib.Path(out) if out is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        outputs.remove_temporaries(out_dir, (CHECKPOINT_FILE, LOG_FILE))  # of a killed write
    run = _CalibrationRun(
        problem, units, is_seed, optimizer, keep=q["keep"] if quick else g["keep"],
        steps=steps, n_robust=robust_batch(problem, quick), out_dir=out_dir,
        fingerprint=fingerprint(problem, quick), stop_after=stop_after,
        report=Progress() if progress is True else (progress or None),
    )
    if resume and run.path is not None and run.path.exists():
        run.restore(n_t, steps)
    run.started = time.perf_counter() - run.state["elapsed"]
    try:
        run.screen()
        if not run.state["global_done"]:
            run.choose()
        run.gradient()
    except _Stop:
        pass
    return run.result()


class _Stop(Exception):
    """``stop_after`` checkpoints were written: end the run as if it had been killed."""


class _CalibrationRun:
    """The stages of one ``calibrate`` call over its ``state`` (what a checkpoint holds): the
    global screen by the nominal fit, the choice by the total loss, the gradient stage."""

    def __init__(self, problem: Problem, units, is_seed, optimizer, *, keep: int, steps: int,
                 n_robust: int, out_dir, fingerprint: dict, stop_after, report) -> None:
        self.problem, self.units, self.is_seed, self.optimizer = problem, units, is_seed, optimizer
        self.keep, self.steps, self.stop_after = keep, steps, stop_after
        self.say = report if report is not None else (lambda text, done=False: None)
        # Every robust evaluation runs this many candidates (padded), so it compiles once.
        self.n_robust = n_robust
        self.out_dir, self.fingerprint, self.d = out_dir, fingerprint, problem.layout.size
        self.path = out_dir / CHECKPOINT_FILE if out_dir is not None else None
        self.template_opt = optimizer.init(jnp.zeros(self.d))
        n_t = len(problem.periods)
        self.state = {
            "screen": [[None] * len(units) for _ in range(n_t)],
            "screen_runs": [[None] * len(units) for _ in range(n_t)], "robust": {}, "step": 0,
            "z": None, "opt_state": None, "best_z": None, "best_total": math.inf,
            "best_t": 0, "log": [], "elapsed": 0.0, "global_done": False, "checkpoints": 0}
        self.started = time.perf_counter()

    def restore(self, n_t: int, steps: int) -> None:
        """Continue from the checkpoint at ``self.path`` (of this same calibration)."""
        path, d = self.path, self.d
        meta = ckpt.read_meta(path)  # a foreign run is named before its arrays are read
        check_fingerprint(meta["fingerprint"], self.fingerprint, path, "calibration")
        trees, meta = ckpt.load(path, {"z": jnp.zeros(d), "best_z": jnp.zeros(d),
                                       "opt_state": self.template_opt},
                                finite=("z", "best_z", "opt_state"))
        state = _checked_state(meta["state"], path, n_t, len(self.units), steps)
        state["z"], state["best_z"] = np.asarray(trees["z"]), np.asarray(trees["best_z"])
        state["opt_state"] = trees["opt_state"]
        self.state = state

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def save(self) -> None:
        if self.out_dir is None:
            return
        state, d = self.state, self.d
        state["elapsed"] = self.elapsed()
        state["checkpoints"] += 1
        meta_state = {k: v for k, v in state.items() if k not in ("z", "best_z", "opt_state")}
        z = state["z"] if state["z"] is not None else np.zeros(d)
        best_z = state["best_z"] if state["best_z"] is not None else np.zeros(d)
        opt_state = state["opt_state"] if state["opt_state"] is not None else self.template_opt
        ckpt.save(self.path, {"z": jnp.asarray(z), "best_z": jnp.asarray(best_z),
                              "opt_state": opt_state},
                  {"fingerprint": self.fingerprint, "state": meta_state})
        write_log(self.out_dir / LOG_FILE, state["log"], LOG_FIELDS)
        if self.stop_after is not None and state["checkpoints"] >= self.stop_after:
            raise _Stop

    def screen(self) -> None:
        """Global stage, part 1: screen every candidate by the fit of its nominal runs."""
        problem, state, units = self.problem, self.state, self.units
        n_t, batch = len(problem.periods), problem.spec.settings["global"]["batch"]
        for t in range(n_t):
            for lo in range(0, len(units), batch):
                if state["screen"][t][lo] is not None:
                    continue
                chunk = units[lo:lo + batch]
                metrics = evaluate(problem, chunk, t, robust=False, pad=batch)
                losses = candidate_losses(problem, metrics, len(chunk))
                for i, terms in enumerate(losses):
                    state["screen"][t][lo + i] = terms["fit"]
                    state["screen_runs"][t][lo + i] = [
                        [_finite(m[0][i, 0]), _finite(m[1][i, 0])] for m in metrics
                    ]
                done = sum(x is not None for row in state["screen"] for x in row)
                best = min(x for row in state["screen"] for x in row if x is not None)
                self.say(f"calibrate global: T = {problem.periods[t]:g} s, "
                         f"{done}/{n_t * len(units)} candidates, best fit L = {best:.4g}, "
                         f"{self.elapsed():.0f} s")
                state["log"].append({"stage": "screen", "step": done, "T": problem.periods[t],
                                     "fit": best, "elapsed_s": self.elapsed()})
                self.save()

    def choose(self) -> None:
        """Part 2: the best candidates (and every seed) by the total loss, Monte Carlo
        included; the best of them starts the gradient stage."""
        problem, state, units = self.problem, self.state, self.units
        n_t = len(problem.periods)
        ranked = sorted(((x, t, i) for t in range(n_t) for i, x in
                         enumerate(state["screen"][t])), key=lambda e: (e[0], e[1], e[2]))
        chosen = [(t, i) for _, t, i in ranked[:self.keep]]
        chosen += [(t, i) for t in range(n_t) for i in np.flatnonzero(self.is_seed)
                   if (t, int(i)) not in chosen]
        for t in range(n_t):
            idx = sorted(int(i) for tt, i in chosen if tt == t)
            idx = [i for i in idx if f"{t}:{i}" not in state["robust"]]
            if not idx:
                continue
            metrics = evaluate(problem, units[idx], t, pad=self.n_robust)
            for i, terms in zip(idx, candidate_losses(problem, metrics, len(idx)), strict=True):
                state["robust"][f"{t}:{i}"] = terms
        t_best, i_best = min(((int(k.split(":")[0]), int(k.split(":")[1]))
                              for k in state["robust"]),
                             key=lambda ti: (state["robust"][f"{ti[0]}:{ti[1]}"]["total"], ti))
        best_terms = state["robust"][f"{t_best}:{i_best}"]
        self.say(f"calibrate global: best total {best_terms['total']:.4g} (fit L = "
                 f"{best_terms['fit']:.4g}) at T = {problem.periods[t_best]:g} s", done=True)
        state["log"].append({"stage": "global", "step": 0, "T": problem.periods[t_best],
                             **{k: best_terms[k] for k in ("total", "fit", "numbers",
                                                           "failure", "cvar")},
                             "elapsed_s": self.elapsed()})
        state["z"] = _logit(units[i_best])
        state["best_z"] = state["z"].copy()
        state["best_total"], state["best_t"] = best_terms["total"], t_best
        state["best_terms"] = best_terms
        state["opt_state"] = self.optimizer.init(jnp.asarray(state["z"]))
        state["global_done"] = True
        self.save()

    def gradient(self) -> None:
        """Adam from the chosen candidate at its T; the best total loss kept."""
        problem, state, steps = self.problem, self.state, self.steps
        t = state["best_t"]
        checkpoint_every = problem.spec.settings["gradient"]["checkpoint_every"]
        update = jax.jit(self.optimizer.update)
        while state["step"] < steps:
            terms, grad, dropped = loss_and_grad(problem, state["z"], t)
            if terms["total"] < state["best_total"]:
                state["best_total"], state["best_z"] = terms["total"], np.array(state["z"])
                state["best_terms"] = terms
            grad = np.where(np.isfinite(grad), grad, 0.0)
            updates, state["opt_state"] = update(jnp.asarray(grad), state["opt_state"])
            state["z"] = np.asarray(optax.apply_updates(jnp.asarray(state["z"]), updates))
            state["step"] += 1
            row = {"stage": "gradient", "step": state["step"], "T": problem.periods[t],
                   **{k: terms[k] for k in ("total", "fit", "numbers", "failure", "cvar")},
                   "grad_norm": float(np.linalg.norm(grad)), "elapsed_s": self.elapsed()}
            state["log"].append(row)
            self.say(f"calibrate gradient: step {state['step']}/{steps}  total "
                     f"{terms['total']:.4g}  fit L {terms['fit']:.4g}  best "
                     f"{state['best_total']:.4g}"
                     + (f"  ({dropped} gradients dropped)" if dropped else "")
                     + f"  {row['elapsed_s']:.0f} s", done=state["step"] == steps)
            if state["step"] % checkpoint_every == 0 or state["step"] == steps:
                self.save()
        if steps:  # the last step's parameters have not been evaluated yet
            final_unit = np.asarray(jax.nn.sigmoid(jnp.asarray(state["z"])))[None]
            final = candidate_losses(problem, evaluate(problem, final_unit, t,
                                                       pad=self.n_robust), 1)[0]
            if final["total"] < state["best_total"]:
                state["best_total"], state["best_z"] = final["total"], np.array(state["z"])
                state["best_terms"] = final

    def result(self) -> CalibrationResult:
        problem, state, units = self.problem, self.state, self.units
        start_terms = state["robust"].get("0:0")
        best_unit = (np.asarray(jax.nn.sigmoid(jnp.asarray(state["best_z"])))
                     if state["best_z"] is not None else units[0])
        candidates = [{"T": problem.periods[t], "fit": x, "unit": units[i].tolist(),
                       "runs": state["screen_runs"][t][i]}
                      for t in range(len(problem.periods))
                      for i, x in enumerate(state["screen"][t]) if x is not None]
        return CalibrationResult(problem, units[0], start_terms, best_unit,
                                 problem.periods[state["best_t"]], state.get("best_terms"),
                                 candidates, state["log"])


def run_table(problem: Problem, unit: np.ndarray, t: int = 0, pad: int | None = None) -> list:
    """Per run: target and our MSE, MAE, whether it diverged, and its Monte Carlo failure
    rate and CVaR of MSE, for one unit vector."""
    metrics = evaluate(problem, np.asarray(unit)[None], t, pad=pad)
    alpha = problem.spec.settings["loss"]["cvar_fraction"]
    rows = []
    for run, m in zip(problem.spec.runs, metrics, strict=True):
        mse, mae, bad = (np.asarray(x)[0] for x in m)
        row = {"run": run.name, "mse": None if bad[0] else float(mse[0]),
               "mae": None if bad[0] else float(mae[0]), "diverged": bool(bad[0]),
               "mse_target": run.mse, "mae_target": run.mae, "converges": run.converges}
        if len(mse) > 1:
            row["mc_failure_rate"] = float(np.mean(bad[1:]))
            row["mc_cvar_mse"] = float(_cvar(jnp.asarray(mse[1:]), jnp.asarray(bad[1:]), alpha))
        rows.append(row)
    return rows


def calibrated_config(run, leaves: dict, period: float | None) -> dict:
    """A run's scenario configuration with calibrated leaf values (centres as centres)."""
    from optimize.calibration_file import LEAVES

    config = json.loads(json.dumps(run.config))
    scenario = build_scenario(run.config)
    for leaf, value in leaves.items():
        value = np.asarray(value, dtype=float)
        if leaf in MEMBERSHIP:
            value = np.asarray(_centres(jnp.asarray(value),
                                        getattr(scenario.controller.system, leaf)))
        node = config
        *parents, last = LEAVES[leaf][1].split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value.tolist()
    if period is not None:
        config["control_period"] = float(period)
    return config
