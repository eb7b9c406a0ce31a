"""How the report writes a number in a table cell (shared by the claims and the report)."""

from __future__ import annotations


def fixed(x, digits: int = 4) -> str:
    """``x`` with ``digits`` decimals, or an em dash for None."""
    return "—" if x is None else f"{x:.{digits}f}"


def cell(result: dict, metric: str) -> str:
    """A run's ``metric`` (``"mse"``, ``"mae"``) to 4 decimals, or when it diverged."""
    if result["diverged"]:
        return f"**diverged** at t = {result['diverged_at_s']:.2f} s"
    return fixed(result[metric])


def pct(ratio) -> str:
    """A ratio and its relative difference in percent: ``0.83 (-17 %)``."""
    return "—" if ratio is None else f"{ratio:.2f} ({(ratio - 1) * 100:+.0f} %)"
