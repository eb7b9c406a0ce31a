"""Held-out evaluation of a (tuned) scenario on Monte Carlo realisations, statistics only.

Tuning selects parameters on its validation stream; a report needs a third, untouched set of
realisations (``setup.TEST_STREAM``), typically of the full horizon and the scenario's own
disturbance windows, and the same realisations for every controller compared (realisation i
comes from ``fold_in(key, i)`` alone, and each uncertainty model from its own stream, so
switching the model error off for "PID 1 with the exact model" leaves the disturbances and
initial states of the realisations unchanged).
"""

from __future__ import annotations

import math

import jax
import numpy as np

from jaxauv.closed_loop import simulate_batch
from jaxauv.scenario import Scenario
from jaxauv.uncertainty import UncertaintySpec, sample_scenarios


def held_out(scenario: Scenario, spec: UncertaintySpec, key: jax.Array | int, n: int = 256
             ) -> dict[str, np.ndarray]:
    """Per-realisation ``mse`` [m²], ``mae`` [m], ``max_error`` [m], ``control_effort`` and
    ``bad`` (diverged) of realisations 0 … n−1 of ``scenario`` under ``spec`` from ``key``."""
    batch, _ = sample_scenarios(scenario, spec, key, n)
    summary = jax.device_get(simulate_batch(batch, record=False))
    return {
        "mse": np.asarray(summary.mse),
        "mae": np.asarray(summary.mae),
        "max_error": np.asarray(summary.max_error),
        "control_effort": np.asarray(summary.control_effort),
        "bad": np.asarray(summary.status.diverged),
    }


def statistics(results: dict[str, np.ndarray]) -> dict[str, float | int | None]:
    """Mean and median MSE, mean MAE over the realisations that stayed valid, the failure
    count and rate (``None`` where no realisation stayed valid)."""
    ok = ~results["bad"]
    pick = lambda f, x: float(f(x[ok])) if ok.any() else None  # noqa: E731
    return {
        "n": int(ok.size),
        "failures": int((~ok).sum()),
        "failure_rate": float((~ok).mean()),
        "mse_mean": pick(np.mean, results["mse"]),
        "mse_median": pick(np.median, results["mse"]),
        "mae_mean": pick(np.mean, results["mae"]),
        "mse_p90": pick(lambda x: np.percentile(x, 90), results["mse"]),
    }


def paired_ratio(a: dict[str, np.ndarray], b: dict[str, np.ndarray], field: str = "mse"
                 ) -> float | None:
    """Mean of ``field`` of ``a`` over mean of ``b``, over the realisations valid in both."""
    ok = ~a["bad"] & ~b["bad"]
    if not ok.any():
        return None
    ratio = float(np.mean(a[field][ok]) / np.mean(b[field][ok]))
    return ratio if math.isfinite(ratio) else None
