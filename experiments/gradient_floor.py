"""How far the gradient's price can fall by making the fuzzy scheduler's derivative cheaper.

``value_and_grad`` of the benchmark's loss (``experiments/benchmark.py``: the batch MSE of the
paper's ellipse fuzzy PID, exact centroid, as a function of the initial gains) against its
forward pass, three ways in one process, timed interleaved (best of ``--passes``):

- ``fuzzy PID``: the loop as it is. Where the fuzzy system is a constant, the scheduler's JVP
  rule computes six partials per element in the forward pass (``_exact_slopes`` in
  ``jaxauv/fuzzy/_derivatives.py``).
- ``fuzzy PID, free partials``: the same loop and forward pass with those partials replaced by
  multiples of the scheduler's own output (a ``FuzzyPIDController`` subclass whose scheduler
  has a stand-in JVP rule), so that they cost nothing beyond its primal. Its gradient is
  wrong: it bounds what any cheaper way to form the partials can reach; it is not a method.
- ``PID 2``: the paper's PID with fixed gains, no scheduler at all.

::

    python experiments/gradient_floor.py                  # B = 1024, 100 samples
    python experiments/gradient_floor.py --batch 4096

Prints one line per case: the forward pass, ``value_and_grad`` and their ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]


def free_partials_controller(controller):
    """``controller`` (a ``jaxauv.FuzzyPIDController``) with its scheduler's partials replaced
    by multiples of the scheduler's own output: the same forward pass, a derivative that costs
    nothing beyond the scheduler's primal (and is wrong)."""
    import jax
    import jax.numpy as jnp

    import jaxauv

    @jax.custom_jvp
    def increments(system, e, ec):
        return jaxauv.fuzzy.increments(system, e, ec)

    @increments.defjvp
    def _(primals, tangents):
        system, e, ec = primals
        _, d_e, d_ec = tangents
        out = jaxauv.fuzzy.increments(system, e, ec)
        return out, 0.01 * out * d_e - 0.02 * out * d_ec

    @jaxauv.pytree_dataclass
    class FreePartials(jaxauv.FuzzyPIDController):
        def scheduled_gains(self, e, ec):
            scale = self.input_scale
            dk = increments(self.system, scale[:, 0] * e, scale[:, 1] * ec)
            return self.gains.matrix() + self.output_scale * jnp.swapaxes(dk, 0, 1)

    return FreePartials(**{f.name: getattr(controller, f.name)
                           for f in dataclasses.fields(controller)})


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--passes", type=int, default=7)
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import benchmark as bm

    fuzzy = bm.ellipse_batch("exact", args.batch, args.steps)
    free = dataclasses.replace(fuzzy, controller=free_partials_controller(fuzzy.controller))
    pid2 = bm.ellipse_batch("exact", args.batch, args.steps, controller="pid2")
    cases = {}
    for name, batch in (("fuzzy PID", fuzzy), ("fuzzy PID, free partials", free), ("PID 2", pid2)):
        f, g, x = bm._gain_loss(batch)
        jax.block_until_ready((f(x), g(x)))  # compiled here
        cases[name] = (f, g, x)
    calls = {}
    for name, (f, g, x) in cases.items():
        calls[(name, "forward")] = (f, (x,))
        calls[(name, "value_and_grad")] = (g, (x,))
    best = bm.best_times_interleaved(calls, args.passes)
    machine = bm.machine_info()
    print(f"B = {args.batch}, {args.steps} samples, exact centroid, best of {args.passes} "
          f"interleaved; {machine['cpu']}, {machine['cores']} cores, JAX {machine['jax']}")
    for name in cases:
        fwd, vag = best[(name, "forward")][0], best[(name, "value_and_grad")][0]
        print(f"{name}: forward {fwd:.3f} s, value_and_grad {vag:.3f} s, {vag / fwd:.2f}x")


if __name__ == "__main__":
    main()
