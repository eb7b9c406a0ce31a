"""Working precision: jaxauv's results are float64, which JAX gives only with ``jax_enable_x64``.

JAX computes in float32 unless ``jax_enable_x64`` is on, and a library should not flip that
process-wide switch behind its user's back (diffrax and equinox leave it to the user too).
So jaxauv does not change it; instead the first run traced in float32 warns once, with
:class:`Float32Warning`, unless float32 was asked for: ``JAX_ENABLE_X64=0`` (or ``false``) in
the environment, or the warning filtered (``warnings.simplefilter("ignore",
jaxauv.Float32Warning)``). The ``jaxauv`` command line runs in float64 (``jaxauv montecarlo
--float32`` on request).
"""

from __future__ import annotations

import os
import warnings

import jax

MESSAGE = (
    "jax_enable_x64 is off, so jaxauv runs in float32; its documented results are float64. "
    "For float64, run jax.config.update('jax_enable_x64', True) before creating any JAX array "
    "(or set JAX_ENABLE_X64=1). To choose float32 and silence this warning, set "
    "JAX_ENABLE_X64=0 or filter jaxauv.Float32Warning."
)

_warned = False


class Float32Warning(UserWarning):
    """A jaxauv run computes in float32 because ``jax_enable_x64`` is off."""


def float32_requested() -> bool:
    """Whether the environment asks JAX for float32 explicitly (``JAX_ENABLE_X64=0``)."""
    return os.environ.get("JAX_ENABLE_X64", "").strip().lower() in ("0", "false", "no", "off")


def warn_if_float32() -> None:
    """Warn once per process when a run is traced in float32 that nobody asked for."""
    global _warned
    if _warned or jax.config.jax_enable_x64 or float32_requested():
        return
    _warned = True
    warnings.warn(MESSAGE, Float32Warning, stacklevel=3)
