"""``jaxauv reproduce``: rerun the paper's study and write a report to put beside the paper.

``jaxauv reproduce [--out DIR] [--quick]`` (default ``DIR`` = ``results/paper``) runs both
examples (tanh, ellipse) with the five controllers (PID 1, PID 2, Backstepping 1,
Backstepping 2, Fuzzy PID) and writes into ``DIR``:

- ``REPORT.md`` and ``tables.json`` (the same numbers): Table 5 (fuzzy increments at the
  paper's four inputs, three fuzzy systems), Tables 7 and 8 (MSE, MAE) beside the printed
  values with the ratio, the ellipse steady state (§4.2), the paper's ordering claims held or
  not, PID 2's divergence and a labelled extra (PID 2 with larger derivative gains), and the
  sensitivity analysis of §3.4 (closed loop with 7-TMF / 7-GMF / 5-TMF fuzzy systems, and a
  sweep of the controller's model error from 0.4 to 1.6 of nominal);
- one PNG per figure, named after the paper's (``fig07_tanh_path3d.png``; see
  :data:`FIGURE_FILES`), plus ``sensitivity_*.png`` and ``extra_*.png``.
- ``manifest.json``, written last: the run, its settings and every file above with its size
  and SHA-256. The files are committed as one set (:mod:`jaxauv.outputs`): a run killed or
  failed before the commit leaves ``DIR`` as the earlier run left it; files and folders of
  ``DIR`` that no run of ``reproduce`` wrote are left alone.

Everything is computed: nothing is copied from the paper except the printed numbers it is
compared with (:data:`PAPER_TABLE5`, :data:`PAPER_TABLE7`, :data:`PAPER_TABLE8`,
:data:`PAPER_STEADY_STATE`).

Runs that share a compiled structure (example, controller kind, fuzzy system, substeps) run
as one ``simulate_batch`` call: per example, PID 1 + PID 2 + the PID 2 sweeps, Backstepping
1 + 2 + the model-error sweep, and Fuzzy PID + its sweep are three batches; with the two other
fuzzy systems and the integrator check the study compiles twelve programs (ten with
``--quick``). A diverged run is reported as diverged with its time, never as a number;
``tables.json`` holds only finite numbers (``null`` where a value is undefined).

``--quick`` runs 40 s horizons with the disturbance window moved to [15, 30] s (a smoke test;
its numbers are not the paper's and the steady state is not settled).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import pathlib
import sys
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import fuzzy, outputs, plots
from jaxauv.closed_loop import simulate, simulate_batch
from jaxauv.params import CASE_FACTORS, PARAM_NAMES, nominal
from jaxauv.progress import CompileTimer, Progress, clock
from jaxauv.scenario import build_scenario, paper_config, stack

COMMAND = "reproduce"
DEFAULT_OUT = "results/paper"

EXAMPLES = ("tanh", "ellipse")
CONTROLLERS = ("pid1", "pid2", "bs1", "bs2", "fuzzy")
LABELS = {
    "pid1": "PID 1",
    "pid2": "PID 2",
    "bs1": "Backstepping 1",
    "bs2": "Backstepping 2",
    "fuzzy": "Fuzzy PID",
}
EXAMPLE_TITLES = {"tanh": "Example 1 (tanh path)", "ellipse": "Example 2 (ellipse)"}
INACCURATE_MODEL = {"tanh": "case 1", "ellipse": "case 2"}

# Horizons [s]: the full run's are the paper's; --quick also moves the disturbance window [s]
# inside its horizon (the full run keeps the paper's).
FULL_DURATION = {"tanh": 450.0, "ellipse": 200.0}
QUICK_DURATION = {"tanh": 40.0, "ellipse": 40.0}
QUICK_WINDOW = (15.0, 30.0)

# The ellipse steady state (§4.2) is the mean over the last STEADY_WINDOW seconds of the run.
STEADY_WINDOW = 20.0
# ``transient_share`` of a run: the fraction of Σ‖ε‖² (hence of MSE) from t < TRANSIENT [s].
TRANSIENT = 30.0

# Fuzzy systems of §3.4 / Table 5: name -> paper_system(family, n_sets).
FUZZY_VARIANTS = {"7-TMF": ("triangular", 7), "7-GMF": ("gaussian", 7), "5-TMF": ("triangular", 5)}

# Model-error sweep: every parameter of the controller's model scaled by one factor.
MODEL_FACTORS = tuple(float(f) for f in np.round(np.linspace(0.4, 1.6, 13), 10))
SWEPT_CONTROLLERS = ("pid2", "bs2", "fuzzy")

# Extra (not the paper's setting): PID 2 with larger derivative gains kd0.
KD_GRID = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0)
KD_SWEEPS = {"pitch": "kd0 raised in pitch only", "pitch_yaw": "kd0 raised in pitch and yaw"}
SUBSTEPS_CHECK = 4  # RK4 substeps per sample in the integrator check of PID 2's divergence
# Attribution of PID 2's divergence: its inaccurate model with these parameters put back to
# nominal (the rest stay case 1 / case 2).
ATTRIBUTION = {
    "m55": ("m55",),
    "m66": ("m66",),
    "m55, m66": ("m55", "m66"),
    "m11, m33 (Munk moment)": ("m11", "m33"),
    "m11, m22, m33": ("m11", "m22", "m33"),
    "W, GML": ("W", "GML"),
    "d11 … d66": ("d11", "d22", "d33", "d55", "d66"),
}

# ----------------------------------------------------------------------------- paper numbers

TABLE5_INPUTS = ((0.07, -0.1), (-0.07, -0.1), (-0.07, 0.1), (0.07, 0.1))
# As printed (strings, so the printed digits are kept): [case][dkp, dki, dkd].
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
# (MSE [m²], MAE [m]); a controller the paper does not report is absent.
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


# ----------------------------------------------------------------------------- claims, calibration

# The robustness claim: in a Monte Carlo study the fuzzy PID fails in at most this fraction of
# realisations, and at most ROBUST_MARGIN above PID 1's rate.
ROBUST_RATE = 0.02
ROBUST_MARGIN = 0.01
# "Similar performance to PID 1" (§4.1): the fuzzy PID's MSE and MAE within this factor of PID 1's.
SIMILAR = 0.10


def backstepping_evidence(study: Study) -> dict:
    """Per backstepping run of the paper (both models, both examples): ours with the
    calibrated and the previous defaults (MSE, MAE, MSE/MAE², initial ‖ε‖, mean ‖ε‖ over the
    second half, share of Σ‖ε‖² before ``TRANSIENT``) beside the paper's MSE/MAE² where it
    prints the row. MSE/MAE² = E‖ε‖² / (E‖ε‖)² ≥ 1, with 1 only for a constant error norm."""
    out = {}
    for ex in EXAMPLES:
        _, printed = PAPER_TABLES[ex]
        for c in ("bs1", "bs2"):
            entry = {"paper": None}
            if c in printed:
                mse, mae = printed[c]
                entry["paper"] = {"mse": mse, "mae": mae, "ratio": mse / mae**2}
            for which in ("paper", "previous"):
                r = study.results.get((which, ex, c))
                if r is None:
                    continue
                entry["ours" if which == "paper" else "previous"] = {
                    **{k: r.get(k) for k in ("mse", "mae", "diverged", "initial_error",
                                             "late_mean_error", "transient_share")},
                    "ratio": None if r["diverged"] else r["mse"] / r["mae"] ** 2,
                }
            out[f"{ex}_{c}"] = entry
    return out


def _read_json(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


# Where the Monte Carlo studies' summaries are looked for under ``out``: the robustness studies
# and their rerun on a seed the calibration never saw.
ROBUSTNESS_DIRS = {"": "robustness", ", fresh seed": "calibration/fresh_seed"}


def robustness_results(out: pathlib.Path) -> dict:
    """The Monte Carlo studies' summaries found under ``out/<ROBUSTNESS_DIRS>/<example>/``."""
    found = {}
    for suffix, folder in ROBUSTNESS_DIRS.items():
        for ex in EXAMPLES:
            summary = _read_json(out / folder / ex / "summary.json")
            if summary is not None:
                found[ex + suffix] = summary
    return found


def calibration_results(out: pathlib.Path) -> tuple[dict, dict]:
    """The calibrations found under ``out/calibration/<name>/`` (``calibrated.json``) by name,
    and their backstepping screening (``screened_backstepping`` of ``candidates.json``)."""
    found, screened = {}, {}
    for path in sorted((out / "calibration").glob("*/calibrated.json")):
        summary = _read_json(path)
        if summary is None or summary.get("quick"):
            continue
        found[path.parent.name] = summary
        candidates = _read_json(path.parent / "candidates.json")
        if candidates is not None:
            screened[path.parent.name] = screened_backstepping(candidates)
    return found, screened


def _ordering_status(c: dict) -> str:
    return {"held": "holds", "not held": "does not hold"}.get(c["ours"], c["ours"])


def paper_claims(tables: dict, robustness: dict) -> list[dict]:
    """Every claim of the paper we test, with "holds" / "does not hold" and its numbers."""
    claims = []
    for ex, table in (("tanh", tables["table7"]), ("ellipse", tables["table8"])):
        r = table["rows"]["pid2"]["ours"]
        claims.append({
            "claim": f"Table {7 if ex == 'tanh' else 8}: PID 2 converges ({ex})",
            "status": "does not hold" if r["diverged"] else "holds",
            "numbers": (f"diverged at t = {r['diverged_at_s']:.2f} s" if r["diverged"]
                        else f"MSE {r['mse']:.4f}, MAE {r['mae']:.4f}"),
        })
    for c in tables["claims"]:
        f, o = c["ours_fuzzy"], c["ours_other"]
        claims.append({"claim": c["claim"], "status": _ordering_status(c),
                       "numbers": f"fuzzy {_cell(f, 'mse')} / {_cell(f, 'mae')} vs "
                                  f"{_cell(o, 'mse')} / {_cell(o, 'mae')} (MSE / MAE)"})
    rows = tables["table7"]["rows"]
    f, p1 = rows["fuzzy"]["ours"], rows["pid1"]["ours"]
    if not (f["diverged"] or p1["diverged"]):
        ratios = (f["mse"] / p1["mse"], f["mae"] / p1["mae"])
        claims.append({
            "claim": "§4.1: the fuzzy PID (inaccurate model) performs similarly to PID 1 "
                     f"(accurate model), tanh; similar = MSE and MAE within {SIMILAR:.0%}",
            "status": "holds" if all(abs(x - 1) <= SIMILAR for x in ratios) else "does not hold",
            "numbers": f"fuzzy / PID 1: MSE × {ratios[0]:.3f}, MAE × {ratios[1]:.3f}",
        })
    for q in tables["qualitative_claims"]:
        per = "; ".join(
            f"{FLUCTUATION_MEASURES[m][0]} fuzzy {v['fuzzy']:.3g} vs "
            + ", ".join(f"{LABELS[c]} {x:.3g}" for c, x in v["others"].items())
            for m, v in q["per_measure"].items() if v["fuzzy"] is not None
        )
        claims.append({"claim": q["claim"], "status": _ordering_status({"ours": q["status"]}),
                       "numbers": per or "—"})
    ss = tables["steady_state"]
    if ss.get("settled"):
        agree = ss["agrees_to_printed_digits"]
        checked = {k: v for k, v in agree.items() if v is not None}
        claims.append({
            "claim": "§4.2: ellipse steady state v = −0.52 m/s, r = 0.03 rad/s, τr = −1007 N m, "
                     "U = 2.0 m/s (to the printed digits)",
            "status": "holds" if all(checked.values()) else "does not hold",
            "numbers": ", ".join(f"{k} = {ss['mean'][k]:.4g}" for k in checked),
        })
    me = tables["sensitivity"]["model_error"]
    for ex in EXAMPLES:
        conv = {c: sum(not r["diverged"] for r in me[ex][c]) for c in SWEPT_CONTROLLERS}
        holds = conv["fuzzy"] >= max(conv["pid2"], conv["bs2"])
        claims.append({
            "claim": f"§4 (robustness to the model): the fuzzy PID tolerates controller-model "
                     f"errors at least as well as PID 2 and Backstepping 2 ({ex}, converging "
                     f"runs of the {len(me['factors'])}-point model-error sweep)",
            "status": "holds" if holds else "does not hold",
            "numbers": ", ".join(f"{LABELS[c]} {n}" for c, n in conv.items()),
        })
    for ex, summary in robustness.items():
        rates = {k: v["failures"]["rate"] for k, v in summary["controllers"].items()}
        fz, p1 = rates.get("Fuzzy PID"), rates.get("PID 1")
        if fz is None or p1 is None:
            continue
        claims.append({
            "claim": f"Title (robustness), {ex} Monte Carlo study (n = {summary['n']}, seed "
                     f"{summary['seed']}): the fuzzy PID fails in ≤ {ROBUST_RATE:.0%} of "
                     f"realisations and at most {ROBUST_MARGIN * 100:g} point above PID 1",
            "status": "holds" if fz <= ROBUST_RATE and fz <= p1 + ROBUST_MARGIN
            else "does not hold",
            "numbers": ", ".join(f"{k} {v:.1%}" for k, v in rates.items()),
        })
    return claims


def _fit_summary(t7: dict, t8: dict) -> list[str]:
    """The summary's line on L over both tables, calibrated and previous defaults."""
    fits = [t.get("fit_L", {}) for t in (t7, t8)]
    if any(f.get("ours") is None for f in fits):
        return []
    ours = sum(f["ours"] for f in fits)
    prev = None if any(f.get("previous") is None for f in fits) else sum(
        f["previous"] for f in fits)
    return [f"- **Distance to the paper** over the 16 printed numbers of Tables 7 and 8: L = Σ "
            f"(ln ours − ln paper)² = **{ours:.3f}** with the calibrated defaults"
            + (f" ({prev:.2f} with the previous defaults, `paper_config(..., "
               "defaults=\"previous\")`)." if prev is not None else ".")]


def _paper_claims_md(claims: list[dict]) -> list[str]:
    lines = ["| claim | under the calibrated defaults | numbers |", "|---|---|---|"]
    lines += [f"| {c['claim']} | **{c['status']}** | {c['numbers']} |" for c in claims]
    return lines


def _log_distance(a: dict, b: dict) -> dict:
    """Per parameter, the largest |ln a − ln b| over its entries; and over all of them."""
    per = {k: float(np.max(np.abs(np.log(np.asarray(a[k], float))
                                  - np.log(np.asarray(b[k], float))))) for k in a if k in b}
    return {"per_parameter": per, "max": max(per.values()) if per else None}


def _calibration_md(calibrations: dict) -> list[str]:
    """The calibrations' loss terms and sets, and how far apart two of them are."""
    if not calibrations:
        return []
    lines = ["## Calibration of the unprinted settings", "",
             "The settings the paper does not print were fitted to its 16 printed numbers by "
             "`jaxauv calibrate` (results under `calibration/`): L = Σ (ln ours − ln paper)² "
             "over the MSE/MAE targets, a divergence penalty (PID 2 must converge), and a "
             "robustness term from each run's Monte Carlo batch (failure rate, CVaR of MSE), "
             "so that the fit cannot buy the numbers with fragility.", "",
             "| calibration | L (16 numbers) | failure term | CVaR term | total | "
             "Monte Carlo failures per run |", "|---|---|---|---|---|---|"]
    for name, c in calibrations.items():
        t = c["best"]["terms"]
        fails = ", ".join(f"{r['run']} {r.get('mc_failure_rate', 0):.0%}"
                          for r in c["best"]["runs"])
        lines.append(f"| {name} | {t['numbers']:.3f} | {t['failure']:.3f} | {t['cvar']:.3f} | "
                     f"{t['total']:.3f} | {fails} |")
    names = list(calibrations)
    lines += ["", "| parameter | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    first = calibrations[names[0]]["parameters"]
    for k in first:
        cells = [np.array2string(np.asarray(calibrations[n]["parameters"][k]), precision=4,
                                 separator=", ") for n in names]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    if len(names) >= 2:
        d = _log_distance(calibrations[names[0]]["parameters"],
                          calibrations[names[1]]["parameters"])
        worst = max(d["per_parameter"], key=d["per_parameter"].get)
        lines += ["", f"**Stability of the fit**: {names[0]} and {names[1]} (two calibrations "
                  f"from different seeds) differ by at most a factor "
                  f"{math.exp(d['max']):.2f} in any entry (largest in {worst}); per parameter, "
                  "max |ln a − ln b|: "
                  + ", ".join(f"{k} {v:.2f}" for k, v in d["per_parameter"].items()) + "."]
    lines.append("")
    return lines


def _backstepping_md(evidence: dict, calibrations: dict) -> list[str]:
    """Why the paper's backstepping rows are not matched, with the numbers."""
    lines = ["## The backstepping rows", "",
             "MSE/MAE² = E‖ε‖² / (E‖ε‖)² is 1 only for an error norm that never changes, and "
             "grows with the share of a run spent converging from the initial offset.", "",
             "| run | paper MSE / MAE (MSE/MAE²) | ours MSE / MAE (MSE/MAE²) | ‖ε(0)‖ [m] | "
             "mean ‖ε‖, second half [m] | share of Σ‖ε‖² in the first "
             f"{TRANSIENT:g} s | previous defaults MSE / MAE |", "|---|---|---|---|---|---|---|"]
    for name, e in evidence.items():
        p, o, v = e["paper"], e.get("ours"), e.get("previous")
        ptxt = "not reported" if p is None else (f"{p['mse']:.4f} / {p['mae']:.4f} "
                                                 f"({p['ratio']:.2f})")
        if o is None or o["diverged"]:
            otxt, rest = "diverged", "— | — | —"
        else:
            otxt = f"{o['mse']:.4f} / {o['mae']:.4f} ({o['ratio']:.2f})"
            rest = (f"{o['initial_error']:.2f} | {o['late_mean_error']:.3f} | "
                    f"{o['transient_share']:.0%}")
        vtxt = "—" if v is None else (f"{_cell(v, 'mse')} / {_cell(v, 'mae')}")
        lines.append(f"| {name} | {ptxt} | {otxt} | {rest} | {vtxt} |")
    lines.append("")
    lines += _backstepping_reading(evidence)
    for name, screened in calibrations.items():
        lines += _screened_backstepping_md(name, screened)
    return lines


def _backstepping_reading(evidence: dict) -> list[str]:
    """What the paper's backstepping rows imply, set against our runs' numbers."""
    parts = []
    for name, e in evidence.items():
        p, o = e["paper"], e.get("ours")
        if p is None or o is None or o["diverged"]:
            continue
        parts.append(
            f"{name}: the paper's MSE/MAE² = {p['ratio']:.2f} means ‖ε‖ stays near its mean "
            f"{p['mae']:.2f} m for almost the whole run, yet the run starts "
            f"{o['initial_error']:.2f} m off the path; ours keeps a persistent offset too "
            f"(mean ‖ε‖ over the second half {o['late_mean_error']:.2f} m) but spends "
            f"{o['transient_share']:.0%} of Σ‖ε‖² converging in the first {TRANSIENT:g} s, "
            f"hence MSE/MAE² = {o['ratio']:.2f}")
    if not parts:
        return []
    return ["Reading: " + "; ".join(parts) + ". A row with MSE/MAE² near 1 and an error norm "
            "near its MAE from t = 0 on is what a constant offset without an approach "
            "transient gives: either the paper's backstepping runs started on an offset "
            "path, or their statistics leave the approach out; neither is stated, so the "
            "reconstruction (eqs. 25–26 with the virtual controls of the model page) is left "
            "as it is and the two rows stay apart in MAE (the table above).", ""]


def screened_backstepping(candidates: dict) -> dict:
    """Over a calibration's global candidates (``candidates.json``), per backstepping run:
    how many converged, the smallest MSE/MAE² and the smallest (ln MSE/MSE_p)² + (ln MAE/MAE_p)²
    against the paper's row (None where the paper prints none)."""
    out = {}
    runs = candidates["runs"]
    for j, run in enumerate(runs):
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
            "min_fit": None if printed is None else min(
                (math.log(m / printed[0]) ** 2 + math.log(a / printed[1]) ** 2 for m, a in ok),
                default=None),
        }
    return out


def _screened_backstepping_md(name: str, screened: dict) -> list[str]:
    if not screened:
        return []
    parts = [f"{run}: {v['converged']} of {v['candidates']} converged, smallest MSE/MAE² "
             f"{v['min_ratio']:.2f}" + ("" if v["min_fit"] is None else
                                         f", smallest fit term {v['min_fit']:.3f}")
             for run, v in screened.items() if v["min_ratio"] is not None]
    return [f"Over the global candidates of calibration {name} (backstepping gains c_theta, "
            "c_psi, k1…k5 spread over their bounds): " + "; ".join(parts) + ".", ""]


# ----------------------------------------------------------------------------- figures

FIGURE_CAPTIONS = {
    "fig05_membership_7tmf.png": "Fig. 5: membership functions of e, ec and of the outputs, "
    "7-valued TMF",
    "fig05_membership_7gmf.png": "Fig. 5 variant: membership functions, 7-valued GMF [choice]",
    "fig05_membership_5tmf.png": "Fig. 5 variant: membership functions, 5-valued TMF [choice]",
    "fig06_surface_7tmf.png": "Fig. 6: fuzzy control surfaces Δkp, Δki, Δkd, 7-valued TMF",
    "fig06_surface_7gmf.png": "Fig. 6: fuzzy control surfaces, 7-valued GMF [choice]",
    "fig06_surface_5tmf.png": "Fig. 6: fuzzy control surfaces, 5-valued TMF [choice]",
    "fig07_tanh_path3d.png": "Fig. 7: 3D tanh path following",
    "fig08_tanh_pathxy.png": "Fig. 8: 3D tanh path following, x-y projection",
    "fig09_tanh_errors.png": "Fig. 9: tanh path following errors",
    "fig10_tanh_control_inputs.png": "Fig. 10: control inputs of tanh path following",
    "fig11_tanh_speeds.png": "Fig. 11: linear and angular speeds, tanh path following",
    "fig12_tanh_gains_surge.png": "Fig. 12: self-tuned gains of the fuzzy PID, surge direction",
    "fig13_tanh_gains_pitch.png": "Fig. 13: self-tuned gains of the fuzzy PID, pitch direction",
    "fig14_tanh_gains_yaw.png": "Fig. 14: self-tuned gains of the fuzzy PID, yaw direction",
    "fig15_ellipse_path3d.png": "Fig. 15: 3D ellipse path following",
    "fig16_ellipse_errors.png": "Fig. 16: 3D ellipse path following errors",
    "fig17_ellipse_speeds.png": "Fig. 17: linear and angular speeds, 3D ellipse path following",
    "fig18_ellipse_control_inputs.png": "Fig. 18: control inputs of 3D ellipse path following",
    "extra_ellipse_pathxy.png": "Extra (not in the paper): ellipse, x-y projection",
    "extra_ellipse_gains.png": "Extra (not in the paper): ellipse, self-tuned gains of the fuzzy "
    "PID",
    "sensitivity_fuzzy_variants.png": "Sensitivity (§3.4): closed-loop MSE/MAE with 7-TMF, "
    "7-GMF, 5-TMF",
    "sensitivity_model_error.png": "Sensitivity: MSE/MAE against the controller's model error",
    "extra_pid2_kd_sweep.png": "Extra (not the paper's setting): PID 2 with larger kd0",
}
FIGURE_FILES = tuple(FIGURE_CAPTIONS)
FIGURE_DPI = 100

# ----------------------------------------------------------------------------- numbers


def _finite(x) -> float | None:
    """A float, or None where it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _decimals(printed: str) -> int:
    return len(printed.split(".")[1]) if "." in printed else 0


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
        decimals = [[_decimals(p) for p in row] for row in printed]
        paper = [[float(p) for p in row] for row in printed]
        match = [
            [bool(round(o, d) == round(p, d)) for o, p, d in zip(orow, prow, drow, strict=True)]
            for orow, prow, drow in zip(ours.tolist(), paper, decimals, strict=True)
        ]
        out[name] = {"ours": ours.tolist(), "paper": paper, "decimals": decimals, "match": match}
    return out


def steady_state(trajectory, window: float = STEADY_WINDOW) -> dict:
    """Means of u, v [m/s], r [rad/s], τr [N m] and U [m/s] over the last ``window`` s.

    ``trajectory`` is one run (not a batch). Also returns the window [t0, t1] [s] and the
    standard deviation of each quantity over it (a settled run has small ones).
    """
    t = np.asarray(trajectory.t, dtype=float)
    state = np.asarray(trajectory.state, dtype=float)
    tau = np.asarray(trajectory.tau, dtype=float)
    T = t[1] - t[0]
    keep = t >= t[-1] + T - window - 1e-9
    values = {
        "u": state[keep, 5],
        "v": state[keep, 6],
        "r": state[keep, 9],
        "tau_r": tau[keep, 2],
        "U": np.linalg.norm(state[keep, 5:8], axis=-1),
    }
    return {
        "window_s": [float(t[keep][0]), float(t[-1] + T)],
        "mean": {k: float(v.mean()) for k, v in values.items()},
        "std": {k: float(v.std()) for k, v in values.items()},
    }


def ellipse_steady_state(defaults: str = "calibrated") -> dict:
    """:func:`steady_state` of the full 200 s ellipse fuzzy PID run, run alone, with
    the calibrated or the ``"previous"`` defaults."""
    scenario = build_scenario(paper_config("ellipse", "fuzzy", defaults))
    return steady_state(jax.tree_util.tree_map(np.asarray, simulate(scenario, False)))


def run_result(trajectory, T: float) -> dict:
    """MSE [m²], MAE [m], max ‖ε‖ [m] of one run, or None with ``diverged`` and its time [s]."""
    diverged = bool(np.asarray(trajectory.status.diverged))
    first_bad = int(np.asarray(trajectory.status.first_bad))
    if diverged:
        last = np.asarray(trajectory.state, dtype=float)[max(first_bad - 1, 0)]
        return {
            "mse": None,
            "mae": None,
            "max_error": None,
            "diverged": True,
            "diverged_at_s": round(first_bad * T, 10),
            "transient_share": None,
            "initial_error": None,
            "late_mean_error": None,
            "last_valid_theta": _finite(last[3]),
        }
    err = np.asarray(trajectory.error, dtype=float)
    norm = np.linalg.norm(err, axis=-1)
    t = np.asarray(trajectory.t)
    early = t < TRANSIENT
    return {
        "mse": _finite(np.mean(norm**2)),
        "mae": _finite(np.mean(norm)),
        "max_error": _finite(norm.max()),
        "diverged": False,
        "diverged_at_s": None,
        "transient_share": _finite(np.sum(norm[early] ** 2) / np.sum(norm**2)),
        "initial_error": _finite(norm[0]),
        "late_mean_error": _finite(np.mean(norm[t >= t[-1] / 2])),
    }


FLUCTUATION_MEASURES = {
    "error": ("error fluctuation", "m"),
    "U": ("std of U", "m/s"),
    "tau_u": ("std of τu", "N"),
    "tau_q": ("std of τq", "N m"),
    "tau_r": ("std of τr", "N m"),
}


def disturbance_fluctuation(trajectory, window) -> dict | None:
    """How much a run fluctuates while the disturbance acts (t_on ≤ t ≤ t_off).

    ``error``: RMS of ε − mean(ε) over the window [m] (oscillation, not offset); ``U``: standard
    deviation of U [m/s]; ``tau_u``, ``tau_q``, ``tau_r``: standard deviations of the inputs
    [N, N m]. None for a diverged run. This is our measure of the paper's qualitative
    "smoother" / "less fluctuant" (§4.1, §4.2), which the paper does not define.
    """
    if bool(np.asarray(trajectory.status.diverged)):
        return None
    t = np.asarray(trajectory.t, dtype=float)
    keep = (t >= window[0]) & (t <= window[1])
    err = np.asarray(trajectory.error, dtype=float)[keep]
    state = np.asarray(trajectory.state, dtype=float)[keep]
    tau = np.asarray(trajectory.tau, dtype=float)[keep]
    dev = err - err.mean(axis=0)
    return {
        "error": float(np.sqrt(np.mean(np.sum(dev**2, axis=-1)))),
        "U": float(np.linalg.norm(state[:, 5:8], axis=-1).std()),
        "tau_u": float(tau[:, 0].std()),
        "tau_q": float(tau[:, 1].std()),
        "tau_r": float(tau[:, 2].std()),
    }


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


def qualitative_claims(fluctuation: dict) -> list[dict]:
    """The paper's "smoother" claims tested with :func:`disturbance_fluctuation`.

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


# ----------------------------------------------------------------------------- the study


@dataclasses.dataclass
class Member:
    """One run of a batch: what it is (``key``), its label and its configuration."""

    key: tuple
    label: str
    config: dict
    scenario: Any = None


@dataclasses.dataclass
class Study:
    """Everything the study ran: per key, the run's trajectory (NumPy) and its result."""

    quick: bool
    durations: dict
    windows: dict
    trajectories: dict = dataclasses.field(default_factory=dict)
    results: dict = dataclasses.field(default_factory=dict)
    timings: list = dataclasses.field(default_factory=list)
    control_period: float | None = None


def example_config(example: str, controller: str, quick: bool,
                   defaults: str = "calibrated") -> dict:
    """``paper_config`` of a paper run, with the quick horizon and window when ``quick``."""
    config = paper_config(example, controller, defaults)
    if quick:
        config["duration"] = QUICK_DURATION[example]
        config["disturbance"] = dict(config["disturbance"], window=list(QUICK_WINDOW))
    return config


def _with_scaled_model(scenario, factor: float):
    """The scenario with every controller-model parameter at ``factor`` × nominal."""
    model = nominal().scaled(dict.fromkeys(PARAM_NAMES, factor))
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, model=model)
    )


def _batches(example: str, quick: bool) -> list[tuple[str, list[Member]]]:
    """The study's batches for one example: (description, members sharing one structure)."""
    cfg = lambda controller: example_config(example, controller, quick)  # noqa: E731

    def model_sweep(controller: str) -> list[Member]:
        members = []
        for f in MODEL_FACTORS:
            m = Member(
                ("model_error", example, controller, f),
                f"{LABELS[controller]} ×{f:g}",
                cfg(controller),
            )
            m.scenario = _with_scaled_model(build_scenario(m.config), f)
            members.append(m)
        return members

    def previous(controller: str) -> Member:
        return Member(("previous", example, controller), f"{LABELS[controller]} (previous)",
                      example_config(example, controller, quick, "previous"))

    pid = [Member(("paper", example, c), LABELS[c], cfg(c)) for c in ("pid1", "pid2")]
    pid += [previous(c) for c in ("pid1", "pid2")]
    for sweep in KD_SWEEPS:
        for kd in KD_GRID:
            # PID 2 of the previous defaults (kd0 = [0.1, 1, 1], with which it diverges) with
            # kd0 raised: the sweep that showed why, kept beside the calibrated gains.
            config = example_config(example, "pid2", quick, "previous")
            kd0 = [0.1, kd, 1.0] if sweep == "pitch" else [0.1, kd, kd]
            config["controller"] = dict(config["controller"], kd0=kd0)
            pid.append(Member(("kd_sweep", example, sweep, kd), f"PID 2 kd0={kd0}", config))
    pid += model_sweep("pid2")
    case = "case1" if example == "tanh" else "case2"
    for name, restored in ATTRIBUTION.items():
        m = Member(("attribution", example, name), f"PID 2, {name} nominal", cfg("pid2"))
        factors = {k: 1.0 if k in restored else CASE_FACTORS[case][k] for k in PARAM_NAMES}
        scenario = build_scenario(m.config)
        model = nominal().scaled(factors)
        m.scenario = dataclasses.replace(
            scenario, controller=dataclasses.replace(scenario.controller, model=model)
        )
        pid.append(m)

    bs = [Member(("paper", example, c), LABELS[c], cfg(c)) for c in ("bs1", "bs2")]
    bs += [previous(c) for c in ("bs1", "bs2")]
    bs += model_sweep("bs2")

    fz = [Member(("paper", example, "fuzzy"), LABELS["fuzzy"], cfg("fuzzy")), previous("fuzzy")]
    fz += model_sweep("fuzzy")

    batches = [
        ("PID 1, PID 2, PID 2 kd0 sweeps, model-error sweep and attribution", pid),
        ("Backstepping 1, Backstepping 2, Backstepping 2 model-error sweep", bs),
        ("Fuzzy PID (7-TMF), Fuzzy PID model-error sweep", fz),
    ]
    for name, (family, n_sets) in FUZZY_VARIANTS.items():
        if name == "7-TMF":
            continue
        config = cfg("fuzzy")
        config["fuzzy"] = {"family": family, "sets": n_sets}
        batches.append((f"Fuzzy PID ({name})", [Member(("variant", example, name), name, config)]))
    if not quick:  # one more compile per example; the smoke test leaves it out
        config = cfg("pid2")
        config["substeps"] = SUBSTEPS_CHECK
        batches.append(
            (
                f"PID 2 with {SUBSTEPS_CHECK} RK4 substeps (integrator check)",
                [Member(("substeps", example), "PID 2 substeps", config)],
            )
        )
    return batches


def _log(message: str, end: str = "\n") -> None:
    print(message, end=end, file=sys.stderr, flush=True)


def run_study(quick: bool = False, log: Callable[..., None] = _log) -> Study:
    """Run every batch of both examples; a progress line per batch on ``log``."""
    durations = QUICK_DURATION if quick else FULL_DURATION
    windows = {
        ex: list(QUICK_WINDOW) if quick else paper_config(ex, "fuzzy")["disturbance"]["window"]
        for ex in EXAMPLES
    }
    study = Study(quick, dict(durations), windows)
    plan = [(ex, desc, members) for ex in EXAMPLES for desc, members in _batches(ex, quick)]
    study_start = time.perf_counter()
    for i, (example, desc, members) in enumerate(plan, start=1):
        scenarios = [
            m.scenario if m.scenario is not None else build_scenario(m.config) for m in members
        ]
        log(
            f"reproduce: [{i:2d}/{len(plan)}] {example}: {desc} "
            f"({len(members)} run{'s' if len(members) > 1 else ''} of "
            f"{durations[example]:g} s) ...",
            end="",
        )
        start = time.perf_counter()
        with CompileTimer() as compiling:
            # checkpoint=False is passed positionally: the vmapped entry's in_axes expect it.
            batch = jax.block_until_ready(simulate_batch(stack(scenarios), False))
        elapsed = time.perf_counter() - start
        batch = jax.tree_util.tree_map(np.asarray, batch)
        T = float(scenarios[0].control_period)
        study.control_period = T
        diverged = []
        for j, m in enumerate(members):
            trajectory = jax.tree_util.tree_map(lambda x, j=j: x[j], batch)
            study.trajectories[m.key] = trajectory
            study.results[m.key] = run_result(trajectory, T)
            if m.key[0] in ("paper", "variant") and study.results[m.key]["diverged"]:
                diverged.append(
                    f"{m.label} diverged at t = {study.results[m.key]['diverged_at_s']:.2f} s"
                )
        study.timings.append(
            {"example": example, "batch": desc, "runs": len(members), "seconds": elapsed}
        )
        # The batches are alike (a compile and a run of a few seconds each): the ETA assumes
        # the remaining ones take the mean so far.
        remaining = (time.perf_counter() - study_start) / i * (len(plan) - i)
        log(
            f" compile {compiling.seconds:.1f} s, run {elapsed - compiling.seconds:.1f} s"
            + (f" ({'; '.join(diverged)})" if diverged else "")
            + (f"  ETA {clock(remaining)}" if i < len(plan) else "")
        )
    return study


# ----------------------------------------------------------------------------- tables


def _ratio(ours, paper) -> float | None:
    return None if ours is None or paper is None else ours / paper


def error_table(study: Study, example: str) -> dict:
    """Table 7 (tanh) or 8 (ellipse): per controller ours, paper's (or None) and ratio."""
    _, printed = PAPER_TABLES[example]
    rows = {}
    for c in CONTROLLERS:
        ours = study.results[("paper", example, c)]
        paper = dict(zip(("mse", "mae"), printed[c], strict=True)) if c in printed else None
        rows[c] = {
            "label": LABELS[c],
            "ours": ours,
            "previous": study.results.get(("previous", example, c)),
            "paper": paper,
            "ratio": None
            if paper is None
            else {
                k: _finite(_ratio(ours[k], paper[k])) if ours[k] is not None else None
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


# A diverged run's term in ``printed_fit``, per printed number (issue 16's convention).
DIVERGED_TERM = 5.0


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


def _better(a: dict, b: dict) -> bool:
    return a["mse"] < b["mse"] and a["mae"] < b["mae"]


def ordering_claims(study: Study, extras: dict) -> list[dict]:
    """The paper's claims "fuzzy PID better than X" (lower MSE and MAE), tested on our runs.

    ``extras`` supplies the kd-raised PID 2 used to test a claim that PID 2's divergence
    makes untestable as printed.
    """
    claims = []
    specs = [
        (
            "tanh",
            "pid2",
            "Table 7 and §4.1: fuzzy PID (case-1 model) better than PID 2 (case 1) under "
            "disturbance",
        ),
        ("tanh", "bs2", "Table 7 and §4.1: fuzzy PID (case 1) better than Backstepping 2 (case 1)"),
        (
            "ellipse",
            "pid2",
            "Table 8 and §4.2: fuzzy PID (case-2 model) better than PID 2 (case 2)",
        ),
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
    ]
    for example, other, text in specs:
        ours_f = study.results[("paper", example, "fuzzy")]
        ours_o = study.results[("paper", example, other)]
        _, printed = PAPER_TABLES[example]
        if other in printed:
            pf, po = (
                dict(zip(("mse", "mae"), printed["fuzzy"], strict=True)),
                dict(zip(("mse", "mae"), printed[other], strict=True)),
            )
            paper_status = "held" if _better(pf, po) else "not held"
        else:
            po, paper_status = None, "not reported"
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
            claim["ours"] = "not testable"
            claim["note"] = (
                f"{LABELS[other]} diverges at t = {ours_o['diverged_at_s']:.2f} s with "
                "the default gains, so no MSE/MAE exists to compare"
            )
            alt = extras.get("common_kd", {}).get(example)
            if other == "pid2" and alt is not None and not alt["result"]["diverged"]:
                held = _better(ours_f, alt["result"])
                claim["with_extra"] = {
                    "change": f"PID 2 with kd0 = {alt['kd0']:g} in pitch and yaw (extra, from "
                    "the previous defaults)",
                    "result": alt["result"],
                    "status": "held" if held else "not held",
                }
        else:
            claim["ours"] = "held" if _better(ours_f, ours_o) else "not held"
        claims.append(claim)
    return claims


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
    # The smallest kd0 (pitch and yaw together) on the grid that converges in both examples.
    common = [
        kd
        for kd in KD_GRID
        if all(not study.results[("kd_sweep", ex, "pitch_yaw", kd)]["diverged"] for ex in EXAMPLES)
    ]
    common_kd = {}
    if common:
        kd = min(common)
        common_kd = {
            ex: {"kd0": kd, "result": study.results[("kd_sweep", ex, "pitch_yaw", kd)]}
            for ex in EXAMPLES
        }
    substeps = {ex: study.results.get(("substeps", ex)) for ex in EXAMPLES}
    attribution = {
        ex: {name: study.results[("attribution", ex, name)] for name in ATTRIBUTION}
        for ex in EXAMPLES
    }
    return {
        "kd_grid": list(KD_GRID),
        "sweeps": sweeps,
        "smallest_converging_kd0": smallest,
        "common_kd": common_kd,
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


def build_tables(study: Study, total_time: float | None = None) -> dict:
    """The content of ``tables.json``."""
    extras = pid2_extras(study)
    ellipse_fuzzy = study.trajectories[("paper", "ellipse", "fuzzy")]
    steady = steady_state(ellipse_fuzzy)
    steady["paper"] = dict(PAPER_STEADY_STATE)
    steady["agrees_to_printed_digits"] = {
        k: None if p is None else bool(round(steady["mean"][k], _decimals(p)) == float(p))
        for k, p in PAPER_STEADY_PRINTED.items()
    }
    steady["units"] = STEADY_UNITS
    steady["settled"] = not study.quick
    pid2_runs = {ex: study.results[("paper", ex, "pid2")] for ex in EXAMPLES}
    fluctuation = {
        ex: {
            c: disturbance_fluctuation(study.trajectories[("paper", ex, c)], study.windows[ex])
            for c in CONTROLLERS
        }
        for ex in EXAMPLES
    }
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
        "steady_state": steady,
        "claims": ordering_claims(study, extras),
        "fluctuation": fluctuation,
        "qualitative_claims": qualitative_claims(fluctuation),
        "backstepping": backstepping_evidence(study),
        "pid2": {"default_runs": pid2_runs, **extras},
        "sensitivity": sensitivity(study),
        "figures": list(FIGURE_FILES),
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


# ----------------------------------------------------------------------------- figures


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, out: outputs.RunOutputs | pathlib.Path, name: str) -> pathlib.Path:
    """Figure ``name`` as PNG, atomically: staged in the run ``out``, or into the folder
    ``out``."""
    if isinstance(out, outputs.RunOutputs):
        return out.save_figure(fig, name, FIGURE_DPI)
    return outputs.save_figure(fig, pathlib.Path(out) / name, FIGURE_DPI)


VARIABLE_NAMES = ("e", "ec", "Δkp", "Δki", "Δkd")
# One compiled call per fuzzy system for each figure, not one eager dispatch per operation.
_membership = jax.jit(fuzzy.membership, static_argnums=0)
_infer = jax.jit(fuzzy.infer)


def membership_figure(name: str):
    """Fig. 5: the sets of e, ec (inputs) and Δkp, Δki, Δkd (outputs) of one fuzzy system."""
    family, n_sets = FUZZY_VARIANTS[name]
    system = fuzzy.paper_system(family, n_sets)
    labels = fuzzy.LABELS_7 if n_sets == 7 else fuzzy.LABELS_5
    universes = np.concatenate(
        [np.asarray(system.input_universe), np.asarray(system.output_universe)]
    )
    centres = np.concatenate([np.asarray(system.input_centres), np.asarray(system.output_centres)])
    widths = (
        None
        if system.input_widths is None
        else np.concatenate([np.asarray(system.input_widths), np.asarray(system.output_widths)])
    )
    xs = universes[:, :1] + (universes[:, 1:] - universes[:, :1]) * np.linspace(0.0, 1.0, 601)
    grades = np.asarray(
        _membership(
            family,
            jnp.asarray(centres[:, None, :]),
            None if widths is None else jnp.asarray(widths[:, None, :]),
            jnp.asarray(xs),
        )
    )  # (5, 601, n)
    fig = _figure(11.0, 6.0)
    axes = fig.subplots(2, 3).ravel()
    for v, ax in enumerate(axes[:5]):
        lo, hi = universes[v]
        x, mu = xs[v], grades[v]
        for j, label in enumerate(labels):
            ax.plot(x, mu[:, j], lw=1.3, label=label)
        ax.set_xlim(lo, hi)
        ax.set_ylim(0, 1.05)
        kind = "input" if v < 2 else "output"
        ax.set_title(f"{VARIABLE_NAMES[v]} ({kind})", fontsize="medium")
        ax.set_xlabel(VARIABLE_NAMES[v])
        ax.set_ylabel("membership")
        ax.grid(True, lw=0.4, alpha=0.5)
    handles, leg = axes[0].get_legend_handles_labels()
    axes[5].axis("off")
    axes[5].legend(handles, leg, loc="center", title="fuzzy sets", ncols=2)
    note = "" if name == "7-TMF" else "  (widths/table unprinted: our choice)"
    fig.suptitle(
        f"{FIGURE_CAPTIONS[_fig05(name)].split(':')[0]}: membership functions, "
        f"{name.replace('-', '-valued ')}{note}"
    )
    return fig


def _fig05(name: str) -> str:
    return f"fig05_membership_{name.replace('-', '').lower()}.png"


def _fig06(name: str) -> str:
    return f"fig06_surface_{name.replace('-', '').lower()}.png"


def surface_figure(name: str, points: int = 31):
    """Fig. 6: Δkp, Δki, Δkd over (e, ec), computed with ``fuzzy.infer``."""
    family, n_sets = FUZZY_VARIANTS[name]
    system = fuzzy.paper_system(family, n_sets)
    (e_lo, e_hi), (ec_lo, ec_hi) = np.asarray(system.input_universe)
    E, EC = np.meshgrid(np.linspace(e_lo, e_hi, points), np.linspace(ec_lo, ec_hi, points))
    out = np.asarray(_infer(system, jnp.asarray(E), jnp.asarray(EC)))
    fig = _figure(16.0, 5.2)
    for k, label in enumerate(VARIABLE_NAMES[2:]):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        ax.plot_surface(
            E, EC, out[..., k], cmap="viridis", lw=0.15, edgecolor="0.35", rstride=1, cstride=1
        )
        ax.set_xlabel("e")
        ax.set_ylabel("ec")
        ax.set_zlabel(label, labelpad=12)
        ax.set_box_aspect(None, zoom=0.8)
        ax.set_title(f"({'abc'[k]}) {label}")
        ax.view_init(elev=30, azim=-37.5)  # MATLAB's default 3D view
    fig.suptitle(
        f"Fig. 6: fuzzy control surface of the incremental gains, {name.replace('-', '-valued ')}"
    )
    return fig


@functools.partial(jax.jit, static_argnums=1)
def _reference_points(path, points: int, s_range):
    return jax.vmap(path)(jnp.linspace(s_range[0], s_range[1], points))


def _reference(study: Study, example: str, path) -> np.ndarray:
    """The reference path (1000 points) over the s range the runs reached, computed once."""
    s_all = np.concatenate(
        [np.asarray(study.trajectories[("paper", example, c)].s) for c in CONTROLLERS]
    )
    return np.asarray(_reference_points(path, 1000, jnp.asarray([s_all.min(), s_all.max()])))


def _runs(study: Study, example: str) -> list[tuple[str, Any]]:
    return [(LABELS[c], study.trajectories[("paper", example, c)]) for c in CONTROLLERS]


def _retitle(fig, title: str) -> None:
    """Replace a plots.* figure's title (suptitle, or the single axis' title)."""
    if fig.get_suptitle():
        fig.suptitle(title)
    else:
        fig.axes[0].set_title(title)


def _example_reference(study: Study, example: str):
    return build_scenario(example_config(example, "fuzzy", study.quick))


def _gain_figure(study: Study, example: str, channel: str, fig_name: str):
    scenario = _example_reference(study, example)
    windows = plots.disturbance_windows(scenario)
    fz = [(LABELS["fuzzy"], study.trajectories[("paper", example, "fuzzy")])]
    fig = plots.gain_channel(fz, channel, windows)
    c = plots.CHANNELS.index(channel)
    k0 = np.asarray(scenario.controller.gains.matrix())[c]
    for g, ax in enumerate(fig.axes[:3]):
        ax.axhline(k0[g], color="k", ls=":", lw=1.0)
        ax.annotate(
            f"initial gain {k0[g]:g}",
            (1.0, k0[g]),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            va="bottom",
            fontsize="small",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.0},
        )
    direction = {"u": "surge", "theta": "pitch", "psi": "yaw"}[channel]
    _retitle(
        fig,
        f"{FIGURE_CAPTIONS[fig_name].split(':')[0]}: fuzzy PID gains k = k0 + h·Δk, "
        f"{direction} direction ({example}, {study.durations[example]:g} s)",
    )
    return fig


def _mark_diverged(ax, xs, diverged, color, row: int = 0) -> None:
    """Diverged points: an x near the top of the axis (their value does not exist); ``row``
    stacks several series' markers so none hides another."""
    xs = [x for x, d in zip(xs, diverged, strict=True) if d]
    if xs:
        ax.plot(
            xs,
            [0.96 - 0.06 * row] * len(xs),
            "x",
            color=color,
            ms=7,
            mew=2,
            transform=ax.get_xaxis_transform(),
            clip_on=False,
        )


def model_error_figure(tables: dict):
    sweep = tables["sensitivity"]["model_error"]
    factors = sweep["factors"]
    fig = _figure(11.0, 7.0)
    axes = fig.subplots(2, 2, sharex=True)
    colors = {"pid2": "C1", "bs2": "C3", "fuzzy": "C4"}  # the colours the overlays give them
    for col, example in enumerate(EXAMPLES):
        for row, metric in enumerate(("mse", "mae")):
            ax = axes[row, col]
            for c in SWEPT_CONTROLLERS:
                rows = sweep[example][c]
                y = [np.nan if r[metric] is None else r[metric] for r in rows]
                ax.plot(
                    factors,
                    y,
                    "o-",
                    color=colors[c],
                    ms=4,
                    label=LABELS[c].replace(" 2", "") + " (scaled model)",
                )
                _mark_diverged(
                    ax,
                    factors,
                    [r["diverged"] for r in rows],
                    colors[c],
                    row=SWEPT_CONTROLLERS.index(c),
                )
            ax.axvline(1.0, color="0.5", ls="--", lw=0.8)
            if example == "tanh":
                ax.axvline(0.55, color="0.5", ls=":", lw=0.8)
            ax.margins(y=0.25)
            ax.grid(True, lw=0.4, alpha=0.5)
            ax.set_ylabel("MSE [m²]" if metric == "mse" else "MAE [m]")
            if row == 0:
                ax.set_title(
                    f"{EXAMPLE_TITLES[example]}, {tables['meta']['durations_s'][example]:g} s"
                )
            if row == 1:
                ax.set_xlabel("controller model = factor × nominal (every parameter)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles.append(Line2D([], [], color="k", marker="x", ls="none", ms=8, mew=2))
    labels.append("diverged (no value; drawn at the top)")
    handles.append(Line2D([], [], color="0.5", ls=":"))
    labels.append("case 1 (uniform 0.55)")
    fig.legend(
        handles, labels, loc="outside lower center", ncols=4, fontsize="small", frameon=False
    )
    fig.suptitle(
        "Sensitivity to model error: every parameter of the controller's model scaled "
        "(dashed: nominal)"
    )
    return fig


def variants_figure(tables: dict):
    variants = tables["sensitivity"]["fuzzy_variants"]
    fig = _figure(10.0, 4.2)
    axes = fig.subplots(1, 2)
    names = list(FUZZY_VARIANTS)
    width = 0.35
    for ax, metric in zip(axes, ("mse", "mae"), strict=True):
        for k, example in enumerate(EXAMPLES):
            vals = [variants[example][n][metric] for n in names]
            xs = np.arange(len(names)) + (k - 0.5) * width
            bars = ax.bar(
                xs, [0 if v is None else v for v in vals], width, label=EXAMPLE_TITLES[example]
            )
            for x, v, b in zip(xs, vals, bars, strict=True):
                ax.annotate(
                    "diverged" if v is None else f"{v:.3f}",
                    (x, b.get_height()),
                    ha="center",
                    va="bottom",
                    fontsize="small",
                )
        ax.set_xticks(np.arange(len(names)), names)
        ax.set_ylabel("MSE [m²]" if metric == "mse" else "MAE [m]")
        ax.grid(True, axis="y", lw=0.4, alpha=0.5)
        ax.margins(y=0.15)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="outside lower center", ncols=2, fontsize="small", frameon=False
    )
    fig.suptitle("Sensitivity (§3.4) on the closed loop: fuzzy PID with three fuzzy systems")
    return fig


def kd_sweep_figure(tables: dict):
    extras = tables["pid2"]
    fig = _figure(11.0, 4.2)
    axes = fig.subplots(1, 2)
    for ax, example in zip(axes, EXAMPLES, strict=True):
        for sweep, color in zip(KD_SWEEPS, ("C1", "C2"), strict=True):
            rows = extras["sweeps"][example][sweep]
            kd = [r["kd0"] for r in rows]
            ax.plot(
                kd,
                [np.nan if r["mse"] is None else r["mse"] for r in rows],
                "o-",
                color=color,
                ms=4,
                label=f"PID 2, {KD_SWEEPS[sweep]}",
            )
            _mark_diverged(
                ax, kd, [r["diverged"] for r in rows], color, row=list(KD_SWEEPS).index(sweep)
            )
        fz = tables["table7" if example == "tanh" else "table8"]["rows"]["fuzzy"]["ours"]["mse"]
        if fz is not None:
            ax.axhline(fz, color="C4", ls="--", lw=1.0, label="Fuzzy PID (reference defaults)")
        ax.set_xlabel("kd0 (previous default 1.0)")
        ax.set_ylabel("MSE [m²]")
        ax.set_title(f"{EXAMPLE_TITLES[example]}; x at the top: diverged")
        ax.margins(y=0.25)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(fontsize="small")
    fig.suptitle("Extra (not the paper's setting): PID 2 with larger derivative gains")
    return fig


def write_figures(study: Study, tables: dict, out: outputs.RunOutputs | pathlib.Path, log=_log,
                  stream=None) -> list[pathlib.Path]:
    """Every file of :data:`FIGURE_FILES` into ``out`` (a run's staged set, or a folder), with a
    progress line on ``stream`` (default stderr)."""
    makers: dict[str, Callable[[], Any]] = {}
    for name in FUZZY_VARIANTS:
        makers[_fig05(name)] = lambda name=name: membership_figure(name)
        makers[_fig06(name)] = lambda name=name: surface_figure(name)
    for example in EXAMPLES:
        scenario = _example_reference(study, example)
        windows = plots.disturbance_windows(scenario)
        runs = _runs(study, example)
        ref = _reference(study, example, scenario.path)
        ex = example
        prefix = {
            "tanh": {"path3d": 7, "pathxy": 8, "errors": 9, "control_inputs": 10, "speeds": 11},
            "ellipse": {"path3d": 15, "errors": 16, "speeds": 17, "control_inputs": 18},
        }[ex]
        kinds = {
            "path3d": lambda runs=runs, ref=ref: plots.path_3d(runs, ref),
            "pathxy": lambda runs=runs, ref=ref, ex=ex: _path_xy(runs, ref, ex),
            "errors": lambda runs=runs, w=windows: plots.errors(runs, w),
            "control_inputs": lambda runs=runs, w=windows: plots.control_inputs(runs, w),
            "speeds": lambda runs=runs, w=windows: plots.speeds(runs, w),
        }
        for kind, number in prefix.items():
            fname = f"fig{number:02d}_{ex}_{kind}.png"
            makers[fname] = lambda make=kinds[kind], fname=fname, ex=ex: _titled(
                make(), fname, study, ex
            )
        if ex == "tanh":
            for channel, (number, direction) in zip(
                plots.CHANNELS, ((12, "surge"), (13, "pitch"), (14, "yaw")), strict=True
            ):
                fname = f"fig{number}_tanh_gains_{direction}.png"
                makers[fname] = lambda ch=channel, fname=fname: _gain_figure(
                    study, "tanh", ch, fname
                )
        else:
            makers["extra_ellipse_pathxy.png"] = lambda make=kinds["pathxy"]: _titled(
                make(), "extra_ellipse_pathxy.png", study, "ellipse"
            )
            fz = [(LABELS["fuzzy"], study.trajectories[("paper", "ellipse", "fuzzy")])]
            makers["extra_ellipse_gains.png"] = lambda fz=fz, w=windows: _titled(
                plots.gains(fz, w), "extra_ellipse_gains.png", study, "ellipse"
            )
    makers["sensitivity_fuzzy_variants.png"] = lambda: variants_figure(tables)
    makers["sensitivity_model_error.png"] = lambda: model_error_figure(tables)
    makers["extra_pid2_kd_sweep.png"] = lambda: kd_sweep_figure(tables)
    missing = set(FIGURE_FILES) ^ set(makers)
    assert not missing, f"figure makers and FIGURE_FILES differ: {sorted(missing)}"

    start = time.perf_counter()
    bar = Progress(len(FIGURE_FILES), "reproduce: figures", "written", stream=stream)
    bar.update(0)
    paths = []
    for i, fname in enumerate(FIGURE_FILES, start=1):
        paths.append(_save(makers[fname](), out, fname))
        bar.update(i, fname)
    log(f"reproduce: {len(FIGURE_FILES)} figures in {time.perf_counter() - start:.1f} s")
    return paths


def _path_xy(runs, path, example: str):
    fig = plots.path_xy(runs, path)
    if example == "tanh":
        # 900 m along x against 50 m across: an equal aspect would flatten the path to a line.
        ax = fig.axes[0]
        ax.set_aspect("auto")
        ax.relim()
        ax.autoscale()
    return fig


def _titled(fig, fname: str, study: Study, example: str):
    caption = FIGURE_CAPTIONS[fname]
    suffix = f" ({study.durations[example]:g} s{', quick' if study.quick else ''})"
    _retitle(fig, caption + suffix)
    return fig


# ----------------------------------------------------------------------------- report


def _f(x, digits: int = 4) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _cell(result: dict, metric: str) -> str:
    if result["diverged"]:
        return f"**diverged** at t = {result['diverged_at_s']:.2f} s"
    return _f(result[metric])


def _pct(ratio) -> str:
    return "—" if ratio is None else f"{ratio:.2f} ({(ratio - 1) * 100:+.0f} %)"


def _table5_md(t5: dict) -> list[str]:
    lines = []
    cases = [f"case {i + 1}: e = {e:g}, ec = {ec:g}" for i, (e, ec) in enumerate(TABLE5_INPUTS)]
    outs = ("Δkp", "Δki", "Δkd")
    for name, v in t5["variants"].items():
        n_match = sum(sum(row) for row in v["match"])
        lines += [
            "",
            f"**{name}** — {n_match}/12 entries match the printed digits",
            "",
            "| inputs | output | paper | ours | ours, printed digits | match |",
            "|---|---|---|---|---|---|",
        ]
        for i, case in enumerate(cases):
            for k, out in enumerate(outs):
                d = v["decimals"][i][k]
                lines.append(
                    f"| {case} | {out} | {PAPER_TABLE5[name][i][k]} | {v['ours'][i][k]:.6g} | "
                    f"{v['ours'][i][k]:.{d}f} | {'yes' if v['match'][i][k] else '**no**'} |"
                )
    return lines


def _error_table_md(table: dict, number: int) -> list[str]:
    """The table's rows: previous defaults, ours (calibrated defaults), paper, ratio."""
    lines = [
        "| controller | MSE previous [m²] | MSE ours [m²] | MSE paper | ratio ours/paper | "
        "MAE previous [m] | MAE ours [m] | MAE paper | ratio ours/paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in table["rows"].values():
        ours, paper, ratio, prev = row["ours"], row["paper"], row["ratio"], row.get("previous")
        pm = "not reported" if paper is None else _f(paper["mse"])
        pa = "not reported" if paper is None else _f(paper["mae"])
        rm = "—" if ratio is None else _pct(ratio["mse"])
        ra = "—" if ratio is None else _pct(ratio["mae"])
        vm = "—" if prev is None else _cell(prev, "mse")
        va = "—" if prev is None else _cell(prev, "mae")
        lines.append(
            f"| {row['label']} | {vm} | {_cell(ours, 'mse')} | {pm} | {rm} | {va} | "
            f"{_cell(ours, 'mae')} | {pa} | {ra} |"
        )
    fit = table.get("fit_L", {})
    if fit.get("ours") is not None:
        prev = fit.get("previous")
        n = 2 * sum(r["paper"] is not None for r in table["rows"].values())
        lines += ["", f"Distance to the paper's {n} printed numbers, L = Σ (ln ours − ln paper)² "
                  f"(a diverged run's terms count {DIVERGED_TERM:g} each): **{fit['ours']:.3f}** "
                  "with the calibrated defaults"
                  + (f", {prev:.3f} with the previous ones." if prev is not None else ".")]
    return lines


def _sweep_md(first: str, values, columns: list[tuple[str, list[dict]]]) -> list[str]:
    """A sweep's table: a row per swept value, a column per (title, runs over the values),
    each cell "MSE / MAE" or the time the run diverged."""
    lines = ["| " + " | ".join([first, *(title for title, _ in columns)]) + " |",
             "|---|" + "---|" * len(columns)]
    for i, value in enumerate(values):
        cells = [
            f"diverged at {r['diverged_at_s']:.1f} s" if r["diverged"]
            else f"{r['mse']:.3f} / {r['mae']:.3f}"
            for r in (runs[i] for _, runs in columns)
        ]
        lines.append(f"| {value:g} | " + " | ".join(cells) + " |")
    return lines


def _held_for(claim: dict) -> str:
    """The suffix naming the measures that a claim not held overall does hold for, if any."""
    held = [FLUCTUATION_MEASURES[m][0] for m, v in claim["per_measure"].items() if v["held"]]
    return f" (held for {', '.join(held)} only)" if held and claim["status"] != "held" else ""


def _claims_md(claims: list[dict]) -> list[str]:
    lines = [
        "| example | claim | paper's numbers | ours | our numbers (fuzzy vs other, MSE / MAE) |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        f, o = c["ours_fuzzy"], c["ours_other"]
        nums = f"{_cell(f, 'mse')} / {_cell(f, 'mae')} vs {_cell(o, 'mse')} / {_cell(o, 'mae')}"
        ours = f"**{c['ours']}**"
        if "note" in c:
            ours += f": {c['note']}"
        if "with_extra" in c:
            w = c["with_extra"]
            ours += (
                f". Extra: {w['change']}: MSE/MAE {_f(w['result']['mse'])} / "
                f"{_f(w['result']['mae'])}"
                f" → claim **{w['status']}** under that change"
            )
        lines.append(f"| {c['example']} | {c['claim']} | {c['paper']} | {ours} | {nums} |")
    return lines


def write_report(tables: dict, out: pathlib.Path) -> pathlib.Path:
    """``REPORT.md`` from the numbers in ``tables`` (the content of ``tables.json``)."""
    meta = tables["meta"]
    quick = meta["mode"] == "quick"
    t7, t8 = tables["table7"], tables["table8"]
    ss = tables["steady_state"]
    p2 = tables["pid2"]
    t5 = tables["table5"]["variants"]
    L: list[str] = []
    L += ["# Reproduction of Xiang, Yu & Zhang (2017): robust fuzzy 3D path following", ""]
    L += [
        f"Generated by `jaxauv reproduce{' --quick' if quick else ''}` — every number and figure "
        "below is computed by this repository; the paper's values are the printed ones "
        "(Tables 5, 7, 8 and the text of §4.2), compared beside ours.",
        "",
    ]
    if quick:
        L += [
            f"> **Quick mode**: {meta['durations_s']['tanh']:g} s horizons with the disturbance on "
            f"{QUICK_WINDOW[0]:g}–{QUICK_WINDOW[1]:g} s. These are smoke-test numbers, **not "
            "comparable "
            "with the paper's**; run without `--quick` for the real study.",
            "",
        ]
    total = meta.get("total_time_s")
    L += [
        f"Mode: {meta['mode']}; durations: tanh {meta['durations_s']['tanh']:g} s, ellipse "
        f"{meta['durations_s']['ellipse']:g} s; T = {meta['control_period_s']:g} s; JAX "
        f"{meta['jax_version']}" + (f"; total time {total:.0f} s." if total is not None else "."),
        "",
    ]

    # ---------------------------------------------------------------- summary
    all7 = all(all(row) for row in t5["7-TMF"]["match"])
    L += ["## Summary", ""]
    L += [
        "- **Table 5 (7-valued TMF)**: "
        f"{'all 12 entries match' if all7 else 'NOT all entries match'} "
        "the printed digits. The paper's 7-GMF and 5-TMF columns cannot be reproduced from what "
        "it prints "
        "(no Gaussian widths, no 5×5 rule table); ours use documented choices."
    ]
    for ex, table, number in (("tanh", t7, 7), ("ellipse", t8, 8)):
        rows = [
            r
            for r in table["rows"].values()
            if r["ratio"] is not None and r["ratio"]["mse"] is not None
        ]
        if rows:
            rm = [r["ratio"]["mse"] for r in rows]
            ra = [r["ratio"]["mae"] for r in rows]
            L.append(
                f"- **Table {number}** ({ex}): for the {len(rows)} controllers that both we and "
                "the paper "
                f"report with a number, our MSE is {min(rm):.2f}–{max(rm):.2f} × the paper's and "
                "our MAE "
                f"{min(ra):.2f}–{max(ra):.2f} ×."
            )
    L += _fit_summary(t7, t8)
    for ex in EXAMPLES:
        r = p2["default_runs"][ex]
        if r["diverged"]:
            L.append(
                f"- **PID 2 diverges** in the {ex} example with the default gains (θ reaches "
                "the "
                f"1.5 rad limit at t = {r['diverged_at_s']:.2f} s); the paper reports it "
                "converging "
                f"(MSE {PAPER_TABLES[ex][1]['pid2'][0]}). No MSE exists for it, so the paper's "
                "claims "
                "about PID 2 cannot be tested as printed."
            )
    held = [c for c in tables["claims"] if c["ours"] == "held"]
    not_held = [c for c in tables["claims"] if c["ours"] == "not held"]
    untestable = [c for c in tables["claims"] if c["ours"] == "not testable"]
    L.append(
        f"- **Ordering claims** (fuzzy PID better than …, lower MSE and MAE): {len(held)} held, "
        f"{len(not_held)} not held, {len(untestable)} not testable as printed because PID 2 "
        "diverges"
        + (
            " (held in both examples when PID 2's kd0 is raised, a labelled extra)."
            if untestable
            and all(c.get("with_extra", {}).get("status") == "held" for c in untestable)
            else "."
        )
    )
    q = tables["qualitative_claims"]
    L.append(
        '- **"Smoother under disturbance"** (§4.1, §4.2, our measure of it): '
        + "; ".join(f"{c['example']}, {c['short']}: **{c['status']}**" + _held_for(c) for c in q)
        + "."
    )
    tf, tp = tables["fluctuation"]["tanh"]["fuzzy"], tables["fluctuation"]["tanh"]["pid1"]
    if tf is not None and tp is not None and tf["tau_q"] > 2 * tp["tau_q"]:
        L.append(
            f"  In the tanh disturbance window our fuzzy PID oscillates in pitch (std of τq "
            f"{tf['tau_q']:.0f} N m against PID 1's {tp['tau_q']:.0f}; see Figs. 9–13), which "
            "the paper's description of its Figs. 9–10 does not show."
        )
    if not quick:
        m = ss["mean"]
        L.append(
            f"- **Ellipse steady state** (mean over t ∈ [{ss['window_s'][0]:g}, "
            f"{ss['window_s'][1]:g}) s): "
            f"v = {m['v']:.3f} m/s, r = {m['r']:.4f} rad/s, τr = {m['tau_r']:.0f} N m, U = "
            f"{m['U']:.3f} m/s "
            "against the paper's −0.52, 0.03, −1007, 2.0."
        )
    me = tables["sensitivity"]["model_error"]
    conv = {
        ex: {c: sum(not r["diverged"] for r in me[ex][c]) for c in SWEPT_CONTROLLERS}
        for ex in EXAMPLES
    }
    L.append(
        "- **Model-error sweep** (controller model = factor × nominal, factor 0.4–1.6, "
        f"{len(me['factors'])} points): converging runs — "
        + "; ".join(
            f"{ex}: " + ", ".join(f"{LABELS[c]} {conv[ex][c]}" for c in SWEPT_CONTROLLERS)
            for ex in EXAMPLES
        )
        + "."
    )
    L.append("")

    # ---------------------------------------------------------------- Table 5
    L += [
        "## Table 5: fuzzy increments at the paper's four inputs",
        "",
        "Computed with `fuzzy.infer(fuzzy.paper_system(family, n_sets), e, ec)` (Mamdani, min "
        "implication, max aggregation, discrete centroid over 101 points). The universes are "
        "the reconstructed ones of the model page, docs/model.md (e ∈ [−0.3, 0.3], "
        "ec ∈ [−1.5, 1.5], Δkp ∈ [0, 3], Δki ∈ [−0.005, 0.005], "
        'Δkd ∈ [−1, 4]). "match" = ours rounded to the printed digits equals the printed value.',
        "",
        "The paper's **7-valued GMF** and **5-valued TMF** columns cannot be reproduced from "
        "what it "
        "prints: it gives neither the Gaussian widths nor the 5×5 rule table. Our choices "
        "(`fuzzy.paper_system`): 7-GMF has the same centres with σ = spacing / (2√(2 ln 2)), so "
        "neighbouring sets cross at grade 0.5 as the triangles do; 5-TMF keeps rows and columns "
        "NB, NS, ZE, PS, PB of the 7×7 tables, with each 7-level consequent k ∈ {−3…3} mapped to "
        "round(2k/3). The variants' rows are shown for completeness; agreement there would be "
        "coincidence, disagreement is expected. Two hints that the paper's variant columns come "
        "from "
        "systems differing in more than the set shape: with the printed Δki rule table and "
        "universes "
        "symmetric about zero, Δki is odd under (e, ec) → (−e, −ec) (the paper's own 7-TMF column "
        "shows it: cases 1 and 3, 2 and 4 are opposite), yet its 7-GMF Δki is positive at all four "
        "inputs; and its 5-TMF case-4 Δki (−0.00118) equals case 2's where oddness gives +0.00118 "
        "(ours), likely a sign slip.",
    ]
    L += _table5_md(tables["table5"])
    L.append("")

    # ---------------------------------------------------------------- Tables 7, 8
    for table, number, ex in ((t7, 7, "tanh"), (t8, 8, "ellipse")):
        caption = "straight line" if number == 7 else "helix"
        L += [
            f"## Table {number}: {EXAMPLE_TITLES[ex]}, MSE and MAE",
            "",
            f"{table['duration_s']:g} s, inaccurate model = {table['inaccurate_model']}, "
            "disturbance on "
            f"{table['disturbance_window_s'][0]:g}–{table['disturbance_window_s'][1]:g} s. "
            "MSE = mean over samples of xe² + ye² + ze², MAE = mean of ‖ε‖ (reconstructed; "
            "docs/model.md). "
            f'(The paper captions Table {number} "{caption} following"; its content is the '
            f"{ex} example.)",
            "",
        ]
        L += _error_table_md(table, number)
        L.append("")

    # ---------------------------------------------------------------- claims, calibration
    L += ["## Every claim of the paper", ""]
    L += _paper_claims_md(paper_claims(tables, robustness_results(out)))
    L.append("")
    calibrations, screened = calibration_results(out)
    L += _calibration_md(calibrations)
    L += _backstepping_md(tables["backstepping"], screened)

    # ---------------------------------------------------------------- steady state
    m, sd, paper = ss["mean"], ss["std"], ss["paper"]
    L += [
        "## Ellipse steady state (§4.2)",
        "",
        "Fuzzy PID on the ellipse, mean (and standard deviation) over the last "
        f"{STEADY_WINDOW:g} s of the "
        f"run, t ∈ [{ss['window_s'][0]:g}, {ss['window_s'][1]:g}) s."
        + (
            " **Quick mode: the run is too short to have settled; not comparable.**"
            if quick
            else ""
        ),
        "",
        "| quantity | ours (mean ± std) | paper (§4.2 text) | difference | ours rounded to the "
        "printed digits equals the paper's |",
        "|---|---|---|---|---|",
    ]
    for k in ("u", "v", "r", "tau_r", "U"):
        name = {"tau_r": "τr"}.get(k, k)
        p = paper[k]
        diff = (
            "—"
            if p is None
            else f"{m[k] - p:+.3g} {STEADY_UNITS[k]} ({(m[k] - p) / abs(p) * 100:+.1f} %)"
        )
        ptxt = "u < U (no number printed)" if p is None else PAPER_STEADY_PRINTED[k]
        agree = ss["agrees_to_printed_digits"][k]
        atxt = "—" if agree is None else ("yes" if agree else "**no**")
        if k == "u":
            atxt = "yes (u < U)" if m["u"] < m["U"] else "**no** (u ≥ U)"
        L.append(
            f"| {name} [{STEADY_UNITS[k]}] | {m[k]:.4g} ± {sd[k]:.2g} | {ptxt} | {diff} | {atxt} |"
        )
    L.append("")

    # ---------------------------------------------------------------- claims
    L += [
        "## The paper's ordering claims",
        "",
        'A claim "fuzzy PID better than X" is **held** when our fuzzy PID has both the lower MSE '
        "and the lower MAE, **not held** otherwise, **not testable** when X has no MSE/MAE "
        "because it diverges. The paper's column tests the claim on its own printed Tables 7/8.",
        "",
    ]
    L += _claims_md(tables["claims"])
    L.append("")
    for ex, table in (("tanh", t7), ("ellipse", t8)):
        f, p1 = table["rows"]["fuzzy"], table["rows"]["pid1"]
        if not f["ours"]["diverged"] and not p1["ours"]["diverged"]:
            ours_ratio = f["ours"]["mse"] / p1["ours"]["mse"]
            paper_ratio = f["paper"]["mse"] / p1["paper"]["mse"]
            L.append(
                f"- {EXAMPLE_TITLES[ex]}: fuzzy PID (inaccurate model) / PID 1 (nominal model) "
                "MSE = "
                f'{ours_ratio:.2f} ours, {paper_ratio:.2f} paper (the paper calls them "similar").'
            )
    L.append("")

    # ---------------------------------------------------------------- smoothness
    fl = tables["fluctuation"]
    L += [
        '### "Smoother" under disturbance (§4.1, §4.2)',
        "",
        "The paper's qualitative claims, measured while the disturbance acts (our measure, the "
        "paper "
        "defines none): error fluctuation = RMS of ε − mean(ε) over the window [m]; standard "
        "deviations of U [m/s], τu [N], τq and τr [N m]. Diverged runs have none.",
        "",
    ]
    for ex in EXAMPLES:
        w = study_window = tables["meta"]["disturbance_windows_s"][ex]
        L += [
            f"{EXAMPLE_TITLES[ex]}, t ∈ [{w[0]:g}, {w[1]:g}] s:",
            "",
            "| controller | "
            + " | ".join(f"{v[0]} [{v[1]}]" for v in FLUCTUATION_MEASURES.values())
            + " |",
            "|---|" + "---|" * len(FLUCTUATION_MEASURES),
        ]
        for c in CONTROLLERS:
            v = fl[ex][c]
            cells = (
                ["diverged"] * len(FLUCTUATION_MEASURES)
                if v is None
                else [f"{v[m]:.3g}" for m in FLUCTUATION_MEASURES]
            )
            L.append(f"| {LABELS[c]} | " + " | ".join(cells) + " |")
        L.append("")
        del study_window
    L += ["| example | claim | ours | per measure (fuzzy PID vs the others) |", "|---|---|---|---|"]
    for c in tables["qualitative_claims"]:
        parts = []
        for m, v in c["per_measure"].items():
            others = ", ".join(f"{LABELS[o]} {x:.3g}" for o, x in v["others"].items())
            fz = "—" if v["fuzzy"] is None else f"{v['fuzzy']:.3g}"
            parts.append(
                f"{FLUCTUATION_MEASURES[m][0]}: {'held' if v['held'] else '**not held**'} "
                f"(fuzzy {fz}; {others})"
            )
        why = "; ".join(parts)
        if c["left_out_diverged"]:
            why += "; left out (diverged): " + ", ".join(LABELS[o] for o in c["left_out_diverged"])
        L.append(f"| {c['example']} | {c['claim']} | **{c['status']}** | {why} |")
    L.append("")

    # ---------------------------------------------------------------- PID 2
    any_diverged = any(p2["default_runs"][ex]["diverged"] for ex in EXAMPLES)
    L += ["## PID 2 diverges with the default gains" if any_diverged else
          "## PID 2: converging with the calibrated gains, diverging with the previous ones", ""]
    for ex in EXAMPLES:
        r = p2["default_runs"][ex]
        s4 = p2["substeps_check"][ex]
        if r["diverged"]:
            line = (
                f"- {EXAMPLE_TITLES[ex]} ({INACCURATE_MODEL[ex]} model): PID 2 **diverges** at "
                f"t = {r['diverged_at_s']:.2f} s: the pitch angle reaches the 1.5 rad validity "
                "limit "
                f"of the simulation (last valid θ = {r['last_valid_theta']:.3f} rad)."
            )
            if s4 is not None:
                line += f" With {p2['substeps_check']['substeps']} RK4 substeps per sample it " + (
                    f"diverges at t = {s4['diverged_at_s']:.2f} s too, so the instability is the "
                    "sampled closed loop's, not the integrator's."
                    if s4["diverged"]
                    else "does NOT diverge: an integrator effect."
                )
            L.append(line)
        else:
            L.append(f"- {EXAMPLE_TITLES[ex]}: PID 2 converges (MSE {_f(r['mse'])}).")
    L += [
        "",
        "Which model errors cause it: PID 2 rerun with some parameters of its inaccurate model "
        "put back to nominal (the others stay at the case's values):",
        "",
        "| parameters made nominal | "
        + " | ".join(f"{ex} ({INACCURATE_MODEL[ex]})" for ex in EXAMPLES)
        + " |",
        "|---|" + "---|" * len(EXAMPLES),
    ]
    for name in ATTRIBUTION:
        cells = [
            _cell(p2["attribution"][ex][name], "mse")
            + ("" if p2["attribution"][ex][name]["diverged"] else " (MSE)")
            for ex in EXAMPLES
        ]
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    L += [
        "",
        "In the feedback-linearising law the PID output is multiplied by the model's m̃55 "
        "(pitch) and "
        "m̃66 (yaw), so with m̃55 = 0.55 m55 (both cases) and m̃66 = 0.55 m66 (case 1) the loop "
        "runs at "
        "about half the intended gain, while the coupling terms it should cancel, e.g. the Munk "
        "moment "
        "(m33 − m11) u w, are cancelled only in part. The fuzzy PID's scheduled gains (kp ≈ 1 + "
        "Δkp, "
        "Δkp ∈ [0, 3]; kd ≈ 1 + Δkd, Δkd ∈ [−1, 4]) are larger and keep the same loop stable. "
        + ("The paper prints no gains, so this is a consequence of the chosen defaults "
           "(kp0 = kd0 = 1), not evidence about the paper's own PID 2; but with them, the claims "
           "that involve PID 2 cannot be tested as printed." if any_diverged else
           "This is why PID 2 diverged in both examples with the previous defaults (the "
           "chosen kp0 = kd0 = 1, the tables' previous column); the calibrated gains are "
           "larger in pitch and yaw and keep the loop stable."),
        "",
        "**Extra (clearly not the paper's setting, and not replacing the numbers above):** PID 2 "
        "with "
        "larger derivative gains, all else at the defaults. MSE [m²] / MAE [m]:",
        "",
    ]
    L += _sweep_md("kd0", p2["kd_grid"], [
        (f"{ex}, {KD_SWEEPS[s]}", p2["sweeps"][ex][s]) for ex in EXAMPLES for s in KD_SWEEPS
    ])
    L.append("")
    for ex in EXAMPLES:
        sm = p2["smallest_converging_kd0"][ex]
        parts = [
            f"{KD_SWEEPS[s]}: "
            + (f"{sm[s]:g}" if sm[s] is not None else f"none up to {max(KD_GRID):g}")
            for s in KD_SWEEPS
        ]
        L.append(
            f"- {EXAMPLE_TITLES[ex]}: smallest kd0 on the grid for which PID 2 converges — "
            + "; ".join(parts)
            + "."
        )
    if p2["common_kd"]:
        kd = p2["common_kd"]["tanh"]["kd0"]
        L.append(
            f"- kd0 = {kd:g} in pitch and yaw is the smallest on the grid that converges in both "
            "examples; the claims table uses it for the labelled extra comparison."
        )
    L.append("")

    # ---------------------------------------------------------------- differences
    L += ["## Where our numbers differ, and why", ""]
    for table, number in ((t7, 7), (t8, 8)):
        for row in table["rows"].values():
            if row["paper"] is None or row["ours"]["diverged"]:
                continue
            rm, ra = row["ratio"]["mse"], row["ratio"]["mae"]
            L.append(
                f"- Table {number}, {row['label']}: MSE {(rm - 1) * 100:+.0f} %, MAE "
                f"{(ra - 1) * 100:+.0f} % "
                "relative to the paper."
            )
    L += [
        "",
        "Likely causes, none of which the paper prints: the sampling period T (here 0.05 s), "
        "the initial "
        "PID gains kp0, ki0, kd0, the LOS look-ahead distances Δy, Δz and gains kx, ky, kz, the "
        "backstepping gains and virtual controls (reconstructed), the fuzzy universes "
        "(reconstructed) and the per-channel output scales of the fuzzy increments "
        "(chosen: surge 0.05), ec(0) = 0 and the command derivatives' backward differences "
        "(chosen), the run durations (chosen: 450 s, 200 s) and s(0) = 0, and the metric "
        "definitions (reconstructed); the model page (docs/model.md) gives each with its reason.",
    ]
    shares = [
        r["ours"]["transient_share"]
        for t in (t7, t8)
        for r in t["rows"].values()
        if r["ours"]["transient_share"] is not None
    ]
    if shares:
        L[-1] += (
            f" The first {TRANSIENT:g} s (the approach from the initial offset) carry "
            f"{min(shares) * 100:.0f}–{max(shares) * 100:.0f} % of our runs' Σ‖ε‖², so MSE mostly "
            "measures the initial approach, which the unprinted gains shape most; MAE weighs "
            "the long disturbed phase more."
        )
    L.append("")

    # ---------------------------------------------------------------- sensitivity
    sens = tables["sensitivity"]
    L += [
        "## Sensitivity analysis (§3.4) on the closed loop",
        "",
        "The paper's §3.4 compares the three fuzzy systems at four input points (Table 5). Here "
        "the whole closed loop runs with each (the reference gains and scales, the example's "
        "inaccurate model, disturbance on). MSE [m²] / MAE [m]:",
        "",
        "| fuzzy system | " + " | ".join(EXAMPLE_TITLES[ex] for ex in EXAMPLES) + " |",
        "|---|" + "---|" * len(EXAMPLES),
    ]
    for name in FUZZY_VARIANTS:
        cells = [
            f"{_cell(sens['fuzzy_variants'][ex][name], 'mse')} / "
            f"{_cell(sens['fuzzy_variants'][ex][name], 'mae')}"
            for ex in EXAMPLES
        ]
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    L += [
        "",
        "**Model error.** Every one of the twelve parameters in the controller's model (m̃, d̃, W̃, "
        "G̃ML) scaled by one factor (the plant stays nominal; factor 1 is the nominal model, so "
        "PID 2 "
        "there equals PID 1; case 1 is the uniform factor 0.55). MSE [m²] / MAE [m]:",
        "",
    ]
    me = sens["model_error"]
    L += _sweep_md("factor", me["factors"], [
        (f"{ex}: {LABELS[c]}", me[ex][c]) for ex in EXAMPLES for c in SWEPT_CONTROLLERS
    ])
    L.append("")
    for ex in EXAMPLES:
        parts = []
        for c in SWEPT_CONTROLLERS:
            ok = [r["factor"] for r in me[ex][c] if not r["diverged"]]
            parts.append(
                f"{LABELS[c]} converges for "
                + (
                    f"{len(ok)}/{len(me['factors'])} factors ({min(ok):g}–{max(ok):g})"
                    if ok
                    else "no factor"
                )
            )
        L.append(f"- {EXAMPLE_TITLES[ex]}: " + "; ".join(parts) + ".")
        best = {}
        for i, f in enumerate(me["factors"]):
            rows = {c: me[ex][c][i] for c in SWEPT_CONTROLLERS}
            if all(not r["diverged"] for r in rows.values()):
                winner = min(rows, key=lambda c: rows[c]["mse"])
                best.setdefault(winner, []).append(f"{f:g}")
        if best:
            L.append(
                "  Lowest MSE where all three converge: "
                + "; ".join(f"{LABELS[c]} at factors {', '.join(fs)}" for c, fs in best.items())
                + "."
            )
    L.append("")

    # ---------------------------------------------------------------- figures
    L += ["## Figures", ""]
    for fname, caption in FIGURE_CAPTIONS.items():
        L.append(f"- [`{fname}`]({fname}): {caption}")
    L += [
        "",
        "Time series shade the disturbance window in grey; a diverged run is drawn up to its last "
        "valid sample and ends in an x. Figs. 15–18 overlay all five controllers (the paper "
        "shows four).",
        "",
    ]

    # ---------------------------------------------------------------- timings
    L += [
        "## Run times",
        "",
        "| example | batch | runs | seconds (compile + run) |",
        "|---|---|---|---|",
    ]
    for b in meta["batches"]:
        L.append(f"| {b['example']} | {b['batch']} | {b['runs']} | {b['seconds']:.1f} |")
    if total is not None:
        L += ["", f"Total wall time of the command: {total:.1f} s."]
    L.append("")
    path = out / "REPORT.md"
    path.write_text("\n".join(L), encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- command


def run_files() -> tuple[str, ...]:
    """The files of one run of ``jaxauv reproduce``, as its manifest names them."""
    return ("REPORT.md", "tables.json", *FIGURE_FILES)


def _stage_report(run: outputs.RunOutputs, tables: dict, out: pathlib.Path) -> pathlib.Path:
    """``REPORT.md`` of ``tables``, staged in ``run``.

    ``write_report`` reads the studies committed beside the report (``out/robustness/``,
    ``out/calibration/``) from the folder it writes into, so every entry of ``out`` that is not
    a file of the run (nor hidden) is linked into the staging folder while it runs; the links
    are removed before the commit (a killed run's staging folder, links and all, is deleted by
    the next start)."""
    staging = run.path("REPORT.md").parent
    own = set(run_files()) | {outputs.MANIFEST}
    links = []
    try:
        for entry in sorted(out.iterdir()):
            if entry.name.startswith(".") or entry.name in own:
                continue
            link = staging / entry.name
            link.symlink_to(entry.resolve(), target_is_directory=entry.is_dir())
            links.append(link)
        return write_report(tables, staging)
    finally:
        for link in links:
            link.unlink(missing_ok=True)


def save_outputs(run: outputs.RunOutputs, study: Study, tables: dict, out: pathlib.Path,
                 start: float, log=_log) -> dict:
    """Stage the figures, ``tables.json`` and ``REPORT.md`` in ``run`` and commit them into
    ``out`` as one set; returns the manifest. ``start`` is the command's ``perf_counter`` at
    its start (for ``tables["meta"]["total_time_s"]``).

    Raises:
        OSError: a file could not be written; ``out`` keeps its earlier run.
    """
    write_figures(study, tables, run, log)
    tables["meta"]["total_time_s"] = time.perf_counter() - start
    check_finite(tables)
    run.write_text("tables.json", json.dumps(tables, indent=1) + "\n")
    _stage_report(run, tables, out)
    return run.commit()


def reproduce(out: pathlib.Path, quick: bool = False, log=_log) -> dict:
    """Run the study and write figures, ``tables.json`` and ``REPORT.md`` into ``out``, as one
    committed set (``jaxauv.outputs.RunOutputs``: a manifest naming the run, its settings and
    its files is moved in last; a run killed or failed before that leaves ``out`` as it was).
    Files and folders of ``out`` that no run of ``reproduce`` wrote (the robustness, tuning and
    calibration studies beside the report) are left alone.

    Raises:
        jaxauv_cli.CommandError: ``out`` cannot be written, holds another command's run, or is
            being written by another run (checked before the study runs).
        jaxauv_cli.OutputFailure: a file could not be written; ``out`` keeps its earlier run.
    """
    from jaxauv_cli import output_failure, start_outputs

    start = time.perf_counter()
    out = pathlib.Path(out)
    with start_outputs(out, COMMAND, {"quick": bool(quick)}) as run:
        study = run_study(quick, log)
        tables = build_tables(study)
        try:
            save_outputs(run, study, tables, out, start, log)
        except OSError as err:
            raise output_failure(err, out) from None
    return tables


def run_command(args: argparse.Namespace) -> int:
    """``jaxauv reproduce``: 0 on success; a bad output directory is a one-line error."""
    out = pathlib.Path(args.out)
    tables = reproduce(out, quick=args.quick)
    total = tables["meta"]["total_time_s"]
    _log(
        f"reproduce: total {total:.1f} s; wrote REPORT.md, tables.json, "
        f"{len(FIGURE_FILES)} figures and {outputs.MANIFEST} to {out}"
    )
    return 0


def register(subparsers) -> None:
    """Add the ``reproduce`` command to ``jaxauv``'s subparsers."""
    p = subparsers.add_parser(
        COMMAND,
        help="rerun the paper's study: every figure and table, beside the printed numbers",
        description="Run both examples of the paper with all five controllers, the sensitivity "
        "analysis and the PID 2 extras, and write REPORT.md, tables.json and the figures.",
    )
    p.add_argument(
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output directory (created; default {DEFAULT_OUT})",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke test: {QUICK_DURATION['tanh']:g} s horizons, disturbance on "
        f"{QUICK_WINDOW[0]:g}-{QUICK_WINDOW[1]:g} s (numbers not comparable with the paper)",
    )
    p.set_defaults(func=run_command)
