"""Gradients through the whole closed loop (issue 2): ``jax.grad`` of a run's MSE against
central finite differences, float64, over a 60 s run (diffrax ``test_adjoint.py`` style)."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxauv
from jaxauv import fuzzy
from jaxauv.scenario import paper_scenario

sys.path.insert(0, str(Path(__file__).parents[1] / "experiments"))
import residuals  # noqa: E402

DURATION = 60.0


def _base(defuzz, family, tnorm):
    scenario = paper_scenario("ellipse", "fuzzy", duration=DURATION)
    system = fuzzy.paper_system(family=family, tnorm=tnorm, defuzz=defuzz)
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, system=system)
    )


def _targets(scenario):
    c = scenario.controller
    return {
        "kp0": c.gains.kp,
        "kd0": c.gains.kd,
        "output_scale": c.output_scale,
        "input_centres": c.system.input_centres,
        "output_centres": c.system.output_centres,
    }


def _with(scenario, t):
    c = scenario.controller
    system = dataclasses.replace(
        c.system, input_centres=t["input_centres"], output_centres=t["output_centres"]
    )
    gains = dataclasses.replace(c.gains, kp=t["kp0"], kd=t["kd0"])
    controller = dataclasses.replace(c, gains=gains, output_scale=t["output_scale"], system=system)
    return dataclasses.replace(scenario, controller=controller)


def _loss_fn(scenario):
    @jax.jit
    def loss(t):
        return jaxauv.metrics.mse(jaxauv.simulate(_with(scenario, t)))

    return loss


@pytest.fixture(scope="module")
def smooth():
    scenario = _base("centre_of_sets", "gaussian", "product")
    loss = _loss_fn(scenario)
    t0 = _targets(scenario)
    return loss, t0, jax.jit(jax.grad(loss))(t0)


# (target, flat indices checked by finite differences: every entry of the gains and the output
# scales; interior and end centres of the memberships, since each FD costs two runs).
CHECKS = [
    ("kp0", None),
    ("kd0", None),
    ("output_scale", None),
    ("input_centres", [1, 3, 5, 8, 10, 12]),
    ("output_centres", [1, 3, 5, 9, 11, 15, 17, 19]),
]


@pytest.mark.parametrize("name, indices", CHECKS)
def test_grad_matches_central_differences(smooth, name, indices):
    loss, t0, grad = smooth
    assert float(loss(t0)) > 0 and np.isfinite(float(loss(t0)))
    g = np.asarray(grad[name]).ravel()
    x = np.asarray(t0[name]).ravel()
    indices = range(x.size) if indices is None else indices
    for i in indices:
        # A 1200-step run carries ~1e-13 relative rounding noise, so h is not tiny: the
        # measured FD plateau lies between 1e-5 and 1e-3 relative step.
        h = 1e-4 * max(abs(x[i]), 1e-2)
        def at(delta, i=i):
            v = x.copy()
            v[i] += delta
            return float(loss({**t0, name: jnp.asarray(v.reshape(np.shape(t0[name])))}))
        fd = (at(h) - at(-h)) / (2 * h)
        # Central differences in float64: truncation O(h²) and rounding ~1e-13·L/h are far
        # below 1e-5 of the gradient's scale; entries with a vanishing derivative are judged
        # against the largest entry of that target (the 1e-5 relative).
        scale = max(abs(fd), abs(g[i]), 1e-3 * np.abs(g).max())
        assert abs(g[i] - fd) <= 1e-5 * scale, (name, i, g[i], fd)


@pytest.mark.slow
@pytest.mark.parametrize("defuzz", ["centroid", "exact"])
def test_grad_through_exact_mamdani_is_finite_and_nonzero(defuzz):
    scenario = _base(defuzz, "triangular", "min")
    grad = jax.jit(jax.grad(_loss_fn(scenario)))(_targets(scenario))
    for name, g in grad.items():
        g = np.asarray(g)
        assert np.all(np.isfinite(g)), name
        assert np.abs(g).max() > 0, name


@pytest.mark.parametrize("defuzz", ["exact", "centroid", "centre_of_sets"])
def test_gain_gradient_keeps_only_the_schedulers_partials(defuzz):
    """With the fuzzy system a constant, reverse mode through a sample step keeps the
    scheduler's six partials (∂/∂e and ∂/∂ec of three increments) for each of three channels,
    18 values per lane, not its intermediates (2,220 for the exact centroid through the general
    rules): a gradient that fell back to those would still be right, and this would notice."""
    files = residuals.by_file(residuals.saved_residuals(defuzz))
    scheduler = sum(count for name, count in files.items() if name.startswith("jaxauv/fuzzy/"))
    assert scheduler == 18, files


@pytest.mark.slow  # a subprocess that compiles and profiles two gradients
@pytest.mark.parametrize("controller", ["fuzzy", "pid2"])
def test_profile_loops_attributes_the_gradients_two_loops(controller):
    """``experiments/profile_loops.py``, which the README's account of the gradient's cost
    quotes, still finds the forward and backward loops' kernels in the trace and their source
    files in XLA's metadata (in a subprocess, where the script sets its trace flag before JAX
    starts); with a PID, the same loops without the scheduler."""
    script = Path(__file__).parents[1] / "experiments" / "profile_loops.py"
    result = subprocess.run(
        [sys.executable, str(script), "--batch", "8", "--steps", "5", "--controller", controller],
        capture_output=True, text=True, timeout=300, check=True,
    )
    lines = result.stdout.splitlines()
    assert lines[0].startswith("wall: forward "), result.stdout
    loops = {line.split(":")[0]: line for line in lines if line.startswith("loop ")}
    assert set(loops) == {"loop 0", "loop 1"}, result.stdout
    # The plant's and the guidance's JVP rules leave the backward loop no kernel whose
    # instructions come mostly from plant.py or guidance.py: their transposes are counted
    # under closed_loop.py, whose sample step and RK4 stages call them.
    assert "plant.py" in loops["loop 0"] and "guidance.py" in loops["loop 0"], result.stdout
    assert "closed_loop.py" in loops["loop 1"], result.stdout
    assert ("jaxauv/fuzzy/" in loops["loop 0"]) == (controller == "fuzzy"), result.stdout
