"""Every built-in component keeps the lane layout: a batch of B equals B single runs.

The batch entry points run a batch with its axis last in every array
(``jaxauv.interfaces``, "The lane layout"); a component that reduces over, indexes or
reshapes that axis mixes realisations without an error. Each case below perturbs every
traced leaf of one component differently per member (so every one of its leaves has B
lanes), runs the batch, and compares each member with its own single run.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxauv
from jaxauv import disturbance as dist
from jaxauv.scenario import PATH_DEFAULTS, build_scenario, merge_defaults, stack

B = 3
N_SAMPLES = 100  # 5 s at T = 0.05 s


def _current() -> dist.GaussMarkovCurrent:
    return dist.GaussMarkovCurrent(
        time_constant=jnp.full(5, 10.0),
        intensity=jnp.asarray([50.0, 50.0, 50.0, 100.0, 100.0]),
        key=jax.random.key_data(jax.random.key(0)),
    )


def _paper() -> dist.PaperDisturbance:
    # Switched on within the short horizon (the paper's windows start at 70 s and 160 s).
    return dist.PaperDisturbance(
        jnp.asarray(dist.EXAMPLE1_COEFFICIENTS), jnp.asarray([1.0, 4.0]), 0.1, 0.2, 0.0
    )


def _base(**config) -> jaxauv.Scenario:
    config = {"duration": N_SAMPLES * 0.05, "controller": {"kind": "pid"}} | config
    return build_scenario(merge_defaults(config))


def _with(field: str, value) -> jaxauv.Scenario:
    return dataclasses.replace(_base(), **{field: value})


# (component field of the Scenario, base scenario) per built-in kind.
CASES = {
    **{
        f"path.{kind}": ("path", lambda kind=kind: _base(path={"kind": kind}))
        for kind in PATH_DEFAULTS
    },
    "path.custom": (
        "path",
        lambda: _with("path", jaxauv.CustomPath(lambda s: (s, 10.0 * jnp.sin(0.02 * s), 0.0))),
    ),
    **{
        f"controller.{kind}": ("controller", lambda kind=kind: _base(controller={"kind": kind}))
        for kind in ("pid", "fuzzy_pid", "backstepping")
    },
    "disturbance.none": ("disturbance", lambda: _with("disturbance", dist.NoDisturbance())),
    "disturbance.paper": ("disturbance", lambda: _with("disturbance", _paper())),
    "disturbance.gauss_markov": ("disturbance", lambda: _with("disturbance", _current())),
    "disturbance.sum": (
        "disturbance", lambda: _with("disturbance", dist.SumDisturbance((_paper(), _current())))
    ),
    "plant": ("plant", _base),
}


def _perturbed(component, member: int):
    """``component`` with each float leaf moved by up to 2 % (and zeros by up to 2e-4), and
    each integer leaf (a PRNG key) replaced, differently for each member."""
    rng = np.random.default_rng(member)

    def move(x):
        x = jnp.asarray(x)
        if jnp.issubdtype(x.dtype, jnp.floating):
            u = rng.uniform(-1.0, 1.0, x.shape)
            return x + 0.02 * u * (jnp.abs(x) + 0.01)
        return jax.random.key_data(jax.random.key(100 + member)).astype(x.dtype).reshape(x.shape)

    return jax.tree_util.tree_map(move, component)


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_batch_equals_single_runs(case):
    field, make = CASES[case]
    base = make()
    members = []
    for i in range(B):
        state = base.initial_state + 0.1 * i * jnp.asarray([1.0, -1.0, 0.5] + [0.0] * 7)
        members.append(
            dataclasses.replace(
                base, initial_state=state, **{field: _perturbed(getattr(base, field), i)}
            )
        )
    batch = jaxauv.simulate_batch(stack(members))
    for i, member in enumerate(members):
        single = jaxauv.simulate(member)
        assert not bool(single.status.diverged)
        # A lane flagged diverged keeps its last state: the status says where, before the
        # fields' differences do.
        status = (bool(batch.status.diverged[i]), int(batch.status.first_bad[i]))
        assert status == (False, -1), (case, i, "diverged in the batch at sample", status[1])
        for name in ("state", "s", "error", "tau", "gains"):
            ours, ref = np.asarray(getattr(batch, name)[i]), np.asarray(getattr(single, name))
            # Rounding level relative to the field's scale, as in
            # test_closed_loop.test_vmap_equals_separate_runs; a component that mixes lanes
            # is off by the members' differences (≥ 1e-4 relative here).
            scale = max(np.abs(ref).max(), 1e-300)
            off = np.abs(ours - ref).reshape(len(ref), -1).max(axis=1) > 1e-12 * scale
            assert not off.any(), (case, name, i, "first sample off", int(np.argmax(off)))
    # Members differ, so a batch that copied one member into all would fail above.
    assert not np.allclose(batch.state[0], batch.state[1])


def test_different_components_have_different_tree_structures():
    """``jit`` finds a call's compiled program by its arguments' tree structure, so two
    scenarios whose components differ in type must not have equal structures. Built with
    ``jax.tree_util.register_dataclass`` they did, in jax 0.10, for types with as many fields
    (``TanhPath`` and ``HelixPath``): their structures compared equal while their hashes
    differed, so a helix run could find and run the tanh program (docs/reliability.md, "One
    program per type")."""
    structures = {case: jax.tree_util.tree_structure(make()) for case, (_, make) in CASES.items()}
    for a, ta in structures.items():
        for b, tb in structures.items():
            # A structure's text names its types and static values.
            assert (ta == tb) == (str(ta) == str(tb)), (a, b)
    assert structures["path.tanh"] != structures["path.helix"]

    @jaxauv.pytree_dataclass
    class Double:
        x: jax.Array

    @jaxauv.pytree_dataclass
    class Triple:
        y: jax.Array

    assert jax.tree_util.tree_structure(Double(1.0)) != jax.tree_util.tree_structure(Triple(1.0))
