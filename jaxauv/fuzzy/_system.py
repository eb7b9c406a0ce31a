"""The fuzzy system as a PyTree: :class:`FuzzySystem`, its choices of method and its checks.

What the system is (universes, sets, rule weights, the method chosen for each step of
inference); what its sets, rules, inference and defuzzifiers compute is in the modules beside
this one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv._pytree import pytree_dataclass, static_field

FAMILIES = ("triangular", "gaussian")
"""The membership families, ``FuzzySystem.family``."""
TNORMS = ("min", "product")
"""The t-norms that combine a rule's two input grades, ``FuzzySystem.tnorm``."""
DEFUZZ_METHODS = ("centroid", "exact", "centre_of_sets")
"""The defuzzifiers, ``FuzzySystem.defuzz`` (see :func:`infer`)."""


@pytree_dataclass
class FuzzySystem:
    """A two-input, three-output Mamdani fuzzy system with ``n`` sets per variable.

    Fields (all arrays are traced leaves; the strings and ``resolution`` are static):

    - ``input_universe``: (2, 2), rows (e, ec), columns (lo, hi). Inputs are clipped to it.
    - ``input_centres``: (2, n), set centres per input, ascending.
    - ``input_widths``: (2, n) Gaussian sigmas, or ``None`` for the triangular family.
    - ``output_universe``: (3, 2), rows (dkp, dki, dkd), columns (lo, hi).
    - ``output_centres``: (3, n), ascending.
    - ``output_widths``: (3, n) or ``None``.
    - ``rules``: (3, n, n, n), indexed [output, e-set, ec-set, output-set]: consequent weights.
      One-hot along the last axis is the classical rule table; continuous non-negative
      weights (a soft assignment over output sets) are allowed, for rule tuning.
    - ``family``: ``"triangular"`` (set j peaks at c_j, feet at c_{j-1}, c_{j+1}; the end
      sets are shoulders, 1 below c_0 / above c_{n-1}) or ``"gaussian"``
      (exp(-(x - c)^2 / (2 sigma^2))).
    - ``tnorm``: ``"min"`` or ``"product"``, combining the two input grades of a rule.
    - ``defuzz``: ``"centroid"`` (discrete centroid over ``resolution`` evenly spaced points
      of each output universe: MATLAB's and the paper's, reproduces Table 5), ``"exact"``
      (continuous centroid of the aggregated set) or ``"centre_of_sets"`` (smooth surrogate
      for gradients). See :func:`infer`.
    - ``resolution``: points of the discrete centroid grid.
    - ``rule_support``: ``None`` (dense rules) or the classical rule table, nested tuples
      (3, n, n) of the consequent set index per [output, e-set, ec-set], when ``rules`` may be
      non-zero only there (its one-hot encoding, or weights on the table's cells). Static, so
      each output set's max runs over its own rules only (about n² instead of n³ products per
      output); weights off the support are ignored, so tune soft rules with ``None``.
    """

    input_universe: jax.Array
    input_centres: jax.Array
    input_widths: jax.Array | None
    output_universe: jax.Array
    output_centres: jax.Array
    output_widths: jax.Array | None
    rules: jax.Array
    family: str = static_field(default="triangular")
    tnorm: str = static_field(default="min")
    defuzz: str = static_field(default="centroid")
    resolution: int = static_field(default=101)
    rule_support: tuple | None = static_field(default=None)

    def __post_init__(self) -> None:
        # Only static fields are checked here: unflattening under jit/vmap rebuilds the
        # dataclass with tracers (or placeholders) as leaves, which must not be inspected.
        check_choice("FuzzySystem.family", self.family, FAMILIES)
        check_choice("FuzzySystem.tnorm", self.tnorm, TNORMS)
        check_choice("FuzzySystem.defuzz", self.defuzz, DEFUZZ_METHODS)
        if not isinstance(self.resolution, (int, np.integer)) or self.resolution < 2:
            raise ValueError(f"FuzzySystem.resolution is {self.resolution!r}; expected an int >= 2")


def check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    """Refuse ``value`` unless it is one of ``allowed``, naming it ``name`` in the error."""
    if value not in allowed:
        raise ValueError(f"{name} is {value!r}; expected one of {allowed}")


def check_system(system: FuzzySystem) -> int:
    """Refuse inconsistent shapes (static, so safe under tracing); return n.

    Each field's leading axes must be as documented; trailing axes beyond them are lanes of a
    batch (``jaxauv.closed_loop`` runs a batch with the batch as the last axis of every leaf).
    """
    n = system.input_centres.shape[1] if jnp.ndim(system.input_centres) >= 2 else 0
    expected = {
        "input_universe": (2, 2),
        "input_centres": (2, n),
        "output_universe": (3, 2),
        "output_centres": (3, n),
        "rules": (3, n, n, n),
    }
    if system.family == "gaussian":
        expected["input_widths"] = (2, n)
        expected["output_widths"] = (3, n)
    for name, shape in expected.items():
        value = getattr(system, name)
        if value is None:
            raise ValueError(
                f"FuzzySystem.{name} is None; the {system.family} family needs shape {shape}"
            )
        if tuple(jnp.shape(value))[: len(shape)] != shape:
            raise ValueError(
                f"FuzzySystem.{name} has shape {tuple(jnp.shape(value))}; expected {shape}"
            )
    if n < 2:
        raise ValueError(f"FuzzySystem has {n} sets per variable; expected at least 2")
    return n
