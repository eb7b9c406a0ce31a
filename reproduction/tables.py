"""The numbers of ``tables.json``, and the claims of the paper tested on them.

Each function computes one table's rows from the study's results (:class:`~reproduction.study.
Study`) or from the tables already built; :func:`build_tables` puts them together. A diverged
run is reported as diverged with its time, never as a number; ``tables.json`` holds only
finite numbers (``null`` where a value is undefined), which :func:`check_finite` checks.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import fuzzy
from reproduction import figures
from reproduction.paper import (
    PAPER_STEADY_PRINTED,
    PAPER_STEADY_STATE,
    PAPER_TABLE5,
    PAPER_TABLES,
    STEADY_UNITS,
    TABLE5_INPUTS,
    decimals,
)
from reproduction.study import (
    ATTRIBUTION,
    CONTROLLERS,
    EXAMPLES,
    FLUCTUATION_MEASURES,
    FUZZY_VARIANTS,
    INACCURATE_MODEL,
    KD_GRID,
    KD_SWEEPS,
    LABELS,
    MODEL_FACTORS,
    SUBSTEPS_CHECK,
    SWEPT_CONTROLLERS,
    Study,
    disturbance_fluctuation,
    finite,
    steady_state,
)
from reproduction.text import cell

# A diverged run's term in ``printed_fit``, per printed number.
DIVERGED_TERM = 5.0
# The robustness claim: in a Monte Carlo study the fuzzy PID fails in at most this fraction of
# realisations, and at most ROBUST_MARGIN above PID 1's rate.
ROBUST_RATE = 0.02
ROBUST_MARGIN = 0.01
# "Similar performance to PID 1" (§4.1): the fuzzy PID's MSE and MAE within this factor of PID 1's.
SIMILAR = 0.10


# ----------------------------------------------------------------------------- Tables 5, 7, 8


def table5() -> dict:
    """Table 5 computed: increments (Δkp, Δki, Δkd) at the paper's four inputs.

    Returns a dict keyed by variant ("7-TMF", "7-GMF", "5-TMF"), each with ``ours`` (4, 3),
    ``paper`` (4, 3) as printed, ``decimals`` (4, 3) printed digits and ``match`` (4, 3):
    ours rounded to the printed digits equals the printed value.
    """
    e = jnp.asarray([p[0] for p in TABLE5_INPUTS])
    ec = jnp.asarray([p[1] for p in TABLE5_INPUTS])
    out = {}
    for name, (family, n_sets) in FUZZY_VARIANTS.items():
        ours = np.asarray(fuzzy.infer(fuzzy.paper_system(family, n_sets), e, ec), dtype=float)
        printed = PAPER_TABLE5[name]
        digits = [[decimals(p) for p in row] for row in printed]
        paper = [[float(p) for p in row] for row in printed]
        match = [
            [bool(round(o, d) == round(p, d)) for o, p, d in zip(orow, prow, drow, strict=True)]
            for orow, prow, drow in zip(ours.tolist(), paper, digits, strict=True)
        ]
        out[name] = {"ours": ours.tolist(), "paper": paper, "decimals": digits, "match": match}
    return out


def _ratio(ours, paper) -> float | None:
    return None if ours is None or paper is None else ours / paper


def _printed_row(example: str, controller: str) -> dict | None:
    """The paper's MSE and MAE of a controller in an example's table, None if not reported."""
    printed = PAPER_TABLES[example][1]
    if controller not in printed:
        return None
    return dict(zip(("mse", "mae"), printed[controller], strict=True))


def error_table(study: Study, example: str) -> dict:
    """Table 7 (tanh) or 8 (ellipse): per controller ours, paper's (or None) and ratio."""
    rows = {}
    for c in CONTROLLERS:
        ours = study.results[("paper", example, c)]
        paper = _printed_row(example, c)
        rows[c] = {
            "label": LABELS[c],
            "ours": ours,
            "previous": study.results.get(("previous", example, c)),
            "paper": paper,
            "ratio": None
            if paper is None
            else {
                k: finite(_ratio(ours[k], paper[k])) if ours[k] is not None else None
                for k in ("mse", "mae")
            },
        }
    return {
        "example": example,
        "duration_s": study.durations[example],
        "disturbance_window_s": study.windows[example],
        "inaccurate_model": INACCURATE_MODEL[example],
        "rows": rows,
        "fit_L": {which: printed_fit(rows, which) for which in ("ours", "previous")},
    }


def printed_fit(rows: dict, which: str = "ours") -> float | None:
    """L = Σ (ln ours − ln paper)² over the printed MSE and MAE of ``rows`` (``error_table``'s);
    a diverged run's terms count ``DIVERGED_TERM`` each; None if ``which`` was not run."""
    total = 0.0
    for row in rows.values():
        ours, paper = row[which], row["paper"]
        if paper is None:
            continue
        if ours is None:
            return None
        for k in ("mse", "mae"):
            total += DIVERGED_TERM if ours["diverged"] else math.log(ours[k] / paper[k]) ** 2
    return total


def steady_state_table(study: Study) -> dict:
    """The ellipse steady state of the fuzzy PID beside the paper's §4.2 text."""
    steady = steady_state(study.trajectories[("paper", "ellipse", "fuzzy")])
    steady["paper"] = dict(PAPER_STEADY_STATE)
    steady["agrees_to_printed_digits"] = {
        k: None if p is None else bool(round(steady["mean"][k], decimals(p)) == float(p))
        for k, p in PAPER_STEADY_PRINTED.items()
    }
    steady["units"] = STEADY_UNITS
    steady["settled"] = not study.quick
    return steady


# ----------------------------------------------------------------------------- ordering claims

# (example, other controller, the claim "fuzzy PID better than other" as the paper makes it)
ORDERING_CLAIMS = (
    (
        "tanh",
        "pid2",
        "Table 7 and §4.1: fuzzy PID (case-1 model) better than PID 2 (case 1) under disturbance",
    ),
    ("tanh", "bs2", "Table 7 and §4.1: fuzzy PID (case 1) better than Backstepping 2 (case 1)"),
    ("ellipse", "pid2", "Table 8 and §4.2: fuzzy PID (case-2 model) better than PID 2 (case 2)"),
    (
        "ellipse",
        "bs2",
        "§4 (inaccurate models): fuzzy PID (case 2) better than Backstepping 2 (case 2); "
        "Table 8 does not report Backstepping 2",
    ),
    (
        "ellipse",
        "bs1",
        "Table 8 and §4.2: fuzzy PID (case 2) better than Backstepping 1 (nominal model)",
    ),
)


def _better(a: dict, b: dict) -> bool:
    return a["mse"] < b["mse"] and a["mae"] < b["mae"]


def _untestable(claim: dict, other: str, ours_o: dict, alt: dict | None) -> None:
    """Mark ``claim`` not testable (``other`` diverged), with the kd-raised PID 2 as an extra."""
    claim["ours"] = "not testable"
    claim["note"] = (
        f"{LABELS[other]} diverges at t = {ours_o['diverged_at_s']:.2f} s with "
        "the default gains, so no MSE/MAE exists to compare"
    )
    if other == "pid2" and alt is not None and not alt["result"]["diverged"]:
        held = _better(claim["ours_fuzzy"], alt["result"])
        claim["with_extra"] = {
            "change": f"PID 2 with kd0 = {alt['kd0']:g} in pitch and yaw (extra, from "
            "the previous defaults)",
            "result": alt["result"],
            "status": "held" if held else "not held",
        }


def ordering_claims(study: Study, extras: dict) -> list[dict]:
    """The paper's claims "fuzzy PID better than X" (lower MSE and MAE), tested on our runs.

    ``extras`` supplies the kd-raised PID 2 used to test a claim that PID 2's divergence
    makes untestable as printed.
    """
    claims = []
    for example, other, text in ORDERING_CLAIMS:
        ours_f = study.results[("paper", example, "fuzzy")]
        ours_o = study.results[("paper", example, other)]
        po = _printed_row(example, other)
        if po is not None:
            paper_status = "held" if _better(_printed_row(example, "fuzzy"), po) else "not held"
        else:
            paper_status = "not reported"
        claim = {
            "example": example,
            "other": other,
            "claim": text,
            "paper": paper_status,
            "paper_numbers": po,
            "ours_fuzzy": ours_f,
            "ours_other": ours_o,
        }
        if ours_f["diverged"]:
            claim["ours"] = "not held"
            claim["note"] = f"the fuzzy PID diverges at t = {ours_f['diverged_at_s']:.2f} s"
        elif ours_o["diverged"]:
            _untestable(claim, other, ours_o, extras.get("common_kd", {}).get(example))
        else:
            claim["ours"] = "held" if _better(ours_f, ours_o) else "not held"
        claims.append(claim)
    return claims


# ----------------------------------------------------------------------------- "smoother" claims

QUALITATIVE_CLAIMS = (
    (
        "tanh",
        "errors and inputs smoother",
        "§4.1: under disturbance, the fuzzy PID's errors, force and torques are smoother than the "
        "classic PID's and the backstepping controllers'",
        ("error", "tau_u", "tau_q", "tau_r"),
        ("pid1", "pid2", "bs1", "bs2"),
    ),
    (
        "tanh",
        "speed less fluctuant",
        "§4.1: the fuzzy PID's speed is less fluctuant than PID 2's and Backstepping 2's",
        ("U",),
        ("pid2", "bs2"),
    ),
    (
        "ellipse",
        "errors and speeds smoother",
        "§4.2: the fuzzy PID has slighter fluctuation of the tracking errors and smoother speeds "
        "than the other controllers",
        ("error", "U"),
        ("pid1", "pid2", "bs1", "bs2"),
    ),
)


def fluctuation_table(study: Study) -> dict:
    """Per example and controller, :func:`~reproduction.study.disturbance_fluctuation`."""
    return {
        ex: {
            c: disturbance_fluctuation(study.trajectories[("paper", ex, c)], study.windows[ex])
            for c in CONTROLLERS
        }
        for ex in EXAMPLES
    }


def qualitative_claims(fluctuation: dict) -> list[dict]:
    """The paper's "smoother" claims tested with the fluctuation measures.

    Per measure, held when the fuzzy PID's value is below every converged other controller's;
    the claim is held when every measure is. Diverged controllers are left out (named).
    """
    claims = []
    for example, short, text, measures, others in QUALITATIVE_CLAIMS:
        f = fluctuation[example]["fuzzy"]
        compared = [c for c in others if fluctuation[example][c] is not None]
        left_out = [c for c in others if fluctuation[example][c] is None]
        per_measure = {}
        for m in measures:
            values = {c: fluctuation[example][c][m] for c in compared}
            held = f is not None and bool(compared) and all(f[m] < v for v in values.values())
            per_measure[m] = {"fuzzy": None if f is None else f[m], "others": values, "held": held}
        if f is None:
            status = "not held"
        elif not compared:
            status = "not testable"
        else:
            status = "held" if all(v["held"] for v in per_measure.values()) else "not held"
        claims.append(
            {
                "example": example,
                "short": short,
                "claim": text,
                "status": status,
                "per_measure": per_measure,
                "compared_with": compared,
                "left_out_diverged": left_out,
            }
        )
    return claims


# ----------------------------------------------------------------------------- PID 2, sensitivity


def _common_kd(study: Study) -> dict:
    """The smallest kd0 (pitch and yaw together) on the grid that converges in both examples,
    per example with its run; empty if none does."""
    common = [
        kd
        for kd in KD_GRID
        if all(not study.results[("kd_sweep", ex, "pitch_yaw", kd)]["diverged"] for ex in EXAMPLES)
    ]
    if not common:
        return {}
    kd = min(common)
    return {
        ex: {"kd0": kd, "result": study.results[("kd_sweep", ex, "pitch_yaw", kd)]}
        for ex in EXAMPLES
    }


def pid2_extras(study: Study) -> dict:
    """The kd0 sweeps of PID 2 (extra), the smallest converging kd0 and the integrator check."""
    sweeps = {}
    smallest = {}
    for example in EXAMPLES:
        sweeps[example] = {}
        smallest[example] = {}
        for sweep in KD_SWEEPS:
            rows = [
                {"kd0": kd, **study.results[("kd_sweep", example, sweep, kd)]} for kd in KD_GRID
            ]
            sweeps[example][sweep] = rows
            ok = [r["kd0"] for r in rows if not r["diverged"]]
            smallest[example][sweep] = min(ok) if ok else None
    substeps = {ex: study.results.get(("substeps", ex)) for ex in EXAMPLES}
    attribution = {
        ex: {name: study.results[("attribution", ex, name)] for name in ATTRIBUTION}
        for ex in EXAMPLES
    }
    return {
        "kd_grid": list(KD_GRID),
        "sweeps": sweeps,
        "smallest_converging_kd0": smallest,
        "common_kd": _common_kd(study),
        "substeps_check": {"substeps": SUBSTEPS_CHECK, **substeps},
        "attribution": attribution,
    }


def sensitivity(study: Study) -> dict:
    """§3.4 done on the closed loop: fuzzy variants, and the model-error sweep."""
    variants = {
        ex: {
            name: study.results[
                ("paper", ex, "fuzzy") if name == "7-TMF" else ("variant", ex, name)
            ]
            for name in FUZZY_VARIANTS
        }
        for ex in EXAMPLES
    }
    sweep = {
        ex: {
            c: [{"factor": f, **study.results[("model_error", ex, c, f)]} for f in MODEL_FACTORS]
            for c in SWEPT_CONTROLLERS
        }
        for ex in EXAMPLES
    }
    return {"fuzzy_variants": variants, "model_error": {"factors": list(MODEL_FACTORS), **sweep}}


# ----------------------------------------------------------------------------- backstepping


def backstepping_evidence(study: Study) -> dict:
    """Per backstepping run of the paper (both models, both examples): ours with the
    calibrated and the previous defaults (MSE, MAE, MSE/MAE², initial ‖ε‖, mean ‖ε‖ over the
    second half, share of Σ‖ε‖² before ``TRANSIENT``) beside the paper's MSE/MAE² where it
    prints the row. MSE/MAE² = E‖ε‖² / (E‖ε‖)² ≥ 1, with 1 only for a constant error norm."""
    keys = ("mse", "mae", "diverged", "initial_error", "late_mean_error", "transient_share")
    out = {}
    for ex in EXAMPLES:
        for c in ("bs1", "bs2"):
            entry = {"paper": None}
            printed = _printed_row(ex, c)
            if printed is not None:
                entry["paper"] = {**printed, "ratio": printed["mse"] / printed["mae"] ** 2}
            for which in ("paper", "previous"):
                r = study.results.get((which, ex, c))
                if r is None:
                    continue
                entry["ours" if which == "paper" else "previous"] = {
                    **{k: r.get(k) for k in keys},
                    "ratio": None if r["diverged"] else r["mse"] / r["mae"] ** 2,
                }
            out[f"{ex}_{c}"] = entry
    return out


def screened_backstepping(candidates: dict) -> dict:
    """Over a calibration's global candidates (``candidates.json``), per backstepping run:
    how many converged, the smallest MSE/MAE² and the smallest (ln MSE/MSE_p)² + (ln MAE/MAE_p)²
    against the paper's row (None where the paper prints none). Empty for a calibration that
    fits no backstepping gain (its candidates all share the same backstepping runs)."""
    out = {}
    if not {"c_theta", "c_psi", "k"} & set(candidates.get("parameters", ())):
        return out
    for j, run in enumerate(candidates["runs"]):
        ex, _, c = run.partition("_")
        if c not in ("bs1", "bs2") or ex not in PAPER_TABLES:
            continue
        pairs = [cand["runs"][j] for cand in candidates["candidates"]]
        ok = [(m, a) for m, a in pairs if m is not None and a is not None]
        printed = PAPER_TABLES[ex][1].get(c)
        out[run] = {
            "candidates": len(pairs),
            "converged": len(ok),
            "min_ratio": min((m / a**2 for m, a in ok), default=None),
            "min_fit": None
            if printed is None
            else min(
                (math.log(m / printed[0]) ** 2 + math.log(a / printed[1]) ** 2 for m, a in ok),
                default=None,
            ),
        }
    return out


# ----------------------------------------------------------------------------- tables.json


def build_tables(study: Study, total_time: float | None = None) -> dict:
    """The content of ``tables.json``."""
    extras = pid2_extras(study)
    pid2_runs = {ex: study.results[("paper", ex, "pid2")] for ex in EXAMPLES}
    fluctuation = fluctuation_table(study)
    return {
        "meta": {
            "mode": "quick" if study.quick else "full",
            "durations_s": study.durations,
            "disturbance_windows_s": study.windows,
            "control_period_s": study.control_period,
            "jax_version": jax.__version__,
            "total_time_s": total_time,
            "batches": study.timings,
        },
        "table5": {
            "inputs": [list(p) for p in TABLE5_INPUTS],
            "outputs": ["dkp", "dki", "dkd"],
            "variants": table5(),
        },
        "table7": error_table(study, "tanh"),
        "table8": error_table(study, "ellipse"),
        "steady_state": steady_state_table(study),
        "claims": ordering_claims(study, extras),
        "fluctuation": fluctuation,
        "qualitative_claims": qualitative_claims(fluctuation),
        "backstepping": backstepping_evidence(study),
        "pid2": {"default_runs": pid2_runs, **extras},
        "sensitivity": sensitivity(study),
        "figures": list(figures.FIGURE_FILES),
    }


def check_finite(obj, where: str = "tables") -> None:
    """Raise ValueError naming the first non-finite number in a JSON-like object."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            check_finite(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            check_finite(v, f"{where}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"{where} is {obj!r}; tables.json holds finite numbers only")


# ----------------------------------------------------------------------------- every claim


def _status(held: bool) -> str:
    return "holds" if held else "does not hold"


def _ordering_status(status: str) -> str:
    return {"held": "holds", "not held": "does not hold"}.get(status, status)


def _pid2_claims(tables: dict) -> list[dict]:
    claims = []
    for ex, table in (("tanh", tables["table7"]), ("ellipse", tables["table8"])):
        r = table["rows"]["pid2"]["ours"]
        claims.append(
            {
                "claim": f"Table {7 if ex == 'tanh' else 8}: PID 2 converges ({ex})",
                "status": _status(not r["diverged"]),
                "numbers": f"diverged at t = {r['diverged_at_s']:.2f} s"
                if r["diverged"]
                else f"MSE {r['mse']:.4f}, MAE {r['mae']:.4f}",
            }
        )
    return claims


def _ordering_rows(tables: dict) -> list[dict]:
    rows = []
    for c in tables["claims"]:
        f, o = c["ours_fuzzy"], c["ours_other"]
        numbers = (
            f"fuzzy {cell(f, 'mse')} / {cell(f, 'mae')} vs "
            f"{cell(o, 'mse')} / {cell(o, 'mae')} (MSE / MAE)"
        )
        rows.append(
            {"claim": c["claim"], "status": _ordering_status(c["ours"]), "numbers": numbers}
        )
    return rows


def _similar_claim(tables: dict) -> list[dict]:
    rows = tables["table7"]["rows"]
    f, p1 = rows["fuzzy"]["ours"], rows["pid1"]["ours"]
    if f["diverged"] or p1["diverged"]:
        return []
    ratios = (f["mse"] / p1["mse"], f["mae"] / p1["mae"])
    return [
        {
            "claim": "§4.1: the fuzzy PID (inaccurate model) performs similarly to PID 1 "
            f"(accurate model), tanh; similar = MSE and MAE within {SIMILAR:.0%}",
            "status": _status(all(abs(x - 1) <= SIMILAR for x in ratios)),
            "numbers": f"fuzzy / PID 1: MSE × {ratios[0]:.3f}, MAE × {ratios[1]:.3f}",
        }
    ]


def _qualitative_rows(tables: dict) -> list[dict]:
    rows = []
    for q in tables["qualitative_claims"]:
        per = "; ".join(
            f"{FLUCTUATION_MEASURES[m][0]} fuzzy {v['fuzzy']:.3g} vs "
            + ", ".join(f"{LABELS[c]} {x:.3g}" for c, x in v["others"].items())
            for m, v in q["per_measure"].items()
            if v["fuzzy"] is not None
        )
        rows.append(
            {"claim": q["claim"], "status": _ordering_status(q["status"]), "numbers": per or "—"}
        )
    return rows


def _steady_claim(tables: dict) -> list[dict]:
    ss = tables["steady_state"]
    if not ss.get("settled"):
        return []
    checked = {k: v for k, v in ss["agrees_to_printed_digits"].items() if v is not None}
    return [
        {
            "claim": "§4.2: ellipse steady state v = −0.52 m/s, r = 0.03 rad/s, τr = −1007 N m, "
            "U = 2.0 m/s (to the printed digits)",
            "status": _status(all(checked.values())),
            "numbers": ", ".join(f"{k} = {ss['mean'][k]:.4g}" for k in checked),
        }
    ]


def _model_error_claims(tables: dict) -> list[dict]:
    me = tables["sensitivity"]["model_error"]
    claims = []
    for ex in EXAMPLES:
        conv = {c: sum(not r["diverged"] for r in me[ex][c]) for c in SWEPT_CONTROLLERS}
        claims.append(
            {
                "claim": "§4 (robustness to the model): the fuzzy PID tolerates controller-model "
                f"errors at least as well as PID 2 and Backstepping 2 ({ex}, converging "
                f"runs of the {len(me['factors'])}-point model-error sweep)",
                "status": _status(conv["fuzzy"] >= max(conv["pid2"], conv["bs2"])),
                "numbers": ", ".join(f"{LABELS[c]} {n}" for c, n in conv.items()),
            }
        )
    return claims


def _robustness_claims(robustness: dict) -> list[dict]:
    claims = []
    for ex, summary in robustness.items():
        rates = {k: v["failures"]["rate"] for k, v in summary["controllers"].items()}
        fz, p1 = rates.get("Fuzzy PID"), rates.get("PID 1")
        if fz is None or p1 is None:
            continue
        claims.append(
            {
                "claim": f"Title (robustness), {ex} Monte Carlo study (n = {summary['n']}, seed "
                f"{summary['seed']}): the fuzzy PID fails in ≤ {ROBUST_RATE:.0%} of "
                f"realisations and at most {ROBUST_MARGIN * 100:g} point above PID 1",
                "status": _status(fz <= ROBUST_RATE and fz <= p1 + ROBUST_MARGIN),
                "numbers": ", ".join(f"{k} {v:.1%}" for k, v in rates.items()),
            }
        )
    return claims


def paper_claims(tables: dict, robustness: dict) -> list[dict]:
    """Every claim of the paper we test, with "holds" / "does not hold" and its numbers.

    ``tables`` is the content of ``tables.json``; ``robustness`` the Monte Carlo studies'
    summaries by name (``reproduction.report.robustness_results``).
    """
    return [
        *_pid2_claims(tables),
        *_ordering_rows(tables),
        *_similar_claim(tables),
        *_qualitative_rows(tables),
        *_steady_claim(tables),
        *_model_error_claims(tables),
        *_robustness_claims(robustness),
    ]
