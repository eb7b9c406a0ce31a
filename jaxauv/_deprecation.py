"""The warning of a deprecated name that is kept as a thin alias of its replacement."""

from __future__ import annotations

import warnings


def warn_deprecated(old: str, new: str) -> None:
    """Warn that ``jaxauv.<old>`` is deprecated in favour of ``jaxauv.<new>``.

    A ``DeprecationWarning`` attributed to the line that called the alias, so Python's
    default filters show it once per such line of a script or notebook (``-W error`` makes it
    an error).
    """
    warnings.warn(
        f"jaxauv.{old} is deprecated and will be removed; use jaxauv.{new}, which it calls",
        DeprecationWarning,
        stacklevel=3,
    )
