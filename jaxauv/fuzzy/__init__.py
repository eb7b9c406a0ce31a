"""Mamdani fuzzy gain scheduler (the paper's §3.3, Tables 2–5).

Two inputs, the error ``e`` and its change ``ec``, fire a rule base whose consequents are
fuzzy sets of the three gain increments ``(dkp, dki, dkd)``. Inference is Mamdani: a t-norm
(min or product) of the two input grades gives each rule's activation, implication is min,
aggregation is max, and the aggregated output set is defuzzified.

Everything here is pure JAX on a :class:`FuzzySystem` PyTree whose membership parameters,
universes and rule weights are traced leaves, so :func:`infer` can be ``jit``-ed, ``vmap``-ed,
run inside ``lax.scan`` and differentiated with respect to any of them. Loops appear only over
the (static, small) number of fuzzy sets.

The public API is what this module re-exports. Its implementation, one concept per module:
``_system`` (the :class:`FuzzySystem` PyTree and its checks), ``_sets`` (membership families
and the paper's partitions), ``_rules`` (the rule base), ``_inference`` (activations, output
set strengths, aggregation), ``_defuzzify`` (the defuzzifiers), ``_scheduler`` (:func:`infer`:
inference then defuzzification), ``_paper`` (:func:`paper_system`), and ``_derivatives``, the
hand-written derivative rules, which importing this package attaches.
"""

# The derivative rules first: every custom_jvp of the engine has its rule before any runs.
from jaxauv.fuzzy import _derivatives  # noqa: F401, I001

from jaxauv.fuzzy._defuzzify import GAUSSIAN_EXACT_POINTS as GAUSSIAN_EXACT_POINTS
from jaxauv.fuzzy._inference import aggregated_output as aggregated_output
from jaxauv.fuzzy._inference import firing_strengths as firing_strengths
from jaxauv.fuzzy._inference import output_set_strengths as output_set_strengths
from jaxauv.fuzzy._paper import PAPER_INPUT_UNIVERSE as PAPER_INPUT_UNIVERSE
from jaxauv.fuzzy._paper import PAPER_OUTPUT_UNIVERSE as PAPER_OUTPUT_UNIVERSE
from jaxauv.fuzzy._paper import paper_system as paper_system
from jaxauv.fuzzy._rules import paper_rule_indices as paper_rule_indices
from jaxauv.fuzzy._scheduler import increments as increments
from jaxauv.fuzzy._scheduler import infer as infer
from jaxauv.fuzzy._sets import LABELS_5 as LABELS_5
from jaxauv.fuzzy._sets import LABELS_7 as LABELS_7
from jaxauv.fuzzy._sets import membership as membership
from jaxauv.fuzzy._system import DEFUZZ_METHODS as DEFUZZ_METHODS
from jaxauv.fuzzy._system import FAMILIES as FAMILIES
from jaxauv.fuzzy._system import TNORMS as TNORMS
from jaxauv.fuzzy._system import FuzzySystem as FuzzySystem
