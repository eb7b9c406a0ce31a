"""The closed loop (SPEC §4–§8): the paper's steady state, batching, jit, divergence."""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxauv
from jaxauv import closed_loop, metrics
from jaxauv.scenario import paper_config, paper_scenario, stack

SCENARIOS = Path(__file__).parents[1] / "jaxauv" / "scenarios"


@pytest.fixture(scope="module")
def ellipse_fuzzy():
    return jaxauv.simulate(jaxauv.load_scenario(SCENARIOS / "previous" / "ellipse_fuzzy.toml"))


def test_ellipse_steady_state_matches_paper(ellipse_fuzzy):
    """Paper §4.2: on the ellipse the fuzzy PID (case 2) settles at v ≈ −0.52 m/s,
    r ≈ 0.033 rad/s, τr ≈ −1007 N m, U = 2.00 m/s. Averaged over the last 20 s.

    With the previous defaults (SPEC §8's gains), which the paper's steady state was checked
    against; the calibrated defaults were fitted to Tables 7/8 only and settle elsewhere
    (REPORT.md lists the claim with their numbers)."""
    tr = ellipse_fuzzy
    assert not bool(tr.status.diverged)
    late = np.asarray(tr.t) >= 180.0
    X, tau = np.asarray(tr.state)[late], np.asarray(tr.tau)[late]
    v, r, tau_r = X[:, 6].mean(), X[:, 9].mean(), tau[:, 2].mean()
    U = np.sqrt((X[:, 5:8] ** 2).sum(axis=1)).mean()
    # Tolerances of issue 2: the paper prints two significant digits (and −1007 for τr).
    assert abs(v - -0.52) <= 0.01, v
    assert abs(r - 0.033) <= 0.002, r
    assert abs(tau_r - -1007.0) <= 15.0, tau_r
    assert abs(U - 2.00) <= 0.01, U


def test_trajectory_layout(ellipse_fuzzy):
    tr = ellipse_fuzzy
    n = 4000  # 200 s / 0.05 s
    assert tr.t.shape == (n,) and tr.state.shape == (n, 10) and tr.s.shape == (n,)
    assert tr.error.shape == (n, 3) and tr.tau.shape == (n, 3) and tr.gains.shape == (n, 3, 3)
    np.testing.assert_allclose(tr.t[:3], [0.0, 0.05, 0.1], rtol=1e-15)
    # Sample 0 holds the initial state (SPEC §6) and the PID gains of a fuzzy PID move.
    initial = [64.0, 3.0, 0.0, 0.0, 3 * np.pi / 4, 1.5, 0, 0, 0, 0]
    np.testing.assert_array_equal(tr.state[0], initial)
    assert np.ptp(np.asarray(tr.gains[:, 1, 0])) > 0.1


def _eight_scenarios():
    """Eight scenarios that differ in traced values: gains, initial state, disturbance, model."""
    base = paper_scenario("ellipse", "fuzzy", duration=30.0)
    out = []
    for i in range(8):
        c = base.controller
        gains = dataclasses.replace(c.gains, kp=c.gains.kp * (1.0 + 0.05 * i))
        model = c.model.scaled({k: 1.0 + 0.02 * i for k in c.model.as_dict()})
        controller = dataclasses.replace(c, gains=gains, model=model)
        disturbance = dataclasses.replace(
            base.disturbance,
            amplitude=jnp.asarray(0.1 + 0.02 * i),
            window=jnp.array([5.0 + i, 20.0]),
        )
        x0 = base.initial_state.at[1].add(0.5 * i)
        out.append(
            dataclasses.replace(
                base, controller=controller, disturbance=disturbance, initial_state=x0
            )
        )
    return out


@pytest.mark.slow
def test_vmap_equals_separate_runs():
    scenarios = _eight_scenarios()
    batch = jaxauv.simulate_batch(stack(scenarios))
    for i, scenario in enumerate(scenarios):
        single = jaxauv.simulate(scenario)
        for name in ("state", "s", "error", "tau", "gains"):
            ours, ref = np.asarray(getattr(batch, name)[i]), np.asarray(getattr(single, name))
            # The batch layout changes XLA's vectorisation, so the last bits differ; the
            # runs agree to 1e-12 relative to each field's scale (issue 2), i.e. the
            # differences stay at rounding level over the whole run instead of growing.
            assert np.abs(ours - ref).max() <= 1e-12 * np.abs(ref).max(), name


@pytest.mark.slow
def test_a_batch_past_16384_lanes_equals_the_same_realisations_in_a_small_batch():
    """XLA:CPU in JAX 0.10.2 miscompiles some reductions once an array passes 16,384 rows
    (jax-ml/jax#39103: a vmapped matrix-vector product followed by a sum returns wrong values
    from there on, silently). A Monte Carlo batch is that large; its realisations, drawn and
    run there, must be those of a small batch, to rounding: each lane's arithmetic is its own,
    and only XLA's vectorisation differs between the two sizes (that bug is off by percents)."""
    base = paper_scenario("tanh", "fuzzy", duration=2.5)
    spec = jaxauv.uncertainty.spec_from_table(None, base)
    n = 16_400
    big, _ = jaxauv.sample_scenarios(base, spec, 7, n)
    # Four realisations below, across and past the 16,384th lane, drawn on their own.
    smalls = {start: jaxauv.sample_scenarios(base, spec, 7, 4, start=start)[0]
              for start in (0, 16_380, n - 4)}
    for start, small in smalls.items():
        for a, b in zip(jax.tree_util.tree_leaves(big), jax.tree_util.tree_leaves(small),
                        strict=True):
            if np.ndim(a):
                np.testing.assert_allclose(np.asarray(a)[start:start + 4], np.asarray(b),
                                           rtol=1e-12, atol=0)
    runs = jaxauv.simulate_batch(big, record=False)
    assert not np.asarray(runs.status.diverged).any()
    for start, small in smalls.items():
        alone = jaxauv.simulate_batch(small, record=False)
        for name in ("mse", "mae", "max_error", "control_effort"):
            np.testing.assert_allclose(
                np.asarray(getattr(runs, name))[start:start + 4], np.asarray(getattr(alone, name)),
                rtol=1e-12, atol=0, err_msg=f"{name} of realisations {start}..{start + 3}")


@pytest.mark.slow
def test_shared_and_batched_leaves_give_the_same_batch():
    """simulate_batch keeps leaves equal across the batch once (checked on the host); inside
    jit every leaf counts as batched. Both give the same numbers, and a batch whose every
    leaf is shared (identical members) gives the single run's."""
    scenarios = _eight_scenarios()[:3]
    batch = stack(scenarios)
    shared = closed_loop.shared_leaves(batch)
    assert any(shared) and not all(shared)
    host = jaxauv.simulate_batch(batch, record=False)
    traced = jax.jit(lambda b: jaxauv.simulate_batch(b, record=False))(batch)
    for name in ("mse", "mae", "max_error", "control_effort"):
        np.testing.assert_allclose(getattr(host, name), getattr(traced, name), rtol=1e-12)
    same = stack([scenarios[0]] * 3)
    assert all(closed_loop.shared_leaves(same))
    alone = jaxauv.summarize(scenarios[0])
    summary = jaxauv.simulate_batch(same, record=False)
    np.testing.assert_allclose(summary.mse, np.full(3, alone.mse), rtol=1e-12)


@pytest.mark.slow
def test_jit_equals_eager():
    scenario = paper_scenario("tanh", "fuzzy", duration=1.0)
    compiled = jaxauv.simulate(scenario)
    with jax.disable_jit():
        eager = jaxauv.simulate(scenario)
    for name in ("state", "error", "tau", "gains"):
        # XLA may fuse/reassociate floating point: agree to rounding, 1e-12 relative.
        np.testing.assert_allclose(
            getattr(compiled, name), getattr(eager, name), rtol=1e-12, atol=1e-9
        )


def test_diverging_member_is_flagged_and_others_exact():
    scenarios = _eight_scenarios()[:3]
    c = scenarios[1].controller
    # Negative pitch gains: the pitch loop runs away and |θ| passes the limit.
    bad_gains = dataclasses.replace(
        c.gains, kp=c.gains.kp.at[1].set(-5.0), kd=c.gains.kd.at[1].set(-5.0)
    )
    bad = dataclasses.replace(c, gains=bad_gains)
    scenarios[1] = dataclasses.replace(scenarios[1], controller=bad)
    batch = jaxauv.simulate_batch(stack(scenarios))
    assert list(np.asarray(batch.status.diverged)) == [False, True, False]
    first_bad = int(batch.status.first_bad[1])
    assert 0 < first_bad < scenarios[1].n_samples
    assert np.all(np.isfinite(np.asarray(batch.state)))  # frozen, not NaN
    mse = np.asarray(metrics.mse(batch))
    assert np.isnan(mse[1]) and np.isfinite(mse[[0, 2]]).all()
    for i in (0, 2):
        alone = jaxauv.simulate(scenarios[i])
        np.testing.assert_allclose(batch.state[i], alone.state, rtol=1e-12, atol=1e-12)


def test_theta_limit_is_the_scenario_setting():
    """The file's ``theta_limit`` (default 1.5 rad) is the pitch that flags divergence: a limit
    below the run's peak |θ| flags the run at the first sample past it, the default does not."""
    config = paper_config("tanh", "pid1") | {"duration": 20.0}
    assert jaxauv.build_scenario(config).theta_limit == closed_loop.THETA_LIMIT == 1.5
    free = jaxauv.simulate(jaxauv.build_scenario(config))
    peak = float(np.max(np.abs(np.asarray(free.state)[:, 3])))
    assert not bool(free.status.diverged) and peak > 0.05
    limited = jaxauv.simulate(jaxauv.build_scenario(config | {"theta_limit": 0.8 * peak}))
    assert bool(limited.status.diverged)
    first = int(np.argmax(np.abs(np.asarray(free.state)[:, 3]) >= 0.8 * peak))
    assert int(limited.status.first_bad) == first


def test_summary_equals_trajectory_metrics():
    scenario = paper_scenario("ellipse", "bs2", duration=20.0)
    tr = jaxauv.simulate(scenario)
    summary = jaxauv.summarize(scenario)
    # The in-loop sums and the post-hoc means add the same terms in the same order.
    np.testing.assert_allclose(summary.mse, metrics.mse(tr), rtol=1e-12)
    np.testing.assert_allclose(summary.mae, metrics.mae(tr), rtol=1e-12)
    worst = np.linalg.norm(tr.error, axis=1).max()
    np.testing.assert_allclose(summary.max_error, worst, rtol=1e-12)


def test_program_size_does_not_grow_with_horizon():
    """One lax.scan: the compiled program for 100 and 10,000 samples is the same size, so
    compile time is flat in the horizon (measured times are in the benchmark)."""
    sizes = []
    for duration in (5.0, 500.0):
        scenario = paper_scenario("ellipse", "fuzzy", duration=duration)
        hlo = jaxauv.simulate.lower(scenario).as_text()
        sizes.append(len(hlo.replace(str(scenario.n_samples), "")))
    assert abs(sizes[0] - sizes[1]) < 200, sizes


def test_batch_varying_one_plant_mass_only():
    """A batch whose members differ in plant.m11 alone (the other masses shared, kept once
    with a lane axis of 1) runs under the paper disturbance, which scales with every mass,
    and each member equals its own run."""
    base = jaxauv.paper_scenario("ellipse", "pid1", duration=1.0)
    members = [
        dataclasses.replace(base, plant=dataclasses.replace(base.plant, m11=base.plant.m11 * f))
        for f in (0.8, 1.25)
    ]
    batch = jaxauv.simulate_batch(stack(members), record=False)
    for i, member in enumerate(members):
        alone = jaxauv.summarize(member)
        np.testing.assert_allclose(batch.mse[i], alone.mse, rtol=1e-12)
    assert batch.mse[0] != batch.mse[1]
