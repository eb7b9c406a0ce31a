"""The rule base: the paper's rule tables, and what a rule table says each output set is fired by.

A rule "if e is A_a and ec is B_b then dk is C_j" has the activation t-norm(mu_A_a(e),
mu_B_b(ec)); the system's ``rules`` weigh it per output and consequent set. A classical rule
table names one consequent set per (output, e-set, ec-set); as ``FuzzySystem.rule_support``
it lets each output set's strength run over the rules that name it only.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv.fuzzy._sets import LABELS_7

# The paper's rule tables (its §3.3), rows = e (NB..PB), columns = ec (NB..PB) [reconstructed:
# the orientation for which the worked examples of its §3.3.3 hold].
_PAPER_RULES_7 = {
    "dkp": """
        PB PB PM PM PS ZE ZE
        PB PB PM PS PS ZE NS
        PB PM PM PS ZE NS NS
        PB PM PS ZE NS NM NM
        PS PS ZE NS NS NM NM
        PS ZE NS NM NM NM NB
        ZE ZE NM NM NM NB NB
    """,
    "dki": """
        NB NB NM NM NS ZE ZE
        NB NB NM NS NS ZE ZE
        NB NM NS NS ZE PS PS
        NM NM NS ZE PS PM PM
        NM NS ZE PS PS PM PB
        ZE ZE PS PS PM PB PB
        ZE ZE PS PM PM PB PB
    """,
    "dkd": """
        PS NS NB NB NB NM PS
        PS NS NB NM NM NS ZE
        ZE NS NM NM NS NS ZE
        ZE NS NS NS NS NS ZE
        ZE ZE ZE ZE ZE ZE ZE
        PS NS PS PS PS PB PB
        PS PM PM PM PS PS PB
    """,
}


def _parse_table(text: str) -> np.ndarray:
    index = {label: k for k, label in enumerate(LABELS_7)}
    return np.array([[index[cell] for cell in row.split()] for row in text.strip().splitlines()])


def paper_rule_indices(n_sets: int = 7) -> np.ndarray:
    """(3, n, n) consequent set index per (output, e-set, ec-set) of the paper's rule base.

    ``n_sets=7``: the paper's tables. ``n_sets=5`` [choice; the paper's 5x5 table is
    unprinted]: rows and columns NB, NS, ZE, PS, PB = (0, 2, 3, 4, 6) of the 7x7 tables,
    each 7-level consequent k in {-3..3} mapped to round(2k/3) in {-2..2}.
    """
    tables = np.stack([_parse_table(_PAPER_RULES_7[name]) for name in ("dkp", "dki", "dkd")])
    if n_sets == 7:
        return tables
    if n_sets == 5:
        keep = np.array([0, 2, 3, 4, 6])
        level = tables[:, keep][:, :, keep] - 3
        return np.round(2 * level / 3).astype(int) + 2
    raise ValueError(f"paper_rule_indices n_sets is {n_sets!r}; expected 5 or 7")


def as_rule_support(table: np.ndarray) -> tuple:
    """A (3, n, n) rule table as nested tuples of ints, the static ``rule_support`` field."""
    return tuple(tuple(tuple(int(k) for k in row) for row in out) for out in table)


def t_norm(tnorm: str, a: jax.Array, b: jax.Array) -> jax.Array:
    """A rule's activation from its two antecedent grades: min(a, b) or a * b."""
    return jnp.minimum(a, b) if tnorm == "min" else a * b


def _rule_terms(table: np.ndarray, o: int, j: int) -> list[tuple[int, int]]:
    return [tuple(ab) for ab in np.argwhere(table[o] == j)]


def set_terms(table: np.ndarray, tnorm: str, mu_e, mu_ec, rules):
    """For each output o and set j in turn: the rules naming j as (a, b) pairs, their
    activations t-norm(mu_e[a], mu_ec[b]) and their terms activation * weight."""
    for o in range(3):
        for j in range(table.shape[-1]):
            members = _rule_terms(table, o, j)
            activations, terms = [], []
            for a, b in members:
                activations.append(t_norm(tnorm, mu_e[a], mu_ec[b]))
                terms.append(activations[-1] * rules[o, a, b, j])
            yield o, j, members, activations, terms
