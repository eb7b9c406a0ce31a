"""How much one gradient step's batch says: per-realisation gradients of the MSE with respect
to the nine log initial gains (target set (a), the tuner's own encoding), at the untuned
values, on the tuning study's training uncertainty, for several training horizons.

For R realisations, each realisation's gradient g_i (9,) comes out of one backward pass (each
realisation gets its own copy of the gains, so ∂ Σ_i MSE_i / ∂ gains_i = g_i). Over them:

- ``snr_B``: ‖ḡ‖ / √(tr Cov(g) / B), the mean gradient's size over the noise of a batch of B's
  mean (B = the study's 8): below 1, a step follows its batch more than the objective;
- ``cosine_B``: the median cosine between ḡ (all R) and the mean of a batch of B (the R split
  into disjoint batches);
- ``norm_ratio``: the median and the largest ‖g_i‖ over ‖ḡ‖ (heavy tails: a few realisations
  whose gradient dwarfs the mean, as a long horizon's sensitivity grows);
- ``diverged``: realisations left out (their MSE is NaN).

    python experiments/gradient_noise.py                       # R = 64, horizons 20, 80, 200 s
    python experiments/gradient_noise.py --realisations 16 --horizons 20 --out /tmp/noise

Writes gradient_noise.json and prints a table (markdown).
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
import tune_paper  # sets float64 before jax is used

import jaxauv
from jaxauv import outputs
from jaxauv.scenario import paper_scenario
from optimize.setup import prepare_scenario

OUT = "experiments/results/compare"
BATCH = 8  # the study's training batch


def per_realisation_gradients(batch, log_gains: jax.Array) -> tuple[np.ndarray, np.ndarray]:
    """(R, 9) gradients of each realisation's MSE with respect to its log gains (kp, ki, kd
    per channel), and the (R,) MSEs."""
    n = jax.tree_util.tree_leaves(batch)[0].shape[0]

    def total(per_member):  # (R, 3, 3): [member, (kp, ki, kd), channel]
        g = jnp.exp(per_member)
        runs = jaxauv.with_settings(batch, kp0=g[:, 0], ki0=g[:, 1], kd0=g[:, 2])
        mse = jaxauv.simulate_batch(runs, record=False).mse
        return jnp.sum(jnp.where(jnp.isfinite(mse), mse, 0.0)), mse

    start = jnp.broadcast_to(log_gains, (n, *log_gains.shape))
    grads, mse = jax.jit(jax.grad(total, has_aux=True))(start)
    return np.asarray(grads).reshape(n, -1), np.asarray(mse)


def statistics(grads: np.ndarray, mse: np.ndarray, batch: int) -> dict:
    ok = np.isfinite(mse)
    g = grads[ok]
    mean = g.mean(axis=0)
    size = np.linalg.norm(mean)
    spread = np.trace(np.cov(g, rowvar=False)) if len(g) > 1 else float("nan")
    norms = np.linalg.norm(g, axis=1) / size
    means = g[: len(g) // batch * batch].reshape(-1, batch, g.shape[1]).mean(axis=1)
    cosines = means @ mean / (np.linalg.norm(means, axis=1) * size)
    return {"realisations": int(ok.sum()), "diverged": int((~ok).sum()),
            "mse_mean": float(mse[ok].mean()), "mean_gradient_norm": float(size),
            f"snr_{batch}": float(size / np.sqrt(spread / batch)),
            f"cosine_{batch}": float(np.median(cosines)) if len(cosines) else None,
            "norm_ratio_median": float(np.median(norms)), "norm_ratio_max": float(norms.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realisations", type=int, default=64)
    parser.add_argument("--horizons", default="20,80,200", help="training horizons [s]")
    parser.add_argument("--examples", default=",".join(tune_paper.EXAMPLES))
    parser.add_argument("--out", default=OUT)
    args = parser.parse_args()
    if args.realisations < BATCH:
        parser.error(f"--realisations is {args.realisations}; expected at least {BATCH} (one "
                     "batch)")
    horizons = [float(h) for h in args.horizons.split(",") if h]
    rows = []
    for example in [e for e in args.examples.split(",") if e]:
        base = prepare_scenario(paper_scenario(example, "fuzzy"), tune_paper.DEFUZZ,
                                dense_rules=True)
        spec = tune_paper.training_uncertainty(base)
        gains = base.controller.gains
        log_gains = jnp.log(jnp.stack([gains.kp, gains.ki, gains.kd]))
        for horizon in horizons:
            begin = time.perf_counter()
            batch, _ = jaxauv.sample_scenarios(jaxauv.with_settings(base, duration=horizon),
                                               spec, key=tune_paper.SEED, n=args.realisations)
            grads, mse = per_realisation_gradients(batch, log_gains)
            row = {"example": example, "horizon_s": horizon,
                   **statistics(grads, mse, BATCH), "seconds": time.perf_counter() - begin}
            rows.append(row)
            print({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()},
                  flush=True)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    outputs.write_json(out / "gradient_noise.json",
                       {"command": "python experiments/gradient_noise.py "
                        f"--realisations {args.realisations} --horizons {args.horizons} "
                        f"--examples {args.examples}", "batch": BATCH, "rows": rows})
    print(f"| example | horizon [s] | realisations (diverged) | SNR of a batch of {BATCH} | "
          f"cosine, batch of {BATCH} to all | ‖g_i‖/‖ḡ‖ median, max |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['example']} | {r['horizon_s']:g} | {r['realisations']} ({r['diverged']}) "
              f"| {r[f'snr_{BATCH}']:.2f} | {r[f'cosine_{BATCH}']:.2f} | "
              f"{r['norm_ratio_median']:.1f}, {r['norm_ratio_max']:.1f} |")


if __name__ == "__main__":
    main()
