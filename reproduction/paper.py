"""The paper's printed numbers, the only values the reproduction takes from the paper.

Xiang, Yu & Zhang (2017) print Table 5 (fuzzy increments at four inputs for three fuzzy
systems), Tables 7 and 8 (MSE, MAE per controller) and, in the text of §4.2, the ellipse's
steady state. They are kept as printed (strings where the printed digits matter), to be set
beside the numbers this repository computes.
"""

from __future__ import annotations

# Table 5: the four (e, ec) inputs, and per fuzzy system [case][dkp, dki, dkd] as printed.
TABLE5_INPUTS = ((0.07, -0.1), (-0.07, -0.1), (-0.07, 0.1), (0.07, 0.1))
PAPER_TABLE5 = {
    "7-TMF": (
        ("1.31", "0.00062", "1.22"),
        ("1.96", "-0.00111", "0.113"),
        ("1.69", "-0.00062", "0.113"),
        ("1.17", "0.00111", "1.22"),
    ),
    "7-GMF": (
        ("0.85", "0.00574", "0.45"),
        ("1.29", "0.00383", "0.209"),
        ("1.15", "0.00421", "0.209"),
        ("0.77", "0.00613", "0.45"),
    ),
    "5-TMF": (
        ("1.28", "0.00072", "0.82"),
        ("1.87", "-0.00118", "0.109"),
        ("1.72", "-0.00072", "0.109"),
        ("1.15", "-0.00118", "0.84"),
    ),
}
# Tables 7 (tanh) and 8 (ellipse): (MSE [m²], MAE [m]); a controller the paper does not report
# is absent.
PAPER_TABLE7 = {
    "pid1": (0.9709, 0.3406),
    "pid2": (1.0425, 0.4416),
    "bs2": (2.1170, 1.4311),
    "fuzzy": (1.0179, 0.4260),
}
PAPER_TABLE8 = {
    "pid1": (1.1141, 0.4564),
    "pid2": (1.1128, 0.4871),
    "bs1": (1.7685, 1.1581),
    "fuzzy": (1.0976, 0.4665),
}
PAPER_TABLES = {"tanh": ("table7", PAPER_TABLE7), "ellipse": ("table8", PAPER_TABLE8)}
# §4.2 text: v = -0.52 m/s, r = 0.03 rad/s, tau_r = -1007 N m, U = Ud = 2.0 m/s; u only "u < U".
PAPER_STEADY_PRINTED = {"u": None, "v": "-0.52", "r": "0.03", "tau_r": "-1007", "U": "2.0"}
PAPER_STEADY_STATE = {k: None if v is None else float(v) for k, v in PAPER_STEADY_PRINTED.items()}
STEADY_UNITS = {"u": "m/s", "v": "m/s", "r": "rad/s", "tau_r": "N m", "U": "m/s"}


def decimals(printed: str) -> int:
    """The number of digits a printed value has after its decimal point."""
    return len(printed.split(".")[1]) if "." in printed else 0
