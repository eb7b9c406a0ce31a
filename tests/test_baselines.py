"""The NumPy baseline of the benchmark computes what ``jaxauv`` computes (so the speed ratio in
``experiments/benchmark.py`` compares equal computations)."""

import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxauv
from jaxauv.closed_loop import summary_of
from jaxauv.scenario import DEFAULTS, paper_scenario

sys.path.insert(0, str(Path(__file__).parents[1] / "experiments" / "baselines"))
from numpy_closed_loop import EllipseFuzzyPID  # noqa: E402

DURATION = 10.0  # s, 200 samples: long enough for the fuzzy gains to move through many rules


def _initial_states():
    base = np.array([64.0, 3.0, 0.0, 0.0, 3 * np.pi / 4, 1.5, 0.0, 0.0, 0.0, 0.0])
    offsets = np.array(
        [
            np.zeros(10),
            [2.0, -3.0, 1.0, 0.02, 0.3, 0.2, 0.1, 0.0, 0.0, 0.01],
            [-4.0, 5.0, -1.0, -0.02, -0.5, -0.3, 0.0, 0.05, 0.0, -0.01],
            [1.0, 8.0, 2.0, 0.0, 1.0, 0.3, -0.1, 0.0, 0.0, 0.0],
        ]
    )
    return base + offsets


@pytest.mark.parametrize("defuzz", ["centroid", "exact"])
def test_numpy_baseline_matches_jaxauv(defuzz):
    x0 = _initial_states()
    n = int(round(DURATION / 0.05))
    gains = {k: DEFAULTS["controller"][k] for k in ("kp0", "ki0", "kd0")}  # the reference's
    ours = EllipseFuzzyPID(defuzz=defuzz, **gains).run(x0, n)
    base = paper_scenario("ellipse", "fuzzy", duration=DURATION, fuzzy={"defuzz": defuzz})
    run = jax.jit(lambda s: jaxauv.rollout(s, record=False)[0])
    for i, x in enumerate(x0):
        scenario = dataclasses.replace(base, initial_state=jnp.asarray(x))
        carry = run(scenario)
        summary = summary_of(scenario, carry)
        assert not bool(summary.status.diverged)
        # Same equations, different order of floating-point operations: agreement to
        # rounding, amplified a little by 200 closed-loop samples (1e-9 relative).
        np.testing.assert_allclose(ours["state"][i], np.asarray(carry.X), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ours["s"][i], float(carry.s), rtol=1e-9)
        for name in ("mse", "mae", "max_error", "control_effort"):
            np.testing.assert_allclose(
                ours[name][i], float(getattr(summary, name)), rtol=1e-9, err_msg=name
            )
