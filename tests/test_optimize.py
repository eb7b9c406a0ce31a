"""Tuning (issue 5): scenario files that carry tuned fuzzy parameters, the target
parameterisation, the tuning objective's gradient, resume, and the tuned scenario file.

Runs are short (10–20 s) and batches tiny, so the whole file stays near a minute on two cores;
the compiled programs are shared between tests through module-level fixtures.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json

import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from conftest import tree_allclose
from hypothesis import given, settings

import jaxauv_cli as cli
import optimize
import optimize.cli
from jaxauv import fuzzy
from jaxauv.fuzzy import paper_rule_indices
from jaxauv.scenario import build_scenario, paper_config
from jaxauv.scenario_file import dump_config, load_config, load_scenario, validate

# --------------------------------------------------------------------------------------------
# Scenario files: optional [fuzzy] keys for tuned membership parameters and rules


def _fuzzy_config(**fuzzy):
    config = paper_config("tanh", "fuzzy")
    config["fuzzy"] = fuzzy
    return config


def test_fuzzy_parameter_keys_round_trip_through_a_file(tmp_path):
    centres = [[-0.3, -0.22, -0.1, 0.0, 0.12, 0.25, 0.3], [-1.5, -1.0, -0.5, 0.1, 0.5, 1.0, 1.5]]
    rules = np.eye(7)[np.full((3, 7, 7), 3)]
    rules[1, 2, 4] = [0, 0, 0.25, 0.75, 0, 0, 0]  # a soft consequent
    path = tmp_path / "tuned.toml"
    path.write_text(dump_config(validate(_fuzzy_config(input_centres=centres, rules=rules))))
    system = load_scenario(path).controller.system
    np.testing.assert_array_equal(system.input_centres, centres)
    np.testing.assert_array_equal(system.rules, rules)
    # Keys not given keep the paper's values.
    np.testing.assert_array_equal(system.output_centres[0], np.linspace(0.0, 3.0, 7))
    # Soft rules need the dense engine: a static support would ignore weights off the table.
    assert system.rule_support is None


def test_one_hot_rules_keep_a_rule_support_of_their_own():
    table = paper_rule_indices(7)
    table[2, 0, 0] = 6  # one cell changed from the paper's table
    system = build_scenario(_fuzzy_config(rules=np.eye(7)[table])).controller.system
    assert system.rule_support is not None
    np.testing.assert_array_equal(np.array(system.rule_support), table)


EC_CENTRES = [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]


@pytest.mark.parametrize(
    "fuzzy, words",
    [
        (
            {"input_centres": [[-0.3, -0.2, -0.1, 0.0, 0.1, 0.05, 0.3], EC_CENTRES]},
            ["fuzzy.input_centres row e", "strictly ascending"],
        ),
        (
            {"input_centres": [[-0.4, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3], EC_CENTRES]},
            ["fuzzy.input_centres row e", "inside the universe [-0.3, 0.3]"],
        ),
        ({"output_centres": [[0.0, 1.0, 2.0]]}, ["fuzzy.output_centres", "3 rows (dkp, dki, dkd)"]),
        ({"input_widths": [[0.1] * 7] * 2}, ["fuzzy.input_widths", "'gaussian' family"]),
        ({"rules": [[1.0]]}, ["fuzzy.rules has shape (1, 1)", "(3, 7, 7, 7)"]),
        ({"rules": np.full((3, 7, 7, 7), 2.0)}, ["fuzzy.rules", "outside [0, 1]"]),
        ({"rulez": 1}, ["fuzzy.rulez", "did you mean 'rules'"]),
    ],
)
def test_bad_fuzzy_parameters_are_refused_with_the_key(fuzzy, words):
    with pytest.raises(ValueError) as err:
        validate(_fuzzy_config(**fuzzy))
    for word in words:
        assert word in str(err.value), (word, str(err.value))


def test_default_optimizer_takes_a_learning_rate_schedule():
    """A schedule's rate applies step by step: its steps equal those of constant rates at the
    schedule's values, and the checkpoint's optimizer digest tells it from either."""
    params = {"x": jnp.array([0.5, -1.0, 2.0])}
    grad = {"x": jnp.array([0.3, -0.2, 1e-3])}
    schedule = optax.cosine_decay_schedule(0.1, decay_steps=4, alpha=0.1)
    scheduled = optimize.default_optimizer(schedule)
    state = scheduled.init(params)
    steps = []
    for _ in range(2):
        updates, state = scheduled.update(grad, state, params)
        steps.append(np.asarray(updates["x"]))
    for k, step in enumerate(steps):
        constant = optimize.default_optimizer(float(schedule(k)))
        c_state = constant.init(params)
        for _ in range(k + 1):
            c_updates, c_state = constant.update(grad, c_state, params)
        np.testing.assert_allclose(step, np.asarray(c_updates["x"]), rtol=1e-12)
    assert float(schedule(1)) < 0.1
    digests = {optimize.setup.optimizer_digest(o, params)
               for o in (scheduled, optimize.default_optimizer(0.1),
                         optimize.default_optimizer(float(schedule(1))))}
    assert len(digests) == 3


def test_gaussian_widths_are_accepted_and_must_be_positive():
    widths = [[0.05] * 7, [0.2] * 7]
    full = validate(_fuzzy_config(family="gaussian", input_widths=widths))
    assert full["fuzzy"]["input_widths"] == widths
    with pytest.raises(ValueError, match="expected widths > 0"):
        validate(_fuzzy_config(family="gaussian", input_widths=[[0.05] * 7, [0.0] * 7]))


# --------------------------------------------------------------------------------------------
# Tuning. Every test below uses one scenario structure (name, horizon, batch size, smooth
# fuzzy system), so the compiled loss-and-gradient and forward programs are shared.

NAME = "optimize_test"
DURATION = 10.0  # s: 200 samples
B = 2
ALL_TARGETS = "gains,scales,membership,rules,guidance"


def _config() -> dict:
    config = paper_config("tanh", "fuzzy")
    # Gaussian sets, product t-norm and the centre-of-sets defuzzifier: smooth everywhere, so
    # finite differences converge (the Mamdani modes are differentiable only almost everywhere).
    config |= {"name": NAME, "duration": DURATION,
               "fuzzy": {"family": "gaussian", "tnorm": "product", "defuzz": "centre_of_sets"}}
    return validate(config)


@pytest.fixture(scope="module")
def base():
    return build_scenario(_config())


@pytest.fixture(scope="module")
def setup(base):
    return optimize.make_setup(base, ALL_TARGETS, optimize.Objective(), 7, validation_size=B)


@pytest.fixture(scope="module")
def batch(setup):
    return setup.train_batch(0, B)


def _generic_point(setup):
    """The initial raw parameters, with every rule's consequent moved off its integer index:
    the hat weights have kinks at integers, where central differences straddle two pieces."""
    raw = setup.space.encode()
    rules = np.asarray(raw["rules"])
    raw["rules"] = jnp.asarray(np.where(rules < 6, rules + 0.3, rules - 0.3))
    return raw


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["gains", "scales", "membership", "rules", "guidance"])
def test_objective_gradient_matches_central_differences(setup, batch, kind):
    space = setup.space
    mask = optimize.select_mask(space, kind)
    trainable, frozen = optimize.partition(_generic_point(setup), mask)
    objective = optimize.Objective()
    # Every leaf differentiated, whatever the mask: one compiled program for all kinds (the
    # frozen entries' zero gradient is checked below).
    loss, grad, info = optimize.loss_and_grad(trainable, frozen, mask, space, batch, objective,
                                              leaves=space.names)
    assert not np.any(info["bad"]) and np.isfinite(float(loss))
    rng = np.random.default_rng(0)
    direction = {n: jnp.where(m, rng.standard_normal(m.shape), 0.0) for n, m in mask.items()}
    norm = np.sqrt(sum(float(jnp.sum(d * d)) for d in direction.values()))
    direction = {n: d / norm for n, d in direction.items()}
    h = 1e-5  # raw units (a relative change of 1e-5 for log-scaled leaves)

    def at(step):
        moved = {n: trainable[n] + step * direction[n] for n in trainable}
        return float(optimize.batch_losses(moved, frozen, mask, space, batch, objective)[0])

    fd = (at(h) - at(-h)) / (2 * h)
    analytic = sum(float(jnp.sum(grad[n] * direction[n])) for n in grad)
    # Central differences in float64 over 200 samples: truncation O(h²) ~1e-10 and rounding
    # ~1e-13·L/h ~1e-7 of the loss, both far below 1e-5 of a directional derivative of O(1).
    assert abs(analytic - fd) <= 1e-5 * max(abs(fd), 1e-3 * float(loss)), (kind, analytic, fd)
    # Frozen entries get exactly zero gradient.
    for n, m in mask.items():
        assert np.all(np.asarray(grad[n])[~np.asarray(m)] == 0.0), n


finite_floats = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)
# exp of a log-scaled leaf stays a positive finite float for |raw| < 709.
log_floats = st.floats(-700.0, 700.0, allow_nan=False, allow_infinity=False)
_decode = jax.jit(lambda space, raw, mask: space.decode(raw, mask))
CONSTRAINED = ("input_centres", "output_centres", "input_widths", "output_widths", "rules")


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_decoded_parameters_are_valid_for_any_raw_values(setup, data):
    """Any finite update of the raw parameters (any optimizer, any step) leaves centres
    strictly ascending with the ends on the universe's ends, widths positive, rule weights
    in [0, 1] summing to one, and positive leaves positive."""
    space = setup.space
    raw = space.encode()
    mask = {n: jnp.ones(np.shape(m), bool) for n, m in setup.mask.items()}
    for n in space.names:
        elements = finite_floats if n in CONSTRAINED else log_floats
        raw[n] = jnp.asarray(data.draw(hnp.arrays(np.float64, np.shape(raw[n]),
                                                  elements=elements), label=n))
    values = _decode(space, raw, mask)
    for side, universe in (("input", fuzzy.PAPER_INPUT_UNIVERSE),
                           ("output", fuzzy.PAPER_OUTPUT_UNIVERSE)):
        centres = np.asarray(values[f"{side}_centres"])
        assert np.all(np.diff(centres, axis=-1) > 0), centres  # strictly ascending
        np.testing.assert_array_equal(centres[:, 0], np.array(universe)[:, 0])  # ends fixed
        np.testing.assert_array_equal(centres[:, -1], np.array(universe)[:, 1])
        widths = np.asarray(values[f"{side}_widths"])
        assert np.all(np.isfinite(widths) & (widths > 0))
    rules = np.asarray(values["rules"])
    assert np.all((rules >= 0) & (rules <= 1))
    np.testing.assert_allclose(rules.sum(-1), 1.0, rtol=1e-15)
    for n in optimize.targets.POSITIVE_LEAVES:
        value = np.asarray(values[n])
        assert np.all(np.isfinite(value) & (value > 0)), (n, value)


def test_frozen_and_untouched_leaves_decode_to_their_original_bits(setup):
    space = setup.space
    mask = optimize.select_mask(space, "kp0.psi")
    values = space.decode(space.encode(), mask)
    for n in space.names:
        if n != "kp0":
            np.testing.assert_array_equal(values[n], space.original[n])
    np.testing.assert_array_equal(values["kp0"][:2], space.original["kp0"][:2])
    np.testing.assert_allclose(values["kp0"][2], space.original["kp0"][2], rtol=1e-15)


def test_softmax_rules_start_near_the_table_and_stay_weights(base):
    space = optimize.ParameterSpace.of(base, rules="softmax")
    mask = optimize.select_mask(space, "rules")
    rules = np.asarray(space.decode(space.encode(), mask)["rules"])
    table = np.asarray(space.original["rules"])
    assert np.abs(rules - table).max() < 3e-3  # e^8 / (e^8 + 6) = 0.998 on the chosen set
    np.testing.assert_allclose(rules.sum(-1), 1.0, rtol=1e-14)


def test_targets_are_checked_by_name(setup):
    with pytest.raises(ValueError, match="'kp' is not a tunable leaf"):
        optimize.select_mask(setup.space, "kp")
    with pytest.raises(ValueError, match="channels"):
        optimize.select_mask(setup.space, "rules.psi")
    mask = optimize.select_mask(setup.space, "kp0.psi,output_scale.u")
    assert np.asarray(mask["kp0"]).tolist() == [False, False, True]
    assert np.asarray(mask["output_scale"]).tolist() == [[True] * 3, [False] * 3, [False] * 3]
    assert optimize.targets.count(mask) == 4


class Interrupted(Exception):
    """Stands in for a kill: raised from the callback after a row is logged."""


def _tune(base, out, steps, stop_at=None, resume=False):
    def callback(row):
        if row["step"] == stop_at:
            raise Interrupted

    return optimize.tune(base, ALL_TARGETS, key=7, steps=steps, batch_size=B,
                         validation_size=B, validation_every=2, out=out, resume=resume,
                         callback=callback)


@pytest.fixture(scope="module")
def uninterrupted_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("uninterrupted")


@pytest.fixture(scope="module")
def uninterrupted(base, uninterrupted_dir):
    return _tune(base, uninterrupted_dir, steps=5)


@pytest.fixture
def finished(uninterrupted, uninterrupted_dir, tmp_path):
    """A copy of the uninterrupted run's directory (checkpoint at step 5) to resume from."""
    import shutil

    return shutil.copytree(uninterrupted_dir, tmp_path / "run")


def _resume(base, out, **changes):
    kwargs = dict(key=7, steps=5, batch_size=B, validation_size=B, validation_every=2,
                  out=out, resume=True) | changes
    return optimize.tune(changes.pop("scenario", base), ALL_TARGETS,
                         **{k: v for k, v in kwargs.items() if k != "scenario"})


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"optimizer": optimize.default_optimizer(0.1)}, "optimizer_digest differs"),
        ({"batch_size": B + 1}, f"batch_size: checkpoint {B}, now {B + 1}"),
        ({"validation_every": 1}, "validation_every: checkpoint 2, now 1"),
        ({"key": 8}, "key: checkpoint"),
        ({"train_duration": 1.0}, "train_samples"),
    ],
    ids=["lr", "batch", "validate-every", "seed", "horizon"],
)
@pytest.mark.slow
def test_resume_refuses_a_changed_setting(base, finished, changes, expected):
    with pytest.raises(optimize.checkpoint.CheckpointError) as info:
        _resume(base, finished, **changes)
    message = str(info.value)
    assert message.startswith(str(finished / "checkpoint.npz")) and expected in message, message


def test_resume_refuses_an_edited_scenario(base, finished):
    edited = dataclasses.replace(
        base, guidance=dataclasses.replace(base.guidance, speed=jnp.asarray(1.5))
    )
    with pytest.raises(optimize.checkpoint.CheckpointError, match="scenario_digest differs"):
        _resume(base, finished, scenario=edited)


def test_resume_refuses_fewer_steps_than_done(base, finished):
    with pytest.raises(ValueError, match="steps is 3, but .* is at step 5; expected steps >= 5"):
        _resume(base, finished, steps=3)


@pytest.mark.slow
def test_resume_refuses_a_non_finite_leaf_and_cleans_temporaries(base, finished):
    path = finished / "checkpoint.npz"
    stale = finished / ".checkpoint.npz.k1ll3d00.tmp"
    stale.write_bytes(b"torn by a kill")
    result = _resume(base, finished)  # the run is complete: nothing left to do
    assert [r["step"] for r in result.log] == [0, 1, 2, 3, 4, 5]
    assert not stale.exists()
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    first = next(k for k in sorted(arrays) if k.startswith("trainable/"))
    arrays[first] = np.full_like(arrays[first], np.nan)
    np.savez(path, **arrays)
    with pytest.raises(optimize.checkpoint.CheckpointError, match="non-finite values"):
        _resume(base, finished)


@pytest.mark.parametrize(
    ("state", "expected"),
    [
        ([1, 2], "its state is [1, 2]; expected the keys step, elapsed (and optionally done)"),
        ({"step": 1}, "its state has the keys ['step']; expected the keys step, elapsed"),
        ({"step": 1, "elapsed": 0.0, "extra": 1}, "has the keys ['elapsed', 'extra', 'step']"),
        ({"step": True, "elapsed": 0.0}, "state.step is True; expected an integer"),
        ({"step": 1, "elapsed": "0"}, "state.elapsed is '0'; expected a number"),
        ({"step": 1, "elapsed": 0, "done": 1}, "state.done is 1; expected true or false"),
    ],
    ids=["not-a-table", "missing", "unknown", "bool-for-int", "str-for-number", "int-for-bool"],
)
def test_checkpoint_state_keys_are_refused_by_name(state, expected):
    kinds, optional = {"step": int, "elapsed": (int, float)}, {"done": bool}
    with pytest.raises(optimize.checkpoint.CheckpointError) as info:
        optimize.checkpoint.checked_state_keys(state, "run/checkpoint.npz", kinds, optional)
    assert str(info.value).startswith("run/checkpoint.npz: ") and expected in str(info.value)
    assert optimize.checkpoint.checked_state_keys(
        {"step": 0, "elapsed": 1.5, "done": False}, "p", kinds, optional)["step"] == 0


def test_resume_refuses_a_mistyped_state_entry(base, finished):
    path = finished / "checkpoint.npz"
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(bytes(arrays["meta"]).decode())
    meta["state"]["best_step"] = False
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(optimize.checkpoint.CheckpointError,
                       match="state.best_step is False; expected an integer"):
        _resume(base, finished)


@pytest.mark.slow
def test_resume_gives_the_losses_of_an_uninterrupted_run(base, uninterrupted, tmp_path):
    with pytest.raises(Interrupted):
        _tune(base, tmp_path, steps=5, stop_at=3)
    # The last checkpoint is at step 2: the kill lost one step, at most validation_every.
    _, meta = optimize.checkpoint.load(tmp_path / "checkpoint.npz", {})
    assert meta["state"]["step"] == 2
    resumed = _tune(base, tmp_path, steps=5, resume=True)
    keys = ("step", "train_loss", "train_failures", "grad_norm", "val_loss", "val_mse")
    strip = lambda log: [{k: r.get(k) for k in keys} for r in log]  # noqa: E731
    assert strip(resumed.log) == strip(uninterrupted.log)  # bit for bit, not just 1e-12
    assert [r["step"] for r in resumed.log] == [0, 1, 2, 3, 4, 5]
    for n in uninterrupted.final_raw:
        np.testing.assert_array_equal(resumed.final_raw[n], uninterrupted.final_raw[n])
    assert resumed.best_step == uninterrupted.best_step
    # The training loss moved: the test would notice a resume that replayed nothing.
    assert len(set(uninterrupted.train_losses)) == 5
    # log.csv holds every row.
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert rows[0].startswith("step,train_loss") and len(rows) == 7


def test_a_nan_producing_member_does_not_poison_the_update(setup, batch):
    """An overflowing member: differentiating jnp.where(diverged, penalty, mse) of it alone
    gives NaN (checked when this test was written), since the loop's own where() leaves 0·∞
    in the backward pass; loss_and_grad must mask its gradient, not just its loss."""
    space, mask = setup.space, setup.mask
    trainable, frozen = optimize.partition(space.encode(), mask)
    objective = optimize.Objective()  # penalty 100
    # Member 1 starts with an absurd pitch rate: its state overflows to inf/NaN in one step.
    bad = dataclasses.replace(batch, initial_state=batch.initial_state.at[1, 8].set(1e300))
    twin = jax.tree_util.tree_map(lambda x: jnp.stack([x[0], x[0]]), batch)
    loss, grad, info = optimize.loss_and_grad(trainable, frozen, mask, space, bad, objective)
    loss_ok, grad_ok, _ = optimize.loss_and_grad(trainable, frozen, mask, space, twin, objective)
    assert np.asarray(info["bad"]).tolist() == [False, True]
    np.testing.assert_allclose(float(loss), 0.5 * (float(loss_ok) + 100.0), rtol=1e-12)
    for n in grad:
        assert np.all(np.isfinite(np.asarray(grad[n]))), n
        # The bad member is masked out: what is left is the good member's share of the mean.
        np.testing.assert_allclose(grad[n], 0.5 * np.asarray(grad_ok[n]), rtol=1e-12, atol=0)
    optimizer = optimize.default_optimizer()
    updates, _ = optimizer.update(grad, optimizer.init(trainable), trainable)
    assert all(np.all(np.isfinite(np.asarray(u))) for u in updates.values())
    assert max(float(jnp.abs(u).max()) for u in updates.values()) > 0
    # The forward objective (validation, derivative-free tuner) counts it as the penalty too.
    value, info = optimize.batch_losses(trainable, frozen, mask, space, bad, objective)
    assert np.isfinite(float(value)) and float(info["loss"][1]) == 100.0


@pytest.mark.slow
def test_the_pitch_barrier_gives_a_diverged_member_a_gradient(setup, batch):
    """A run that passes the pitch limit is frozen just inside it: its penalty is a constant,
    but its pitch excursion is differentiable, and pushes the tuning away from divergence."""
    space, mask = setup.space, setup.mask
    trainable, frozen = optimize.partition(space.encode(), mask)
    objective = optimize.Objective(pitch_barrier=10.0, pitch_safe=0.8)
    state = batch.initial_state.at[1, 3].set(1.4).at[1, 8].set(0.5)  # θ = 1.4 rad, q = 0.5 rad/s
    pitched = dataclasses.replace(batch, initial_state=state)
    twin = jax.tree_util.tree_map(lambda x: jnp.stack([x[0], x[0]]), batch)
    loss, grad, info = optimize.loss_and_grad(trainable, frozen, mask, space, pitched, objective)
    _, grad_twin, info_twin = optimize.loss_and_grad(trainable, frozen, mask, space, twin,
                                                     objective)
    assert np.asarray(info["bad"]).tolist() == [False, True]
    assert not np.any(info["dropped"])  # its gradient is finite and used
    # Penalty plus the barrier: the run sat near 1.5 rad, 0.7 past the safe pitch, for most
    # of the 200 samples.
    assert 100.0 + 10.0 * 0.3 < float(info["loss"][1]) < 100.0 + 10.0 * 0.7**2 + 1e-9
    assert float(info["loss"][0]) == float(info_twin["loss"][0])
    differs = [not np.allclose(grad[n], 0.5 * np.asarray(grad_twin[n]), rtol=1e-6, atol=0)
               for n in grad if np.any(np.asarray(grad[n]) != 0)]
    assert all(np.all(np.isfinite(np.asarray(g))) for g in grad.values()) and any(differs)


def test_tuned_toml_round_trips_through_load_scenario(uninterrupted, tmp_path):
    path = tmp_path / "tuned.toml"
    optimize.save_tuned(_config(), uninterrupted.values(), path)
    loaded = load_scenario(path)
    tuned = uninterrupted.scenario()
    for part in ("controller", "guidance"):
        assert tree_allclose(getattr(loaded, part), getattr(tuned, part), rtol=0), part
    # The tuned rules are soft, so the file's scenario uses the dense rule engine.
    assert loaded.controller.system.rule_support is None
    assert np.abs(np.asarray(loaded.controller.system.rules) - np.asarray(
        uninterrupted.setup.space.original["rules"])).max() > 0


def test_truncated_segments_leave_the_forward_run_unchanged(base):
    full = optimize.objective.run_summary(base, checkpoint=False)
    cut = optimize.objective.run_summary(base, checkpoint=False, segment=50)
    assert tree_allclose(full, cut, rtol=1e-12)
    with pytest.raises(ValueError, match="divisor"):
        optimize.objective.run_summary(base, segment=7)


def test_evolution_strategy_spends_its_budget_and_validates(base):
    result = optimize.evolution_strategy(base, "gains", key=7, budget=16, population=4,
                                         realisations=B, validation_size=B)
    assert [r["realisation_runs"] for r in result.log] == [0, 8, 16]
    assert result.log[-1]["val_loss"] is not None and np.isfinite(result.best_validation)
    # Same key, same validation realisations as the gradient tuner.
    assert result.log[0]["val_loss"] == optimize.tune(
        base, "gains", key=7, steps=0, batch_size=B, validation_size=B
    ).log[0]["val_loss"]


@pytest.mark.slow
def test_cli_tune_writes_a_loadable_tuned_toml_and_resumes(tmp_path, capsys):
    scenario_file = tmp_path / "scenario.toml"
    scenario_file.write_text(dump_config(_config()))
    out = tmp_path / "run"
    args = ["tune", str(scenario_file), "--targets", ALL_TARGETS,
            "--steps", "2", "--batch", str(B), "--validation-size", str(B),
            "--validate-every", "1", "--seed", "7", "--out", str(out)]
    assert cli.main(args) == 0
    for name in ("tuned.toml", "log.csv", "checkpoint.npz", "summary.json", "loss.png",
                 "membership.png", "surfaces.png", "mc_histogram.png"):
        assert (out / name).stat().st_size > 0, name
    tuned = load_scenario(out / "tuned.toml")
    assert tuned.name == f"{NAME}_tuned"
    original = build_scenario(_config()).controller.gains.kp
    assert not np.array_equal(tuned.controller.gains.kp, original)
    assert cli.main(args) == 2  # an existing run is not overwritten without --resume
    capsys.readouterr()
    assert cli.main([*args[:5], "3", *args[6:], "--resume"]) == 0
    assert len((out / "log.csv").read_text().splitlines()) == 1 + 4  # header, steps 0..3
    err = capsys.readouterr().err
    assert f"tune: resuming from step 2 of {out / 'checkpoint.npz'}" in err
    assert "running to step 3" in err
    # One committed set: the manifest names every output, the checkpoint and log included.
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "tune" and manifest["settings"]["steps"] == 3
    assert set(manifest["files"]) == {"tuned.toml", "log.csv", "checkpoint.npz", "summary.json",
                                      "loss.png", "membership.png", "surfaces.png",
                                      "mc_histogram.png"}


# --------------------------------------------------------------------------------------------
# What `jaxauv tune` says: timings without compilation, the loss split, no improvement, --help


def test_progress_line_splits_the_loss_and_keeps_significant_digits():
    stream = io.StringIO()
    line = optimize.training.ProgressLine(100, stream=stream, batch_size=16)
    row = {"step": 7, "train_loss": 50.8, "train_penalty": 50.0, "train_failures": 8,
           "val_loss": 0.8, "val_penalty": 0.0, "val_failure_rate": 0.0}
    line(row, (5, 0.75), 6.25, 0.16, 125.0)
    text = stream.getvalue()
    assert "train 50.8 = MSE 0.8 + divergence penalty 50 (8/16 diverged)" in text
    assert "val 0.8  (best 0.75 @ 5)" in text  # no penalty: no split
    assert "6.25 s/step, 0.16 runs/s  ETA 02:05" in text  # not "0 runs/s"


def test_penalty_part_uses_the_objectives_weights():
    losses, bad = np.array([1.0, 100.0, 3.0, 100.0]), np.array([False, True, False, True])
    assert optimize.setup.penalty_part(losses, bad) == pytest.approx(50.0, rel=1e-12)
    cvar = optimize.Objective(cvar_fraction=0.5, cvar_weight=0.5)
    # weights 0.125 + 0.25 on each of the two worst (the diverged ones), 0.125 on the others
    assert optimize.setup.penalty_part(losses, bad, cvar) == pytest.approx(75.0, rel=1e-12)
    total = float(cvar.aggregate(jnp.asarray(losses)))
    assert total - optimize.setup.penalty_part(losses, bad, cvar) == pytest.approx(0.5)


def test_validations_left():
    count = optimize.training._validations
    # validate every 10 and at the last step: after step 1 of 25, at 10, 20 and 25
    assert [count(1, 25, 10), count(10, 25, 10), count(20, 20, 10), count(0, 5, 10)] == [3, 2, 0, 1]


def test_cli_tune_without_improvement_says_so_and_writes_the_input(tmp_path, capsys):
    scenario_file = tmp_path / "scenario.toml"
    scenario_file.write_text(dump_config(_config()))
    out = tmp_path / "run"
    args = ["tune", str(scenario_file), "--steps", "0", "--validation-size", str(B),
            "--out", str(out), "--no-plots"]
    assert cli.main(args) == 0
    captured = capsys.readouterr()
    assert "no improvement: tuned.toml equals the input" in captured.out
    assert "tune: validation compiled in " in captured.err
    tuned, given = load_config(out / "tuned.toml"), _config()
    assert tuned.pop("name") == f"{NAME}_tuned"
    given.pop("name")
    assert tuned == given  # every value the input's, to the bit
    summary = json.loads((out / "summary.json").read_text())
    assert summary["improved"] is False and summary["best_step"] == 0


def test_tune_help_gives_every_default_and_describes_every_option():
    parser = argparse.ArgumentParser()
    optimize.cli.register(parser.add_subparsers())
    tune = parser._subparsers._group_actions[0].choices["tune"]
    text = " ".join(tune.format_help().split())
    for action in tune._actions:
        assert action.help, action.dest  # --cvar-weight had none
        if action.default not in (None, False, argparse.SUPPRESS) and not action.required:
            assert f"(default: {action.default})" in text, action.dest
    assert "(default: 100)" in text and "(default: 0.05)" in text and "(default: 1.0)" in text
