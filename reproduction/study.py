"""The study: every run of the paper's two examples, grouped into batches that compile once.

Both examples (tanh, ellipse) run with the five controllers (PID 1, PID 2, Backstepping 1,
Backstepping 2, Fuzzy PID), under the calibrated reference defaults and the previous ones,
with the sweeps of the sensitivity analysis (the controller's model scaled, the two other
fuzzy systems) and the extras about PID 2 (larger kd0, which model errors make it diverge, an
integrator check).

Runs that share a compiled structure (example, controller kind, fuzzy system, substeps) run as
one ``simulate_batch`` call: per example, PID 1 + PID 2 + the PID 2 sweeps, Backstepping 1 + 2
+ the model-error sweep, and Fuzzy PID + its sweep are three batches; with the two other fuzzy
systems and the integrator check the study compiles twelve programs (ten with ``quick``).

``quick`` runs 40 s horizons with the disturbance window moved to [15, 30] s (a smoke test;
its numbers are not the paper's and the steady state is not settled).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from jaxauv.closed_loop import simulate, simulate_batch
from jaxauv.params import CASE_FACTORS, PARAM_NAMES, nominal
from jaxauv.progress import CompileTimer, clock
from jaxauv.scenario import build_scenario, paper_config, stack

EXAMPLES = ("tanh", "ellipse")
CONTROLLERS = ("pid1", "pid2", "bs1", "bs2", "fuzzy")
LABELS = {
    "pid1": "PID 1",
    "pid2": "PID 2",
    "bs1": "Backstepping 1",
    "bs2": "Backstepping 2",
    "fuzzy": "Fuzzy PID",
}
EXAMPLE_TITLES = {"tanh": "Example 1 (tanh path)", "ellipse": "Example 2 (ellipse)"}
INACCURATE_MODEL = {"tanh": "case 1", "ellipse": "case 2"}

# Horizons [s]: the full run's are the paper's; quick also moves the disturbance window [s]
# inside its horizon (the full run keeps the paper's).
FULL_DURATION = {"tanh": 450.0, "ellipse": 200.0}
QUICK_DURATION = {"tanh": 40.0, "ellipse": 40.0}
QUICK_WINDOW = (15.0, 30.0)

# The ellipse steady state (§4.2) is the mean over the last STEADY_WINDOW seconds of the run.
STEADY_WINDOW = 20.0
# ``transient_share`` of a run: the fraction of Σ‖ε‖² (hence of MSE) from t < TRANSIENT [s].
TRANSIENT = 30.0

# Fuzzy systems of §3.4 / Table 5: name -> paper_system(family, n_sets).
FUZZY_VARIANTS = {"7-TMF": ("triangular", 7), "7-GMF": ("gaussian", 7), "5-TMF": ("triangular", 5)}

# Model-error sweep: every parameter of the controller's model scaled by one factor.
MODEL_FACTORS = tuple(float(f) for f in np.round(np.linspace(0.4, 1.6, 13), 10))
SWEPT_CONTROLLERS = ("pid2", "bs2", "fuzzy")

# Extra (not the paper's setting): PID 2 with larger derivative gains kd0.
KD_GRID = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0)
KD_SWEEPS = {"pitch": "kd0 raised in pitch only", "pitch_yaw": "kd0 raised in pitch and yaw"}
SUBSTEPS_CHECK = 4  # RK4 substeps per sample in the integrator check of PID 2's divergence
# Attribution of PID 2's divergence: its inaccurate model with these parameters put back to
# nominal (the rest stay case 1 / case 2).
ATTRIBUTION = {
    "m55": ("m55",),
    "m66": ("m66",),
    "m55, m66": ("m55", "m66"),
    "m11, m33 (Munk moment)": ("m11", "m33"),
    "m11, m22, m33": ("m11", "m22", "m33"),
    "W, GML": ("W", "GML"),
    "d11 … d66": ("d11", "d22", "d33", "d55", "d66"),
}

# The fluctuation measures of a run under disturbance: key -> (name, unit).
FLUCTUATION_MEASURES = {
    "error": ("error fluctuation", "m"),
    "U": ("std of U", "m/s"),
    "tau_u": ("std of τu", "N"),
    "tau_q": ("std of τq", "N m"),
    "tau_r": ("std of τr", "N m"),
}


@dataclasses.dataclass
class Member:
    """One run of a batch: what it is (``key``), its label and its configuration."""

    key: tuple
    label: str
    config: dict
    scenario: Any = None


@dataclasses.dataclass
class Study:
    """Everything the study ran: per key, the run's trajectory (NumPy) and its result."""

    quick: bool
    durations: dict
    windows: dict
    trajectories: dict = dataclasses.field(default_factory=dict)
    results: dict = dataclasses.field(default_factory=dict)
    timings: list = dataclasses.field(default_factory=list)
    control_period: float | None = None


def log_line(message: str, end: str = "\n") -> None:
    """A progress message of ``jaxauv reproduce`` on stderr (stdout keeps the results)."""
    print(message, end=end, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- the batches


def example_config(
    example: str, controller: str, quick: bool, defaults: str = "calibrated"
) -> dict:
    """``paper_config`` of a paper run, with the quick horizon and window when ``quick``."""
    config = paper_config(example, controller, defaults)
    if quick:
        config["duration"] = QUICK_DURATION[example]
        config["disturbance"] = dict(config["disturbance"], window=list(QUICK_WINDOW))
    return config


def _with_model(member: Member, factors: dict) -> Member:
    """``member`` with its controller's model at ``factors`` × nominal, per parameter."""
    scenario = build_scenario(member.config)
    model = nominal().scaled(factors)
    member.scenario = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, model=model)
    )
    return member


def _paper_members(example: str, controllers, quick: bool) -> list[Member]:
    """The paper's runs of ``controllers``, then the same runs with the previous defaults."""
    paper = [
        Member(("paper", example, c), LABELS[c], example_config(example, c, quick))
        for c in controllers
    ]
    previous = [
        Member(
            ("previous", example, c),
            f"{LABELS[c]} (previous)",
            example_config(example, c, quick, "previous"),
        )
        for c in controllers
    ]
    return paper + previous


def _model_sweep(example: str, controller: str, quick: bool) -> list[Member]:
    """``controller`` with every parameter of its model at each of :data:`MODEL_FACTORS`."""
    return [
        _with_model(
            Member(
                ("model_error", example, controller, f),
                f"{LABELS[controller]} ×{f:g}",
                example_config(example, controller, quick),
            ),
            dict.fromkeys(PARAM_NAMES, f),
        )
        for f in MODEL_FACTORS
    ]


def _pid_extras(example: str, quick: bool) -> list[Member]:
    """PID 2's kd0 sweeps and the attribution of its divergence to model errors."""
    members = []
    for sweep in KD_SWEEPS:
        for kd in KD_GRID:
            # PID 2 of the previous defaults (kd0 = [0.1, 1, 1], with which it diverges) with
            # kd0 raised: the sweep that showed why, kept beside the calibrated gains.
            config = example_config(example, "pid2", quick, "previous")
            kd0 = [0.1, kd, 1.0] if sweep == "pitch" else [0.1, kd, kd]
            config["controller"] = dict(config["controller"], kd0=kd0)
            members.append(Member(("kd_sweep", example, sweep, kd), f"PID 2 kd0={kd0}", config))
    members += _model_sweep(example, "pid2", quick)
    case = "case1" if example == "tanh" else "case2"
    for name, restored in ATTRIBUTION.items():
        member = Member(
            ("attribution", example, name),
            f"PID 2, {name} nominal",
            example_config(example, "pid2", quick),
        )
        factors = {k: 1.0 if k in restored else CASE_FACTORS[case][k] for k in PARAM_NAMES}
        members.append(_with_model(member, factors))
    return members


def _single_runs(example: str, quick: bool) -> list[tuple[str, list[Member]]]:
    """The batches of one run each: the two other fuzzy systems and the integrator check."""
    batches = []
    for name, (family, n_sets) in FUZZY_VARIANTS.items():
        if name == "7-TMF":
            continue
        config = example_config(example, "fuzzy", quick)
        config["fuzzy"] = {"family": family, "sets": n_sets}
        batches.append((f"Fuzzy PID ({name})", [Member(("variant", example, name), name, config)]))
    if not quick:  # one more compile per example; the smoke test leaves it out
        config = example_config(example, "pid2", quick)
        config["substeps"] = SUBSTEPS_CHECK
        batches.append(
            (
                f"PID 2 with {SUBSTEPS_CHECK} RK4 substeps (integrator check)",
                [Member(("substeps", example), "PID 2 substeps", config)],
            )
        )
    return batches


def batches(example: str, quick: bool) -> list[tuple[str, list[Member]]]:
    """The study's batches for one example: (description, members sharing one structure)."""
    pid = _paper_members(example, ("pid1", "pid2"), quick) + _pid_extras(example, quick)
    bs = _paper_members(example, ("bs1", "bs2"), quick) + _model_sweep(example, "bs2", quick)
    fz = _paper_members(example, ("fuzzy",), quick) + _model_sweep(example, "fuzzy", quick)
    return [
        ("PID 1, PID 2, PID 2 kd0 sweeps, model-error sweep and attribution", pid),
        ("Backstepping 1, Backstepping 2, Backstepping 2 model-error sweep", bs),
        ("Fuzzy PID (7-TMF), Fuzzy PID model-error sweep", fz),
        *_single_runs(example, quick),
    ]


# ----------------------------------------------------------------------------- running


def _run_batch(study: Study, members: list[Member]) -> tuple[float, float, list[str]]:
    """Run ``members`` as one batch into ``study``: (seconds, of them compiling, divergences
    of the paper's runs and the variants, as text)."""
    scenarios = [
        m.scenario if m.scenario is not None else build_scenario(m.config) for m in members
    ]
    start = time.perf_counter()
    with CompileTimer() as compiling:
        # checkpoint=False is passed positionally: the vmapped entry's in_axes expect it.
        batch = jax.block_until_ready(simulate_batch(stack(scenarios), False))
    elapsed = time.perf_counter() - start
    batch = jax.tree_util.tree_map(np.asarray, batch)
    T = float(scenarios[0].control_period)
    study.control_period = T
    diverged = []
    for j, m in enumerate(members):
        trajectory = jax.tree_util.tree_map(lambda x, j=j: x[j], batch)
        study.trajectories[m.key] = trajectory
        study.results[m.key] = result = run_result(trajectory, T)
        if m.key[0] in ("paper", "variant") and result["diverged"]:
            diverged.append(f"{m.label} diverged at t = {result['diverged_at_s']:.2f} s")
    return elapsed, compiling.seconds, diverged


def run_study(quick: bool = False, log: Callable[..., None] = log_line) -> Study:
    """Run every batch of both examples; a progress line per batch on ``log``."""
    durations = QUICK_DURATION if quick else FULL_DURATION
    windows = {
        ex: list(QUICK_WINDOW) if quick else paper_config(ex, "fuzzy")["disturbance"]["window"]
        for ex in EXAMPLES
    }
    study = Study(quick, dict(durations), windows)
    plan = [(ex, desc, members) for ex in EXAMPLES for desc, members in batches(ex, quick)]
    study_start = time.perf_counter()
    for i, (example, desc, members) in enumerate(plan, start=1):
        log(
            f"reproduce: [{i:2d}/{len(plan)}] {example}: {desc} "
            f"({len(members)} run{'s' if len(members) > 1 else ''} of "
            f"{durations[example]:g} s) ...",
            end="",
        )
        elapsed, compiling, diverged = _run_batch(study, members)
        study.timings.append(
            {"example": example, "batch": desc, "runs": len(members), "seconds": elapsed}
        )
        # The batches are alike (a compile and a run of a few seconds each): the ETA assumes
        # the remaining ones take the mean so far.
        remaining = (time.perf_counter() - study_start) / i * (len(plan) - i)
        log(
            f" compile {compiling:.1f} s, run {elapsed - compiling:.1f} s"
            + (f" ({'; '.join(diverged)})" if diverged else "")
            + (f"  ETA {clock(remaining)}" if i < len(plan) else "")
        )
    return study


# ----------------------------------------------------------------------------- one run's numbers


def finite(x) -> float | None:
    """A float, or None where it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


def run_result(trajectory, T: float) -> dict:
    """MSE [m²], MAE [m], max ‖ε‖ [m] of one run, or None with ``diverged`` and its time [s]."""
    first_bad = int(np.asarray(trajectory.status.first_bad))
    if bool(np.asarray(trajectory.status.diverged)):
        last = np.asarray(trajectory.state, dtype=float)[max(first_bad - 1, 0)]
        return {
            "mse": None,
            "mae": None,
            "max_error": None,
            "diverged": True,
            "diverged_at_s": round(first_bad * T, 10),
            "transient_share": None,
            "initial_error": None,
            "late_mean_error": None,
            "last_valid_theta": finite(last[3]),
        }
    norm = np.linalg.norm(np.asarray(trajectory.error, dtype=float), axis=-1)
    t = np.asarray(trajectory.t)
    early = t < TRANSIENT
    return {
        "mse": finite(np.mean(norm**2)),
        "mae": finite(np.mean(norm)),
        "max_error": finite(norm.max()),
        "diverged": False,
        "diverged_at_s": None,
        "transient_share": finite(np.sum(norm[early] ** 2) / np.sum(norm**2)),
        "initial_error": finite(norm[0]),
        "late_mean_error": finite(np.mean(norm[t >= t[-1] / 2])),
    }


def steady_state(trajectory, window: float = STEADY_WINDOW) -> dict:
    """Means of u, v [m/s], r [rad/s], τr [N m] and U [m/s] over the last ``window`` s.

    ``trajectory`` is one run (not a batch). Also returns the window [t0, t1] [s] and the
    standard deviation of each quantity over it (a settled run has small ones).
    """
    t = np.asarray(trajectory.t, dtype=float)
    state = np.asarray(trajectory.state, dtype=float)
    tau = np.asarray(trajectory.tau, dtype=float)
    T = t[1] - t[0]
    keep = t >= t[-1] + T - window - 1e-9
    values = {
        "u": state[keep, 5],
        "v": state[keep, 6],
        "r": state[keep, 9],
        "tau_r": tau[keep, 2],
        "U": np.linalg.norm(state[keep, 5:8], axis=-1),
    }
    return {
        "window_s": [float(t[keep][0]), float(t[-1] + T)],
        "mean": {k: float(v.mean()) for k, v in values.items()},
        "std": {k: float(v.std()) for k, v in values.items()},
    }


def ellipse_steady_state(defaults: str = "calibrated") -> dict:
    """:func:`steady_state` of the full 200 s ellipse fuzzy PID run, run alone, with
    the calibrated or the ``"previous"`` defaults."""
    scenario = build_scenario(paper_config("ellipse", "fuzzy", defaults))
    return steady_state(jax.tree_util.tree_map(np.asarray, simulate(scenario, False)))


def disturbance_fluctuation(trajectory, window) -> dict | None:
    """How much a run fluctuates while the disturbance acts (t_on ≤ t ≤ t_off).

    ``error``: RMS of ε − mean(ε) over the window [m] (oscillation, not offset); ``U``: standard
    deviation of U [m/s]; ``tau_u``, ``tau_q``, ``tau_r``: standard deviations of the inputs
    [N, N m]. None for a diverged run. This is our measure of the paper's qualitative
    "smoother" / "less fluctuant" (§4.1, §4.2), which the paper does not define.
    """
    if bool(np.asarray(trajectory.status.diverged)):
        return None
    t = np.asarray(trajectory.t, dtype=float)
    keep = (t >= window[0]) & (t <= window[1])
    err = np.asarray(trajectory.error, dtype=float)[keep]
    state = np.asarray(trajectory.state, dtype=float)[keep]
    tau = np.asarray(trajectory.tau, dtype=float)[keep]
    dev = err - err.mean(axis=0)
    return {
        "error": float(np.sqrt(np.mean(np.sum(dev**2, axis=-1)))),
        "U": float(np.linalg.norm(state[:, 5:8], axis=-1).std()),
        "tau_u": float(tau[:, 0].std()),
        "tau_q": float(tau[:, 1].std()),
        "tau_r": float(tau[:, 2].std()),
    }
