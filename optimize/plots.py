"""Figures of a tuning run: loss curves, membership functions and control surfaces before and
after, Monte Carlo histograms before and after.

Like ``jaxauv.plots``, figures are built on ``jaxauv.plots.figure`` (the Agg canvas, without
``pyplot``); save them with ``jaxauv.plots.save`` or ``save_into``. Everything here draws
arrays; the fuzzy surfaces are evaluated with ``jaxauv.fuzzy.infer`` (no simulation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from jaxauv import fuzzy
from jaxauv.plots import axes_note, figure

INPUT_NAMES = ("e", "ec")
OUTPUT_NAMES = ("Δk_p", "Δk_i", "Δk_d")


def loss_curves(logs: Mapping[str, Sequence[dict]], title: str = "Tuning") -> Figure:
    """Training loss per step (thin) and validation loss at each validation (markers), per
    run; x is the simulated realisation runs so far, so runs of different kinds compare at
    equal simulation budget."""
    fig = figure(8.0, 4.0 + 0.18 * len(logs))
    ax = fig.add_subplot()
    for i, (label, log) in enumerate(logs.items()):
        color = f"C{i % 10}"
        train = [(r["realisation_runs"], r["train_loss"]) for r in log
                 if r.get("train_loss") is not None]
        val = [(r["realisation_runs"], r["val_loss"]) for r in log
               if r.get("val_loss") is not None]
        if train:
            x, y = zip(*train, strict=True)
            ax.plot(x, y, color=color, lw=0.8, alpha=0.45, label=f"{label}: training batch")
        if val:
            x, y = zip(*val, strict=True)
            ax.plot(x, y, "o-", color=color, lw=1.6, ms=4, label=f"{label}: validation")
    ax.set_xlabel("simulated training realisations")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2,
               fontsize="x-small", frameon=False)
    ax.set_title(title)
    return fig


def _grades(system: fuzzy.FuzzySystem, centres, widths, universe, points: int = 401):
    x = np.linspace(float(universe[0]), float(universe[1]), points)
    mu = fuzzy.membership(system.family, jnp.asarray(centres),
                          None if widths is None else jnp.asarray(widths), jnp.asarray(x))
    return x, np.asarray(mu)


def membership_functions(before: fuzzy.FuzzySystem, after: fuzzy.FuzzySystem) -> Figure:
    """The five variables' membership functions: original dashed, tuned solid."""
    fig = figure(11.0, 6.0)
    axes = fig.subplots(2, 3).ravel()
    panels = [("input", i, INPUT_NAMES[i]) for i in range(2)]
    panels += [("output", o, OUTPUT_NAMES[o]) for o in range(3)]
    for ax, (side, row, name) in zip(axes, panels, strict=False):  # one axis left over
        for system, style, label in ((before, "--", "original"), (after, "-", "tuned")):
            centres = getattr(system, f"{side}_centres")[row]
            widths = getattr(system, f"{side}_widths")
            widths = None if widths is None else widths[row]
            universe = np.asarray(getattr(system, f"{side}_universe")[row])
            x, mu = _grades(system, centres, widths, universe)
            for j in range(mu.shape[-1]):
                ax.plot(x, mu[:, j], style, color=f"C{j}", lw=1.2 if style == "-" else 0.9,
                        label=label if j == 0 else None)
        ax.set_title(name)
        ax.set_ylim(-0.02, 1.05)
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[0].legend(fontsize="small")
    axes[-1].set_axis_off()
    fig.suptitle("Membership functions: original (dashed) and tuned (solid)")
    return fig


def control_surfaces(before: fuzzy.FuzzySystem, after: fuzzy.FuzzySystem,
                     points: int = 61) -> Figure:
    """Δk_p, Δk_i, Δk_d over the (e, ec) universe, original (top) and tuned (bottom), with a
    shared colour scale per output."""
    universe = np.asarray(before.input_universe)
    e = np.linspace(universe[0, 0], universe[0, 1], points)
    ec = np.linspace(universe[1, 0], universe[1, 1], points)
    E, EC = np.meshgrid(e, ec, indexing="ij")
    surfaces = [np.asarray(fuzzy.infer(s, jnp.asarray(E), jnp.asarray(EC)))
                for s in (before, after)]
    fig = figure(12.0, 7.0)
    axes = fig.subplots(2, 3)
    for o in range(3):
        lo = min(s[..., o].min() for s in surfaces)
        hi = max(s[..., o].max() for s in surfaces)
        for r, (surface, label) in enumerate(zip(surfaces, ("original", "tuned"), strict=True)):
            ax = axes[r, o]
            image = ax.pcolormesh(ec, e, surface[..., o], vmin=lo, vmax=hi, shading="auto",
                                  cmap="viridis")
            ax.set_title(f"{OUTPUT_NAMES[o]} ({label})")
            ax.set_xlabel("ec")
            ax.set_ylabel("e")
        fig.colorbar(image, ax=axes[:, o], shrink=0.8)
    fig.suptitle("Fuzzy gain increments over the universe (one rule base for the three "
                 f"channels, before their scales; defuzzifier {before.defuzz} / {after.defuzz})")
    return fig


def mse_histograms(results: Mapping[str, Mapping[str, np.ndarray]], bins: int = 40,
                   title: str = "Held-out Monte Carlo MSE") -> Figure:
    """Histograms of per-realisation MSE [m²] of the runs that stayed valid, shared bins, one
    per entry (``{"mse": (N,), "bad": (N,)}``), failures in the legend."""
    fig = figure(8.0, 4.5)
    ax = fig.add_subplot()
    values = {k: np.asarray(r["mse"])[~np.asarray(r["bad"])] for k, r in results.items()}
    finite = np.concatenate([v[np.isfinite(v)] for v in values.values()] + [np.zeros(0)])
    if finite.size:
        edges = np.geomspace(max(finite.min(), 1e-6), max(finite.max(), 2e-6), bins + 1)
        for label, v in values.items():
            bad = np.asarray(results[label]["bad"])
            ax.hist(v, bins=edges, alpha=0.5,
                    label=f"{label} (median {np.median(v):.3g} m², {int(bad.sum())}/{bad.size} "
                          "diverged)" if v.size else f"{label} (all diverged)")
        ax.set_xscale("log")
        ax.legend(fontsize="small")
    else:
        axes_note(ax, "no valid realisation")
    ax.set_xlabel("MSE [m²]")
    ax.set_ylabel("realisations")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_title(title)
    return fig
