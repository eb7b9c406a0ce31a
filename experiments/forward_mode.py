"""Forward mode against reverse mode for the benchmark's gradient (the batch MSE of the paper's
ellipse run over the initial gains kp0, ki0, kd0 of each realisation, ``benchmark.gain_loss``).

The realisations are independent, so one ``jax.jvp`` whose tangent sets the same gain in every
lane gives every realisation's derivative in that gain: nine JVPs, one ``vmap``, give the whole
gradient. It prints the two gradients' largest relative difference and the best of three
interleaved wall times of the forward loss, ``jax.value_and_grad`` and the forward-mode value
and gradient::

    python experiments/forward_mode.py                     # exact fuzzy PID, B = 4096, 100 steps
    python experiments/forward_mode.py --controller pid2   # the same loop without the scheduler
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controller", default="fuzzy", help="fuzzy (default) or another paper one")
    p.add_argument("--defuzz", default="exact")
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--steps", type=int, default=100)
    args = p.parse_args(argv)

    import jax
    import jax.flatten_util
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_x64", True)  # before any array is made
    import benchmark as bm

    scenarios = bm.ellipse_batch(args.defuzz, args.batch, args.steps, controller=args.controller)
    loss, gains = bm.gain_loss(scenarios)
    per_realisation_mse = bm.gain_mse(scenarios)

    def forward_mode(gains):
        one, unravel = jax.flatten_util.ravel_pytree({k: v[0] for k, v in gains.items()})

        def along(direction):  # one gain, the same in every realisation
            tangent = {k: jnp.broadcast_to(v, gains[k].shape)
                       for k, v in unravel(direction).items()}
            return jax.jvp(per_realisation_mse, (gains,), (tangent,))

        # The nine JVPs as one vmap: the tangents ride an axis of their own through the loop.
        mse, derivatives = jax.vmap(along, out_axes=(None, 0))(jnp.eye(one.size))
        return jnp.mean(mse), jax.vmap(unravel)(derivatives.T / args.batch)

    calls = {"forward": jax.jit(loss), "value_and_grad": jax.jit(jax.value_and_grad(loss)),
             "forward mode": jax.jit(forward_mode)}
    (_, reverse), (_, fwd) = calls["value_and_grad"](gains), calls["forward mode"](gains)
    difference = max(
        float(np.max(np.abs(reverse[k] - fwd[k])) / np.max(np.abs(reverse[k]))) for k in reverse
    )
    times = bm.best_times_interleaved({k: (f, (gains,)) for k, f in calls.items()}, 3)
    t = {k: v[0] for k, v in times.items()}
    print(f"{args.controller} {args.defuzz} B={args.batch} {args.steps} steps: gradients differ "
          f"by {difference:.1e} relative; forward {t['forward']:.3f} s, value_and_grad "
          f"{t['value_and_grad']:.3f} s ({t['value_and_grad'] / t['forward']:.1f}x), forward "
          f"mode {t['forward mode']:.3f} s ({t['forward mode'] / t['forward']:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
