"""The common edits without nested ``replace``: ``load_scenario(..., duration=, overrides=)`` and
``with_settings`` give the scenario that a file with those values would, and refuse what a
file would refuse, with the file's message."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import tree_allclose

import jaxauv
from jaxauv import metrics
from jaxauv.scenario import build_scenario, paper_config
from jaxauv.scenario_file import apply_overrides, validate

KP0 = [1.0, 2.0, 2.0]


def _paper_with(example, controller, **controller_keys):
    config = paper_config(example, controller)
    config["controller"] |= controller_keys
    return config


def test_load_scenario_overrides_are_the_file_with_those_values():
    got = jaxauv.load_scenario(
        "ellipse_fuzzy",
        duration=60.0,
        overrides={"controller.kp0": KP0, "initial": {"position": [60.0, 1.0, 0.5]}},
    )
    config = _paper_with("ellipse", "fuzzy", kp0=KP0) | {"duration": 60.0}
    config["initial"]["position"] = [60.0, 1.0, 0.5]
    assert got.n_samples == 1200
    assert tree_allclose(got, build_scenario(validate(config)), rtol=0)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"controller.kp0": [1.0, 2.0]}, "controller.kp0 has 2 entries; expected 3"),
        ({"controller.kpp0": [1.0, 2.0, 2.0]}, "controller.kpp0 is not a known key"),
        ({"duration": 61.01}, "duration is 61.01 s, which is 1220.2 control periods"),
        ({"initial.attitude": [2.0, 0.0]}, "initial.attitude[0] (theta) is 2.0"),
    ],
)
def test_load_scenario_overrides_are_checked_like_the_file(overrides, message):
    with pytest.raises(ValueError) as info:
        jaxauv.load_scenario("tanh_pid1", overrides=overrides)
    text = str(info.value)
    assert message in text and text.startswith("tanh_pid1 with ") and "\n" not in text


def test_apply_overrides_dotted_and_nested():
    base = {"a": 1, "t": {"x": 1, "y": 2}}
    assert apply_overrides(base, {"t.x": 5, "t": {"y": 7}, "u.v": 3}, b=None) == {
        "a": 1, "t": {"x": 5, "y": 7}, "u": {"v": 3}
    }
    assert base == {"a": 1, "t": {"x": 1, "y": 2}}  # not modified in place
    with pytest.raises(ValueError, match="'a.b': a is not a table"):
        apply_overrides(base, {"a.b": 1})


def test_with_settings_equals_the_rebuilt_scenario():
    base = jaxauv.paper_scenario("tanh", "fuzzy")
    got = jaxauv.with_settings(
        base, duration=30.0, kp0=KP0, kd0=[0.2, 1.0, 1.0], attitude=[0.1, 0.2],
        velocity=[1.0, 0.0, 0.0, 0.0, 0.0], name="mine",
    )
    config = _paper_with("tanh", "fuzzy", kp0=KP0, kd0=[0.2, 1.0, 1.0])
    config |= {"duration": 30.0, "name": "mine"}
    config["initial"] |= {"attitude": [0.1, 0.2], "velocity": [1.0, 0.0, 0.0, 0.0, 0.0]}
    assert tree_allclose(got, build_scenario(validate(config)), rtol=0)
    assert tree_allclose(jaxauv.with_settings(base), base, rtol=0)  # nothing given: unchanged


@pytest.mark.parametrize(
    ("settings", "error", "message"),
    [
        ({"kp0": [1.0, 2.0]}, ValueError, "with_settings: controller.kp0 has 2 entries"),
        ({"ki0": [0.1, math.nan, 0.1]}, ValueError, "controller.ki0[1] is nan"),
        ({"duration": 10.01}, ValueError, "duration is 10.01 s, which is 200.2 control periods"),
        ({"attitude": [1.6, 0.0]}, ValueError, "initial.attitude[0] (theta) is 1.6"),
        ({"position": [[0.0, 0.0, 0.0]] * 2}, ValueError, "initial.position has shape (2, 3)"),
        ({"duration": "10"}, TypeError, "duration is '10'; expected a number of seconds"),
    ],
)
def test_with_settings_refuses_like_a_file(settings, error, message):
    with pytest.raises(error) as info:
        jaxauv.with_settings(jaxauv.paper_scenario("ellipse", "pid1"), **settings)
    assert message in str(info.value)


def test_with_settings_gains_need_a_pid_controller():
    with pytest.raises(ValueError, match="BacksteppingController, which has no PID gains"):
        jaxauv.with_settings(jaxauv.paper_scenario("ellipse", "bs1"), kp0=KP0)


def test_with_settings_broadcasts_over_a_batch():
    runs = [jaxauv.paper_scenario("ellipse", "pid1", duration=1.0) for _ in range(3)]
    batch = jaxauv.stack_scenarios(runs)
    got = jaxauv.with_settings(batch, kp0=KP0, position=[[0.0, 0.0, float(i)] for i in range(3)])
    np.testing.assert_array_equal(got.controller.gains.kp, np.tile(KP0, (3, 1)))
    np.testing.assert_array_equal(got.initial_state[:, 2], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(got.initial_state[:, 3:], batch.initial_state[:, 3:])


@pytest.mark.slow
def test_gradient_through_with_settings_matches_finite_differences():
    """d MSE / d kp0 through ``with_settings`` (traced gains, shape-checked only) against a
    central difference: on a 2 s PID run the MSE is smooth in kp0, so a step of 1e-5 leaves a
    truncation error far below the 1e-5 relative tolerance."""
    scenario = jaxauv.paper_scenario("ellipse", "pid1", duration=2.0)

    @jax.jit
    def loss(kp0):
        return metrics.mse(jaxauv.simulate(jaxauv.with_settings(scenario, kp0=kp0)))

    kp0 = jnp.asarray([0.5, 1.0, 1.0])
    grad = jax.grad(loss)(kp0)
    h = 1e-5
    for i in range(3):
        e = jnp.zeros(3).at[i].set(h)
        fd = (loss(kp0 + e) - loss(kp0 - e)) / (2 * h)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-5, atol=1e-12)


def test_with_settings_path():
    base = jaxauv.paper_scenario("ellipse", "pid1", duration=1.0)

    def figure_eight(s):
        return 40.0 * jnp.sin(0.02 * s), 20.0 * jnp.sin(0.04 * s), 5.0 + 0.0 * s

    got = jaxauv.with_settings(base, path=jaxauv.CustomPath(figure_eight))
    np.testing.assert_allclose(got.path(jnp.asarray(0.0)), [0.0, 0.0, 5.0])
    assert got.controller is base.controller
    with pytest.raises(TypeError, match="expected a path"):
        jaxauv.with_settings(base, path=[0.0, 1.0])
