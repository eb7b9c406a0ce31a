"""Tuning targets: which traced leaves of a ``Scenario`` are tuned, and how they are encoded.

Every tunable leaf has an unconstrained *raw* encoding, so that any optimizer step, of any
size, gives a valid controller:

- gains kp0, ki0, kd0 (u, θ, ψ), the fuzzy input scales (g_e, g_ec) and output scales
  (h_p, h_i, h_d) per channel, and the guidance gains Δy, Δz, kx, ky, kz are positive:
  raw = log(value), so a step is a relative change, the same for ki0 ≈ 0.002 as for kp0 ≈ 1;
- membership centres (rows e, ec / Δkp, Δki, Δkd): the end centres stay where they are (the
  universe's ends in the paper's layout) and the n − 1 gaps between neighbours are
  softplus(raw) normalised to the span, so the centres ascend strictly and stay inside the
  universe by construction;
- Gaussian widths: σ = spacing · (softplus(raw) + floor), positive;
- rule consequents, ``rules="value"`` (default): one continuous consequent v ∈ [0, n − 1]
  per rule (an index into the output sets), spread over the two nearest sets by hat weights
  max(0, 1 − |j − v|). A one-hot table is exactly v = its index, so tuning starts from the
  paper's rules; ``rules="softmax"``: weights softmax(logits) over all n sets, started at
  logits = ``SOFTMAX_SHARPNESS`` × one-hot (not exactly the table: 99.8 % on the chosen
  set).

A *mask* (one boolean array per raw leaf, the raw leaf's shape) says which entries are tuned;
``partition`` / ``combine`` split a raw tree into its tuned and frozen parts and join them,
equinox's ``eqx.partition`` written for this one tree. The mask is a traced argument, so one
compiled program serves every choice of targets; a frozen entry gets exactly zero gradient
and ``ParameterSpace.decode`` returns its original value bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import pytree_dataclass, static_field
from jaxauv.controllers import FuzzyPIDController, PIDController
from jaxauv.scenario import Scenario

CHANNELS = ("u", "theta", "psi")
GAIN_LEAVES = ("kp0", "ki0", "kd0")
SCALE_LEAVES = ("input_scale", "output_scale")
MEMBERSHIP_LEAVES = ("input_centres", "output_centres", "input_widths", "output_widths")
RULE_LEAVES = ("rules",)
GUIDANCE_LEAVES = ("delta_y", "delta_z", "kx", "ky", "kz")
POSITIVE_LEAVES = (*GAIN_LEAVES, *SCALE_LEAVES, *GUIDANCE_LEAVES)

GROUPS: dict[str, tuple[str, ...]] = {
    "gains": GAIN_LEAVES,
    "scales": SCALE_LEAVES,
    "membership": MEMBERSHIP_LEAVES,
    "rules": RULE_LEAVES,
    "guidance": GUIDANCE_LEAVES,
}
RULE_MODES = ("value", "softmax")

# Logit of the chosen set in the softmax rule encoding: e^8 / (e^8 + 6) = 0.998.
SOFTMAX_SHARPNESS = 8.0
# Smallest gap between neighbouring centres, relative to the largest gap of that row, and the
# smallest Gaussian width, relative to the even spacing: keeps every triangle non-degenerate.
MIN_GAP = 1e-3
MIN_WIDTH = 1e-3


def _softplus_inverse(y: np.ndarray) -> np.ndarray:
    """x with softplus(x) = y > 0, accurate for small and large y."""
    y = np.asarray(y, dtype=float)
    return y + np.log(-np.expm1(-y))


# --------------------------------------------------------------------------------------------
# Reading and writing the leaves of a scenario


def available_leaves(scenario: Scenario) -> tuple[str, ...]:
    """The tunable leaves of ``scenario``'s controller, in a fixed order."""
    c = scenario.controller
    if isinstance(c, FuzzyPIDController):
        membership = ("input_centres", "output_centres")
        if c.system.family == "gaussian":
            membership += ("input_widths", "output_widths")
        return (*GAIN_LEAVES, *SCALE_LEAVES, *membership, *RULE_LEAVES, *GUIDANCE_LEAVES)
    if isinstance(c, PIDController):
        return (*GAIN_LEAVES, *GUIDANCE_LEAVES)
    return GUIDANCE_LEAVES


def get_leaf(scenario: Scenario, name: str) -> jax.Array:
    """The value of tunable leaf ``name`` in ``scenario``."""
    c = scenario.controller
    if name in GAIN_LEAVES:
        return getattr(c.gains, name[:2])
    if name in SCALE_LEAVES:
        return getattr(c, name)
    if name in (*MEMBERSHIP_LEAVES, *RULE_LEAVES):
        return getattr(c.system, name)
    if name in GUIDANCE_LEAVES:
        return getattr(scenario.guidance, name)
    raise KeyError(name)


def with_values(scenario: Scenario, values: Mapping[str, jax.Array]) -> Scenario:
    """``scenario`` with the tunable leaves named in ``values`` replaced."""
    c = scenario.controller
    gains = {name[:2]: v for name, v in values.items() if name in GAIN_LEAVES}
    scales = {name: v for name, v in values.items() if name in SCALE_LEAVES}
    system = {n: v for n, v in values.items() if n in (*MEMBERSHIP_LEAVES, *RULE_LEAVES)}
    guidance = {name: v for name, v in values.items() if name in GUIDANCE_LEAVES}
    if gains or scales or system:
        changes: dict[str, Any] = dict(scales)
        if gains:
            changes["gains"] = dataclasses.replace(c.gains, **gains)
        if system:
            changes["system"] = dataclasses.replace(c.system, **system)
        c = dataclasses.replace(c, **changes)
    g = dataclasses.replace(scenario.guidance, **guidance) if guidance else scenario.guidance
    return dataclasses.replace(scenario, controller=c, guidance=g)


# --------------------------------------------------------------------------------------------
# Encodings


def _decode_centres(raw: jax.Array, original: jax.Array) -> jax.Array:
    """Strictly ascending centres from raw gaps; the end centres are the original's."""
    first, last = original[..., :1], original[..., -1:]
    # Gaps relative to the largest, softplus(raw) / max softplus(raw), formed in log space so
    # that no finite raw value overflows the sum or underflows every gap to 0 (0/0).
    log_gaps = _log_softplus(raw)
    gaps = jnp.exp(log_gaps - jnp.max(log_gaps, axis=-1, keepdims=True)) + MIN_GAP
    fractions = jnp.cumsum(gaps, axis=-1) / jnp.sum(gaps, axis=-1, keepdims=True)
    interior = first + (last - first) * fractions[..., :-1]
    return jnp.concatenate([first, interior, last], axis=-1)


def _log_softplus(x: jax.Array) -> jax.Array:
    """log(softplus(x)), also where softplus(x) underflows (there it is x)."""
    small = x < -30.0
    return jnp.where(small, x, jnp.log(jax.nn.softplus(jnp.where(small, 0.0, x))))


def _encode_centres(original: np.ndarray) -> np.ndarray:
    # decode's gaps are s/max(s) + MIN_GAP with s = softplus(raw); s = a − m/(1 + m), where
    # a are the gaps relative to the largest and m = MIN_GAP, makes them (1 + m)·a: the same
    # fractions of the span (gaps under m/(1 + m) of the largest are raised to it).
    relative = np.diff(original, axis=-1)
    relative = relative / relative.max(axis=-1, keepdims=True)
    shift = MIN_GAP / (1.0 + MIN_GAP)
    return _softplus_inverse(np.maximum(relative - shift, 1e-12))


def _spacing(centres: jax.Array) -> jax.Array:
    return (centres[..., -1:] - centres[..., :1]) / (centres.shape[-1] - 1)


def _hat_weights(value: jax.Array, n: int) -> jax.Array:
    """Weights over n output sets of a continuous consequent index ``value`` (...,) → (..., n).

    max(0, min(1 + d, 1 − d)), d = value − j: the hat written so that at an integer value
    (a one-hot rule) the derivative is the average of its one-sided derivatives, as central
    differences see it.
    """
    d = jnp.clip(value, 0.0, n - 1.0)[..., None] - jnp.arange(n, dtype=value.dtype)
    return jnp.maximum(0.0, jnp.minimum(1.0 + d, 1.0 - d))


def _rule_index(rules: np.ndarray) -> np.ndarray:
    """The continuous consequent of each rule: its weights' mean index (exact for one-hot)."""
    n = rules.shape[-1]
    total = rules.sum(axis=-1)
    mean = (rules * np.arange(n)).sum(axis=-1) / np.where(total > 0, total, 1.0)
    return np.where(total > 0, mean, (n - 1) / 2)


@pytree_dataclass
class ParameterSpace:
    """The tunable leaves of one scenario and their encodings.

    ``original`` maps each leaf name to its value in the scenario the space was made from
    (traced); ``names`` (the leaves, in order) and ``rules_mode`` are static.
    """

    original: dict
    names: tuple = static_field()
    rules_mode: str = static_field(default="value")

    @classmethod
    def of(cls, scenario: Scenario, rules: str = "value") -> ParameterSpace:
        """The space of every tunable leaf of ``scenario`` (unbatched)."""
        if rules not in RULE_MODES:
            raise ValueError(f"rules is {rules!r}; expected one of {RULE_MODES}")
        names = available_leaves(scenario)
        original = {n: jnp.asarray(get_leaf(scenario, n), dtype=float) for n in names}
        if any(np.ndim(v) > 0 and np.ndim(v) != _RANKS[n] for n, v in original.items()):
            raise ValueError("ParameterSpace.of expects one scenario, not a batch")
        return cls(original=original, names=names, rules_mode=rules)

    def encode(self) -> dict[str, jax.Array]:
        """The raw (unconstrained) encoding of every leaf's original value."""
        raw = {}
        for name in self.names:
            value = np.asarray(self.original[name], dtype=float)
            if name in POSITIVE_LEAVES:
                # Non-positive values cannot be encoded; select_mask refuses to tune them and
                # decode returns their original value, so any finite placeholder will do.
                raw[name] = np.log(np.where(value > 0, value, 1.0))
            elif name.endswith("_centres"):
                raw[name] = _encode_centres(value)
            elif name.endswith("_widths"):
                spacing = np.asarray(_spacing(self.original[name.replace("widths", "centres")]))
                raw[name] = _softplus_inverse(np.maximum(value / spacing - MIN_WIDTH, MIN_WIDTH))
            elif self.rules_mode == "value":
                raw[name] = _rule_index(value)
            else:
                raw[name] = SOFTMAX_SHARPNESS * (value == value.max(axis=-1, keepdims=True))
            raw[name] = jnp.asarray(raw[name], dtype=float)
        return raw

    def _decode_leaf(self, name: str, raw: jax.Array) -> jax.Array:
        if name in POSITIVE_LEAVES:
            return jnp.exp(raw)
        if name.endswith("_centres"):
            return _decode_centres(raw, self.original[name])
        if name.endswith("_widths"):
            spacing = _spacing(self.original[name.replace("widths", "centres")])
            return spacing * (jax.nn.softplus(raw) + MIN_WIDTH)
        n = self.original[name].shape[-1]
        if self.rules_mode == "value":
            return _hat_weights(raw, n)
        return jax.nn.softmax(raw, axis=-1)

    def decode(self, raw: Mapping[str, jax.Array], mask: Mapping[str, jax.Array]) -> dict:
        """Leaf values from raw parameters: the decoded value where ``mask`` tunes an entry,
        the original value (bit for bit) elsewhere."""
        out = {}
        for name in self.names:
            decoded = self._decode_leaf(name, raw[name])
            out[name] = jnp.where(_value_mask(name, mask[name], decoded.shape), decoded,
                                  self.original[name])
        return out

    def apply(self, scenario: Scenario, raw: Mapping, mask: Mapping) -> Scenario:
        """``scenario`` with the tuned leaves set from ``raw`` (the others left as they are)."""
        values = self.decode(raw, mask)
        return with_values(scenario, {n: v for n, v in values.items() if _any(mask[n])})


_RANKS = {
    **dict.fromkeys(GAIN_LEAVES, 1),
    **dict.fromkeys(SCALE_LEAVES, 2),
    **dict.fromkeys(MEMBERSHIP_LEAVES, 2),
    "rules": 4,
    **dict.fromkeys(GUIDANCE_LEAVES, 0),
}


def _any(m) -> bool:
    """Whether a mask leaf selects anything; True when traced (then decode's where decides)."""
    try:
        return bool(np.any(np.asarray(m)))
    except jax.errors.TracerArrayConversionError:
        return True


def _value_mask(name: str, raw_mask: jax.Array, shape: tuple) -> jax.Array:
    """The raw mask carried to the decoded leaf's shape.

    Centres and widths are tuned per row (a row's gaps move all its centres); a rule's raw
    consequent decides all its weights over the output sets.
    """
    if name.endswith("_centres"):
        return jnp.broadcast_to(jnp.any(raw_mask, axis=-1, keepdims=True), shape)
    if name == "rules":
        if raw_mask.ndim == len(shape):  # softmax logits: any entry of a rule tunes the rule
            return jnp.broadcast_to(jnp.any(raw_mask, axis=-1, keepdims=True), shape)
        return jnp.broadcast_to(raw_mask[..., None], shape)
    return raw_mask


# --------------------------------------------------------------------------------------------
# Selecting targets


def expand_targets(targets: str | Iterable[str], space: ParameterSpace) -> dict[str, tuple]:
    """Leaf name → channels (or ``None`` = all entries) of the targets ``targets``.

    ``targets`` is a comma-separated string or a sequence of items: a group (``gains``,
    ``scales``, ``membership``, ``rules``, ``guidance``), a leaf name (``kp0``, ``ki0``,
    ``kd0``, ``input_scale``, ``output_scale``, ``input_centres``, ``output_centres``,
    ``input_widths``, ``output_widths``, ``rules``, ``delta_y``, ``delta_z``, ``kx``, ``ky``,
    ``kz``), or a per-channel leaf with its channels, ``kp0.psi`` or ``output_scale.u``. A group
    takes the leaves of it that the scenario's controller has (``membership`` takes widths
    only for Gaussian sets).

    Raises:
        ValueError: an unknown target, or a leaf this controller does not have.
    """
    items = targets.split(",") if isinstance(targets, str) else list(targets)
    items = [t.strip() for t in items if t.strip()]
    if not items:
        raise ValueError("targets is empty; expected at least one of " + _target_help(space))
    selected: dict[str, set | None] = {}
    for item in items:
        leaf, _, channel = item.partition(".")
        if leaf in GROUPS and not channel:
            for name in GROUPS[leaf]:
                if name in space.names:
                    selected[name] = None
            continue
        if leaf not in space.names:
            raise ValueError(f"target {item!r} is not a tunable leaf of this scenario's "
                             f"controller; expected {_target_help(space)}")
        if not channel:
            selected[leaf] = None
            continue
        if leaf not in (*GAIN_LEAVES, *SCALE_LEAVES) or channel not in CHANNELS:
            raise ValueError(f"target {item!r}: channels ({', '.join(CHANNELS)}) can be picked "
                             f"only for {', '.join((*GAIN_LEAVES, *SCALE_LEAVES))}")
        if selected.get(leaf, set()) is not None:
            selected.setdefault(leaf, set()).add(channel)
    return {k: (None if v is None else tuple(c for c in CHANNELS if c in v))
            for k, v in selected.items()}


def _target_help(space: ParameterSpace) -> str:
    groups = [g for g, leaves in GROUPS.items() if any(n in space.names for n in leaves)]
    return f"groups {', '.join(groups)} or leaves {', '.join(space.names)}"


def select_mask(space: ParameterSpace, targets: str | Iterable[str]) -> dict[str, jax.Array]:
    """The mask (one boolean array per raw leaf) of ``targets`` (see ``expand_targets``).

    Raises:
        ValueError: a target is unknown, or a positive leaf to be tuned is not > 0 (its log
            encoding does not exist).
    """
    chosen = expand_targets(targets, space)
    raw = space.encode()
    mask = {}
    for name in space.names:
        m = np.zeros(np.shape(raw[name]), dtype=bool)
        if name in chosen:
            channels = chosen[name]
            if channels is None:
                m[...] = True
            else:
                for ch in channels:
                    m[CHANNELS.index(ch)] = True
        if name in POSITIVE_LEAVES:
            value = np.broadcast_to(np.asarray(space.original[name]), m.shape)
            if np.any(m & ~(value > 0)):
                raise ValueError(f"target {name} has value {np.asarray(value).tolist()!r}; "
                                 f"tuning needs values > 0 (it is tuned in log scale)")
        mask[name] = jnp.asarray(m)
    return mask


def count(mask: Mapping[str, jax.Array]) -> int:
    """The number of tuned raw entries."""
    return int(sum(np.sum(np.asarray(m)) for m in mask.values()))


def tuned_leaves(mask: Mapping[str, jax.Array]) -> tuple[str, ...]:
    """The leaves with at least one tuned entry."""
    return tuple(n for n, m in mask.items() if np.any(np.asarray(m)))


# --------------------------------------------------------------------------------------------
# Partition and combine (eqx.partition-style, for a dict of arrays and an elementwise mask)


def partition(raw: Mapping, mask: Mapping) -> tuple[dict, dict]:
    """Split ``raw`` into ``(trainable, frozen)``: each keeps its entries, zeros elsewhere."""
    trainable = {n: jnp.where(mask[n], raw[n], 0.0) for n in raw}
    frozen = {n: jnp.where(mask[n], 0.0, raw[n]) for n in raw}
    return trainable, frozen


def combine(trainable: Mapping, frozen: Mapping, mask: Mapping) -> dict:
    """Join ``partition``'s halves; gradients reach ``trainable`` only where ``mask`` is set."""
    return {n: jnp.where(mask[n], trainable[n], frozen[n]) for n in trainable}
