"""Vehicle parameters (paper Table 6) and the two inaccurate-model cases."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxauv._pytree import pytree_dataclass

PARAM_NAMES = (
    "W", "GML", "m11", "m22", "m33", "m55", "m66", "d11", "d22", "d33", "d55", "d66",
)


@pytree_dataclass
class PlantParams:
    """Rigid-body, added-mass and damping parameters of the AUV, SI units.

    ``W`` weight [N], ``GML`` longitudinal metacentric height [m], ``m11 … m66`` inertia
    terms including added mass [kg, kg m²], ``d11 … d66`` linear damping [kg/s, kg m²/s].
    Every field is a traced scalar, so a batch of models is a ``PlantParams`` with a leading
    axis, and ``jax.grad`` reaches each one.

    This is the plant's extension point: ``jaxauv.plant.dynamics`` (eqs. 2–3) reads exactly
    these twelve fields, so another vehicle is a ``PlantParams`` with its own values, and the
    same type is a controller's believed ``model``.
    """

    W: jax.Array
    GML: jax.Array
    m11: jax.Array
    m22: jax.Array
    m33: jax.Array
    m55: jax.Array
    m66: jax.Array
    d11: jax.Array
    d22: jax.Array
    d33: jax.Array
    d55: jax.Array
    d66: jax.Array

    @classmethod
    def from_dict(cls, values: dict) -> PlantParams:
        return cls(**{k: jnp.asarray(values[k], dtype=float) for k in PARAM_NAMES})

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in PARAM_NAMES}

    def scaled(self, factors: dict | PlantParams) -> PlantParams:
        """Each parameter multiplied by its factor (a dict by name or another PlantParams)."""
        if isinstance(factors, PlantParams):
            factors = factors.as_dict()
        return PlantParams(**{k: getattr(self, k) * factors[k] for k in PARAM_NAMES})


NOMINAL_VALUES = {
    "W": 10690.9, "GML": 0.0065,
    "m11": 1116.0, "m22": 2133.0, "m33": 2133.0, "m55": 4061.0, "m66": 4061.0,
    "d11": 25.5, "d22": 138.0, "d33": 138.0, "d55": 490.0, "d66": 490.0,
}

# Multipliers of the nominal values that the paper's "inaccurate model" controllers use.
CASE_FACTORS = {
    "case1": dict.fromkeys(PARAM_NAMES, 0.55),
    "case2": {
        "W": 0.55, "GML": 0.55,
        "m11": 0.85, "m22": 1.00, "m33": 0.80, "m55": 0.55, "m66": 1.45,
        "d11": 0.55, "d22": 1.00, "d33": 1.00, "d55": 0.80, "d66": 0.80,
    },
}


def nominal() -> PlantParams:
    """The plant's parameters, paper Table 6."""
    return PlantParams.from_dict(NOMINAL_VALUES)


def model_params(name: str) -> PlantParams:
    """Parameters of a named model: ``"nominal"``, ``"case1"`` or ``"case2"`` (Table 6)."""
    if name == "nominal":
        return nominal()
    if name not in CASE_FACTORS:
        raise ValueError(f"unknown model {name!r}; expected 'nominal', 'case1' or 'case2'")
    return nominal().scaled(CASE_FACTORS[name])
