"""The paper's fuzzy gain scheduler (its §3.3, Tables 2–5): universes, partitions, rule base."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv.fuzzy._rules import as_rule_support, paper_rule_indices
from jaxauv.fuzzy._sets import crossing_widths, even_centres
from jaxauv.fuzzy._system import FAMILIES, FuzzySystem, check_choice

# The paper does not print its universes; these reproduce its Table 5 (reconstructed;
# docs/model.md, 'Fuzzy gain scheduler').
PAPER_INPUT_UNIVERSE = ((-0.3, 0.3), (-1.5, 1.5))
"""The paper's input universes, (lo, hi) for e and for ec (reconstructed)."""
PAPER_OUTPUT_UNIVERSE = ((0.0, 3.0), (-0.005, 0.005), (-1.0, 4.0))
"""The paper's output universes, (lo, hi) for dkp, dki and dkd (reconstructed)."""


def paper_system(
    family: str = "triangular",
    n_sets: int = 7,
    tnorm: str = "min",
    defuzz: str = "centroid",
    resolution: int = 101,
) -> FuzzySystem:
    """The paper's fuzzy gain scheduler (its §3.3, Tables 2–5).

    Universes (reconstructed): e [-0.3, 0.3], ec [-1.5, 1.5], dkp [0, 3],
    dki [-0.005, 0.005], dkd [-1, 4] (``PAPER_INPUT_UNIVERSE``, ``PAPER_OUTPUT_UNIVERSE``).
    ``n_sets`` centres evenly spaced from each universe's lower to its upper end; one-hot rules
    from the paper's rule tables (rows e, columns ec).

    Args:
        family: ``"triangular"`` (the paper's TMF) or ``"gaussian"`` (its "7-valued GMF";
            the widths are unprinted, so, a chosen setting, sigma = spacing / (2 sqrt(2 ln 2)):
            neighbouring sets cross at grade 0.5, as the triangles do).
        n_sets: 7 (NB, NM, NS, ZE, PS, PM, PB) or 5 (NB, NS, ZE, PS, PB; the "5-valued TMF",
            whose table is unprinted, a chosen one: see :func:`paper_rule_indices`).
        tnorm, defuzz, resolution: as in :class:`FuzzySystem`.

    The Gaussian and 5-set variants cannot reproduce the paper's Table 5 columns, since
    the paper prints neither the widths nor the 5x5 table.
    """
    if isinstance(n_sets, bool) or n_sets not in (5, 7):
        raise ValueError(f"paper_system n_sets is {n_sets!r}; expected 5 or 7")
    check_choice("paper_system family", family, FAMILIES)
    n = int(n_sets)
    input_universe = np.array(PAPER_INPUT_UNIVERSE)
    output_universe = np.array(PAPER_OUTPUT_UNIVERSE)

    def widths_of(universe: np.ndarray) -> np.ndarray | None:
        return crossing_widths(universe, n) if family == "gaussian" else None

    def as_leaf(value: np.ndarray | None) -> jax.Array | None:
        return None if value is None else jnp.asarray(value, dtype=float)

    rules = np.eye(n)[paper_rule_indices(n)]  # (3, n, n, n) one-hot
    return FuzzySystem(
        input_universe=as_leaf(input_universe),
        input_centres=as_leaf(even_centres(input_universe, n)),
        input_widths=as_leaf(widths_of(input_universe)),
        output_universe=as_leaf(output_universe),
        output_centres=as_leaf(even_centres(output_universe, n)),
        output_widths=as_leaf(widths_of(output_universe)),
        rules=as_leaf(rules),
        family=family,
        tnorm=tnorm,
        defuzz=defuzz,
        resolution=resolution,
        rule_support=as_rule_support(paper_rule_indices(n)),
    )
