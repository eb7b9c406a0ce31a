"""The report's blocks: each function returns the Markdown of one placeholder of the template.

Every function takes the content of ``tables.json`` (or a part of it) and returns text, lines
joined by newlines without a trailing one; a function of a block that may be absent returns
None then, and its placeholder's line is left out (see :func:`reproduction.report.fill`).
Table headers that never change are in the template; a function gives the rows.
"""

from __future__ import annotations

import math

import numpy as np

from reproduction.paper import PAPER_STEADY_PRINTED, PAPER_TABLE5, PAPER_TABLES, STEADY_UNITS
from reproduction.study import (
    ATTRIBUTION,
    CONTROLLERS,
    EXAMPLE_TITLES,
    EXAMPLES,
    FLUCTUATION_MEASURES,
    FUZZY_VARIANTS,
    INACCURATE_MODEL,
    KD_GRID,
    KD_SWEEPS,
    LABELS,
    QUICK_WINDOW,
    SWEPT_CONTROLLERS,
    TRANSIENT,
)
from reproduction.tables import DIVERGED_TERM, paper_claims
from reproduction.text import cell, fixed, pct


def _join(lines) -> str:
    return "\n".join(lines)


def _sweep(first: str, values, columns: list[tuple[str, list[dict]]]) -> str:
    """A sweep's table: a row per swept value, a column per (title, runs over the values),
    each cell "MSE / MAE" or the time the run diverged."""
    lines = [
        "| " + " | ".join([first, *(title for title, _ in columns)]) + " |",
        "|---|" + "---|" * len(columns),
    ]
    for i, value in enumerate(values):
        cells = [
            f"diverged at {r['diverged_at_s']:.1f} s"
            if r["diverged"]
            else f"{r['mse']:.3f} / {r['mae']:.3f}"
            for r in (runs[i] for _, runs in columns)
        ]
        lines.append(f"| {value:g} | " + " | ".join(cells) + " |")
    return _join(lines)


# ----------------------------------------------------------------------------- the header


def quick_note(meta: dict) -> str | None:
    """The warning that a quick run's numbers are not the paper's; None for a full run."""
    if meta["mode"] != "quick":
        return None
    return (
        f"> **Quick mode**: {meta['durations_s']['tanh']:g} s horizons with the disturbance on "
        f"{QUICK_WINDOW[0]:g}–{QUICK_WINDOW[1]:g} s. These are smoke-test numbers, **not "
        "comparable with the paper's**; run without `--quick` for the real study."
    )


def run_line(meta: dict) -> str:
    """The run's mode, horizons, control period, JAX version and total time."""
    total = meta.get("total_time_s")
    return (
        f"Mode: {meta['mode']}; durations: tanh {meta['durations_s']['tanh']:g} s, ellipse "
        f"{meta['durations_s']['ellipse']:g} s; T = {meta['control_period_s']:g} s; JAX "
        f"{meta['jax_version']}" + (f"; total time {total:.0f} s." if total is not None else ".")
    )


# ----------------------------------------------------------------------------- the summary


def _held_for(claim: dict) -> str:
    """The suffix naming the measures that a claim not held overall does hold for, if any."""
    held = [FLUCTUATION_MEASURES[m][0] for m, v in claim["per_measure"].items() if v["held"]]
    return f" (held for {', '.join(held)} only)" if held and claim["status"] != "held" else ""


def _summary_error_tables(tables: dict) -> list[str]:
    lines = []
    for ex, number in (("tanh", 7), ("ellipse", 8)):
        rows = [
            r
            for r in tables[f"table{number}"]["rows"].values()
            if r["ratio"] is not None and r["ratio"]["mse"] is not None
        ]
        if rows:
            rm = [r["ratio"]["mse"] for r in rows]
            ra = [r["ratio"]["mae"] for r in rows]
            lines.append(
                f"- **Table {number}** ({ex}): for the {len(rows)} controllers that both we and "
                f"the paper report with a number, our MSE is {min(rm):.2f}–{max(rm):.2f} × the "
                f"paper's and our MAE {min(ra):.2f}–{max(ra):.2f} ×."
            )
    return lines


def _summary_fit(tables: dict) -> list[str]:
    """The summary's line on L over both tables, calibrated and previous defaults."""
    fits = [tables[t].get("fit_L", {}) for t in ("table7", "table8")]
    if any(f.get("ours") is None for f in fits):
        return []
    ours = sum(f["ours"] for f in fits)
    prev = None
    if not any(f.get("previous") is None for f in fits):
        prev = sum(f["previous"] for f in fits)
    end = "."
    if prev is not None:
        end = f' ({prev:.2f} with the previous defaults, `paper_config(..., defaults="previous")`).'
    return [
        f"- **Distance to the paper** over the 16 printed numbers of Tables 7 and 8: L = Σ "
        f"(ln ours − ln paper)² = **{ours:.3f}** with the calibrated defaults" + end
    ]


def _summary_pid2(tables: dict) -> list[str]:
    lines = []
    for ex in EXAMPLES:
        r = tables["pid2"]["default_runs"][ex]
        if r["diverged"]:
            lines.append(
                f"- **PID 2 diverges** in the {ex} example with the default gains (θ reaches the "
                f"1.5 rad limit at t = {r['diverged_at_s']:.2f} s); the paper reports it "
                f"converging (MSE {PAPER_TABLES[ex][1]['pid2'][0]}). No MSE exists for it, so the "
                "paper's claims about PID 2 cannot be tested as printed."
            )
    return lines


def _summary_claims(tables: dict) -> list[str]:
    """The summary's lines on the ordering and the "smoother" claims."""
    count = {s: [c for c in tables["claims"] if c["ours"] == s] for s in ("held", "not held")}
    untestable = [c for c in tables["claims"] if c["ours"] == "not testable"]
    extra_holds = untestable and all(
        c.get("with_extra", {}).get("status") == "held" for c in untestable
    )
    lines = [
        f"- **Ordering claims** (fuzzy PID better than …, lower MSE and MAE): "
        f"{len(count['held'])} held, {len(count['not held'])} not held, {len(untestable)} not "
        "testable as printed because PID 2 diverges"
        + (
            " (held in both examples when PID 2's kd0 is raised, a labelled extra)."
            if extra_holds
            else "."
        ),
        '- **"Smoother under disturbance"** (§4.1, §4.2, our measure of it): '
        + "; ".join(
            f"{c['example']}, {c['short']}: **{c['status']}**" + _held_for(c)
            for c in tables["qualitative_claims"]
        )
        + ".",
    ]
    tf, tp = tables["fluctuation"]["tanh"]["fuzzy"], tables["fluctuation"]["tanh"]["pid1"]
    if tf is not None and tp is not None and tf["tau_q"] > 2 * tp["tau_q"]:
        lines.append(
            f"  In the tanh disturbance window our fuzzy PID oscillates in pitch (std of τq "
            f"{tf['tau_q']:.0f} N m against PID 1's {tp['tau_q']:.0f}; see Figs. 9–13), which "
            "the paper's description of its Figs. 9–10 does not show."
        )
    return lines


def _summary_steady_and_sweep(tables: dict) -> list[str]:
    lines = []
    ss = tables["steady_state"]
    if tables["meta"]["mode"] != "quick":
        m = ss["mean"]
        lines.append(
            f"- **Ellipse steady state** (mean over t ∈ [{ss['window_s'][0]:g}, "
            f"{ss['window_s'][1]:g}) s): v = {m['v']:.3f} m/s, r = {m['r']:.4f} rad/s, "
            f"τr = {m['tau_r']:.0f} N m, U = {m['U']:.3f} m/s against the paper's −0.52, 0.03, "
            "−1007, 2.0."
        )
    me = tables["sensitivity"]["model_error"]
    conv = {
        ex: ", ".join(
            f"{LABELS[c]} {sum(not r['diverged'] for r in me[ex][c])}" for c in SWEPT_CONTROLLERS
        )
        for ex in EXAMPLES
    }
    lines.append(
        "- **Model-error sweep** (controller model = factor × nominal, factor 0.4–1.6, "
        f"{len(me['factors'])} points): converging runs — "
        + "; ".join(f"{ex}: {conv[ex]}" for ex in EXAMPLES)
        + "."
    )
    return lines


def summary(tables: dict) -> str:
    """The summary's bullets: every table and claim in a line."""
    all7 = all(all(row) for row in tables["table5"]["variants"]["7-TMF"]["match"])
    matched = "all 12 entries match" if all7 else "NOT all entries match"
    table5 = (
        f"- **Table 5 (7-valued TMF)**: {matched} the printed digits. The paper's 7-GMF and "
        "5-TMF columns cannot be reproduced from what it prints (no Gaussian widths, no 5×5 "
        "rule table); ours use documented choices."
    )
    return _join(
        [
            table5,
            *_summary_error_tables(tables),
            *_summary_fit(tables),
            *_summary_pid2(tables),
            *_summary_claims(tables),
            *_summary_steady_and_sweep(tables),
        ]
    )


# ----------------------------------------------------------------------------- Tables 5, 7, 8


def table5(t5: dict) -> str:
    """Per fuzzy system, how many entries match and a row per input and output."""
    cases = [f"case {i + 1}: e = {e:g}, ec = {ec:g}" for i, (e, ec) in enumerate(t5["inputs"])]
    blocks = []
    for name, v in t5["variants"].items():
        n_match = sum(sum(row) for row in v["match"])
        lines = [
            f"**{name}** — {n_match}/12 entries match the printed digits",
            "",
            "| inputs | output | paper | ours | ours, printed digits | match |",
            "|---|---|---|---|---|---|",
        ]
        for i, case in enumerate(cases):
            for k, out in enumerate(("Δkp", "Δki", "Δkd")):
                d, ours = v["decimals"][i][k], v["ours"][i][k]
                lines.append(
                    f"| {case} | {out} | {PAPER_TABLE5[name][i][k]} | {ours:.6g} | {ours:.{d}f} | "
                    f"{'yes' if v['match'][i][k] else '**no**'} |"
                )
        blocks.append(_join(lines))
    return "\n\n".join(blocks)


def error_setting(table: dict) -> str:
    """A Table 7/8's horizon, inaccurate model and disturbance window, as a sentence."""
    w = table["disturbance_window_s"]
    return (
        f"{table['duration_s']:g} s, inaccurate model = {table['inaccurate_model']}, "
        f"disturbance on {w[0]:g}–{w[1]:g} s."
    )


def error_table(table: dict) -> str:
    """A Table 7/8's rows (previous defaults, ours, paper, ratio), then its distance L."""
    lines = []
    for row in table["rows"].values():
        ours, paper, ratio, prev = row["ours"], row["paper"], row["ratio"], row.get("previous")
        pm = "not reported" if paper is None else fixed(paper["mse"])
        pa = "not reported" if paper is None else fixed(paper["mae"])
        rm = "—" if ratio is None else pct(ratio["mse"])
        ra = "—" if ratio is None else pct(ratio["mae"])
        vm = "—" if prev is None else cell(prev, "mse")
        va = "—" if prev is None else cell(prev, "mae")
        lines.append(
            f"| {row['label']} | {vm} | {cell(ours, 'mse')} | {pm} | {rm} | {va} | "
            f"{cell(ours, 'mae')} | {pa} | {ra} |"
        )
    fit = table.get("fit_L", {})
    if fit.get("ours") is not None:
        prev = fit.get("previous")
        n = 2 * sum(r["paper"] is not None for r in table["rows"].values())
        lines += [
            "",
            f"Distance to the paper's {n} printed numbers, L = Σ (ln ours − ln paper)² "
            f"(a diverged run's terms count {DIVERGED_TERM:g} each): **{fit['ours']:.3f}** "
            "with the calibrated defaults"
            + (f", {prev:.3f} with the previous ones." if prev is not None else "."),
        ]
    return _join(lines)


# ----------------------------------------------------------------------------- claims


def claims(tables: dict, robustness: dict) -> str:
    """The rows of "Every claim of the paper" (:func:`reproduction.tables.paper_claims`)."""
    return _join(
        f"| {c['claim']} | **{c['status']}** | {c['numbers']} |"
        for c in paper_claims(tables, robustness)
    )


def ordering_claims(tables: dict) -> str:
    """The rows of the ordering claims: the paper's verdict, ours and the numbers."""
    lines = []
    for c in tables["claims"]:
        f, o = c["ours_fuzzy"], c["ours_other"]
        nums = f"{cell(f, 'mse')} / {cell(f, 'mae')} vs {cell(o, 'mse')} / {cell(o, 'mae')}"
        ours = f"**{c['ours']}**"
        if "note" in c:
            ours += f": {c['note']}"
        if "with_extra" in c:
            w = c["with_extra"]
            ours += (
                f". Extra: {w['change']}: MSE/MAE {fixed(w['result']['mse'])} / "
                f"{fixed(w['result']['mae'])} → claim **{w['status']}** under that change"
            )
        lines.append(f"| {c['example']} | {c['claim']} | {c['paper']} | {ours} | {nums} |")
    return _join(lines)


def fuzzy_vs_pid1(tables: dict) -> str | None:
    """Per example, the fuzzy PID's MSE over PID 1's, ours and the paper's; None where
    either diverged in both examples."""
    lines = []
    for ex, name in (("tanh", "table7"), ("ellipse", "table8")):
        f, p1 = tables[name]["rows"]["fuzzy"], tables[name]["rows"]["pid1"]
        if not f["ours"]["diverged"] and not p1["ours"]["diverged"]:
            ours_ratio = f["ours"]["mse"] / p1["ours"]["mse"]
            paper_ratio = f["paper"]["mse"] / p1["paper"]["mse"]
            lines.append(
                f"- {EXAMPLE_TITLES[ex]}: fuzzy PID (inaccurate model) / PID 1 (nominal model) "
                f"MSE = {ours_ratio:.2f} ours, {paper_ratio:.2f} paper (the paper calls them "
                '"similar").'
            )
    return _join(lines) if lines else None


def fluctuation(tables: dict) -> str:
    """Per example, the fluctuation measures of every controller in the disturbance window."""
    blocks = []
    for ex in EXAMPLES:
        w = tables["meta"]["disturbance_windows_s"][ex]
        lines = [
            f"{EXAMPLE_TITLES[ex]}, t ∈ [{w[0]:g}, {w[1]:g}] s:",
            "",
            "| controller | "
            + " | ".join(f"{v[0]} [{v[1]}]" for v in FLUCTUATION_MEASURES.values())
            + " |",
            "|---|" + "---|" * len(FLUCTUATION_MEASURES),
        ]
        for c in CONTROLLERS:
            v = tables["fluctuation"][ex][c]
            cells = (
                ["diverged"] * len(FLUCTUATION_MEASURES)
                if v is None
                else [f"{v[m]:.3g}" for m in FLUCTUATION_MEASURES]
            )
            lines.append(f"| {LABELS[c]} | " + " | ".join(cells) + " |")
        blocks.append(_join(lines))
    return "\n\n".join(blocks)


def qualitative_claims(tables: dict) -> str:
    """The rows of the "smoother" claims, with every measure's verdict and numbers."""
    lines = []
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
        lines.append(f"| {c['example']} | {c['claim']} | **{c['status']}** | {why} |")
    return _join(lines)


# ----------------------------------------------------------------------------- calibration


def _log_distance(a: dict, b: dict) -> dict:
    """Per parameter, the largest |ln a − ln b| over its entries; and over all of them."""
    per = {
        k: float(np.max(np.abs(np.log(np.asarray(a[k], float)) - np.log(np.asarray(b[k], float)))))
        for k in a
        if k in b
    }
    return {"per_parameter": per, "max": max(per.values()) if per else None}


def _fit_stability(calibrations: dict) -> list[str]:
    """How far apart the first two calibrations of the same parameters are, entry by entry."""
    names = list(calibrations)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
             if set(calibrations[a]["parameters"]) == set(calibrations[b]["parameters"])]
    if not pairs:
        return []
    names = pairs[0]
    d = _log_distance(calibrations[names[0]]["parameters"], calibrations[names[1]]["parameters"])
    worst = max(d["per_parameter"], key=d["per_parameter"].get)
    return [
        "",
        f"**Stability of the fit**: {names[0]} and {names[1]} (two calibrations from different "
        f"seeds) differ by at most a factor {math.exp(d['max']):.2f} in any entry (largest in "
        f"{worst}); per parameter, max |ln a − ln b|: "
        + ", ".join(f"{k} {v:.2f}" for k, v in d["per_parameter"].items())
        + ".",
    ]


def calibration(calibrations: dict) -> str | None:
    """The calibrations' section: loss terms, fitted parameters, stability; None if none."""
    if not calibrations:
        return None
    lines = [
        "## Calibration of the unprinted settings",
        "",
        "The settings the paper does not print were fitted to its 16 printed numbers by "
        "`jaxauv calibrate` (results under `calibration/`): L = Σ (ln ours − ln paper)² over the "
        "MSE/MAE targets, a divergence penalty (PID 2 must converge), and a robustness term from "
        "each run's Monte Carlo batch (failure rate, CVaR of MSE), so that the fit cannot buy "
        "the numbers with fragility.",
        "",
        "| calibration | L (16 numbers) | failure term | CVaR term | total | "
        "Monte Carlo failures per run |",
        "|---|---|---|---|---|---|",
    ]
    for name, c in calibrations.items():
        t = c["best"]["terms"]
        fails = ", ".join(
            f"{r['run']} {r.get('mc_failure_rate', 0):.0%}" for r in c["best"]["runs"]
        )
        lines.append(
            f"| {name} | {t['numbers']:.3f} | {t['failure']:.3f} | {t['cvar']:.3f} | "
            f"{t['total']:.3f} | {fails} |"
        )
    names = list(calibrations)
    lines += _refits(calibrations)
    lines += ["", "| parameter | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    keys = list(dict.fromkeys(k for n in names for k in calibrations[n]["parameters"]))
    for k in keys:
        cells = [
            np.array2string(
                np.asarray(calibrations[n]["parameters"][k]), precision=4, separator=", "
            )
            if k in calibrations[n]["parameters"] else "— (not fitted)"
            for n in names
        ]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return _join(lines + _fit_stability(calibrations))


def _starts_from(later: dict, earlier: dict) -> bool:
    """Whether ``later`` started from ``earlier``'s result: each of its parameters' start
    equal to ``earlier``'s fitted value (to the 4 significant digits files are written with)
    or, where ``earlier`` did not fit it, free to be anything."""
    start, fitted = later["start"]["parameters"], earlier["parameters"]
    shared = [k for k in start if k in fitted]
    return bool(shared) and all(
        np.allclose(np.asarray(start[k], float), np.asarray(fitted[k], float), rtol=1e-3)
        for k in shared
    )


def _refits(calibrations: dict) -> list[str]:
    """A sentence per calibration that started from another's result (a second stage)."""
    lines = []
    for later, c in calibrations.items():
        for earlier, e in calibrations.items():
            if earlier != later and _starts_from(c, e):
                fitted = ", ".join(c["parameters"])
                lines += ["", f"{later} starts from {earlier}'s result and refits {fitted}; "
                          f"every other setting keeps {earlier}'s value."]
                break
    return lines


# ----------------------------------------------------------------------------- backstepping


def backstepping(evidence: dict) -> str:
    """Per backstepping run: the paper's and our MSE / MAE with MSE/MAE², and the transient."""
    lines = []
    for name, e in evidence.items():
        p, o, v = e["paper"], e.get("ours"), e.get("previous")
        ptxt = (
            "not reported" if p is None else f"{p['mse']:.4f} / {p['mae']:.4f} ({p['ratio']:.2f})"
        )
        if o is None or o["diverged"]:
            otxt, rest = "diverged", "— | — | —"
        else:
            otxt = f"{o['mse']:.4f} / {o['mae']:.4f} ({o['ratio']:.2f})"
            rest = (
                f"{o['initial_error']:.2f} | {o['late_mean_error']:.3f} | "
                f"{o['transient_share']:.0%}"
            )
        vtxt = "—" if v is None else f"{cell(v, 'mse')} / {cell(v, 'mae')}"
        lines.append(f"| {name} | {ptxt} | {otxt} | {rest} | {vtxt} |")
    return _join(lines)


def backstepping_reading(evidence: dict) -> str | None:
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
            f"hence MSE/MAE² = {o['ratio']:.2f}"
        )
    if not parts:
        return None
    return (
        "Reading: " + "; ".join(parts) + ". A row with MSE/MAE² near 1 and an error norm "
        "near its MAE from t = 0 on is what a constant offset without an approach "
        "transient gives: either the paper's backstepping runs started on an offset "
        "path, or their statistics leave the approach out; neither is stated, so the "
        "reconstruction (eqs. 25–26 with the virtual controls of the model page) is left "
        "as it is and the two rows stay apart in MAE (the table above)."
    )


def screened_backstepping(screened: dict) -> str | None:
    """Per calibration, its global candidates' backstepping runs (one paragraph each)."""
    paragraphs = []
    for name, runs in screened.items():
        parts = [
            f"{run}: {v['converged']} of {v['candidates']} converged, smallest MSE/MAE² "
            f"{v['min_ratio']:.2f}"
            + ("" if v["min_fit"] is None else f", smallest fit term {v['min_fit']:.3f}")
            for run, v in runs.items()
            if v["min_ratio"] is not None
        ]
        if runs:
            paragraphs.append(
                f"Over the global candidates of calibration {name} (backstepping gains c_theta, "
                "c_psi, k1…k5 spread over their bounds): " + "; ".join(parts) + "."
            )
    return "\n\n".join(paragraphs) if paragraphs else None


# ----------------------------------------------------------------------------- steady state


def steady_state(ss: dict) -> str:
    """The rows of the ellipse steady state: ours (mean ± std), the paper's, the difference."""
    m, sd, paper = ss["mean"], ss["std"], ss["paper"]
    lines = []
    for k in ("u", "v", "r", "tau_r", "U"):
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
        name = {"tau_r": "τr"}.get(k, k)
        lines.append(
            f"| {name} [{STEADY_UNITS[k]}] | {m[k]:.4g} ± {sd[k]:.2g} | {ptxt} | {diff} | {atxt} |"
        )
    return _join(lines)


# ----------------------------------------------------------------------------- PID 2


def pid2_diverged(p2: dict) -> bool:
    """Whether PID 2 diverges with the default gains in either example."""
    return any(p2["default_runs"][ex]["diverged"] for ex in EXAMPLES)


def pid2_runs(p2: dict) -> str:
    """Per example, whether PID 2 converges, and where it diverges the integrator check."""
    lines = []
    for ex in EXAMPLES:
        r, s4 = p2["default_runs"][ex], p2["substeps_check"][ex]
        if not r["diverged"]:
            lines.append(f"- {EXAMPLE_TITLES[ex]}: PID 2 converges (MSE {fixed(r['mse'])}).")
            continue
        line = (
            f"- {EXAMPLE_TITLES[ex]} ({INACCURATE_MODEL[ex]} model): PID 2 **diverges** at "
            f"t = {r['diverged_at_s']:.2f} s: the pitch angle reaches the 1.5 rad validity limit "
            f"of the simulation (last valid θ = {r['last_valid_theta']:.3f} rad)."
        )
        if s4 is not None:
            line += f" With {p2['substeps_check']['substeps']} RK4 substeps per sample it " + (
                f"diverges at t = {s4['diverged_at_s']:.2f} s too, so the instability is the "
                "sampled closed loop's, not the integrator's."
                if s4["diverged"]
                else "does NOT diverge: an integrator effect."
            )
        lines.append(line)
    return _join(lines)


def attribution(p2: dict) -> str:
    """PID 2 with some parameters of its inaccurate model made nominal: a row per set."""
    lines = [
        "| parameters made nominal | "
        + " | ".join(f"{ex} ({INACCURATE_MODEL[ex]})" for ex in EXAMPLES)
        + " |",
        "|---|" + "---|" * len(EXAMPLES),
    ]
    for name in ATTRIBUTION:
        cells = [
            cell(p2["attribution"][ex][name], "mse")
            + ("" if p2["attribution"][ex][name]["diverged"] else " (MSE)")
            for ex in EXAMPLES
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return _join(lines)


def pid2_reading(p2: dict) -> str:
    """What PID 2's divergence, or its convergence with the calibrated gains, means."""
    if pid2_diverged(p2):
        return (
            "The paper prints no gains, so this is a consequence of the chosen defaults "
            "(kp0 = kd0 = 1), not evidence about the paper's own PID 2; but with them, the "
            "claims that involve PID 2 cannot be tested as printed."
        )
    return (
        "This is why PID 2 diverged in both examples with the previous defaults (the chosen "
        "kp0 = kd0 = 1, the tables' previous column); the calibrated gains are larger in pitch "
        "and yaw and keep the loop stable."
    )


def kd_sweep(p2: dict) -> str:
    """PID 2 (previous defaults) with kd0 raised: the sweep's table."""
    columns = [(f"{ex}, {KD_SWEEPS[s]}", p2["sweeps"][ex][s]) for ex in EXAMPLES for s in KD_SWEEPS]
    return _sweep("kd0", p2["kd_grid"], columns)


def kd_smallest(p2: dict) -> str:
    """Per example the smallest converging kd0 of each sweep, and the one common to both."""
    lines = []
    for ex in EXAMPLES:
        sm = p2["smallest_converging_kd0"][ex]
        parts = [
            f"{KD_SWEEPS[s]}: "
            + (f"{sm[s]:g}" if sm[s] is not None else f"none up to {max(KD_GRID):g}")
            for s in KD_SWEEPS
        ]
        lines.append(
            f"- {EXAMPLE_TITLES[ex]}: smallest kd0 on the grid for which PID 2 converges — "
            + "; ".join(parts)
            + "."
        )
    if p2["common_kd"]:
        lines.append(
            f"- kd0 = {p2['common_kd']['tanh']['kd0']:g} in pitch and yaw is the smallest on the "
            "grid that converges in both examples; the claims table uses it for the labelled "
            "extra comparison."
        )
    return _join(lines)


# ----------------------------------------------------------------------------- differences


def differences(tables: dict) -> str | None:
    """Per printed row that we ran to the end, how far our MSE and MAE are from the paper's;
    None if every printed row diverged."""
    lines = []
    for name, number in (("table7", 7), ("table8", 8)):
        for row in tables[name]["rows"].values():
            if row["paper"] is None or row["ours"]["diverged"]:
                continue
            rm, ra = row["ratio"]["mse"], row["ratio"]["mae"]
            lines.append(
                f"- Table {number}, {row['label']}: MSE {(rm - 1) * 100:+.0f} %, MAE "
                f"{(ra - 1) * 100:+.0f} % relative to the paper."
            )
    return _join(lines) if lines else None


def transient_note(tables: dict) -> str:
    """The sentence on how much of Σ‖ε‖² the initial approach carries (with a leading space)."""
    shares = [
        r["ours"]["transient_share"]
        for name in ("table7", "table8")
        for r in tables[name]["rows"].values()
        if r["ours"]["transient_share"] is not None
    ]
    if not shares:
        return ""
    return (
        f" The first {TRANSIENT:g} s (the approach from the initial offset) carry "
        f"{min(shares) * 100:.0f}–{max(shares) * 100:.0f} % of our runs' Σ‖ε‖², so MSE mostly "
        "measures the initial approach, which the unprinted gains shape most; MAE weighs "
        "the long disturbed phase more."
    )


# ----------------------------------------------------------------------------- sensitivity


def fuzzy_variants(sens: dict) -> str:
    """The closed loop with each fuzzy system: MSE / MAE per example."""
    lines = [
        "| fuzzy system | " + " | ".join(EXAMPLE_TITLES[ex] for ex in EXAMPLES) + " |",
        "|---|" + "---|" * len(EXAMPLES),
    ]
    for name in FUZZY_VARIANTS:
        cells = [
            f"{cell(sens['fuzzy_variants'][ex][name], 'mse')} / "
            f"{cell(sens['fuzzy_variants'][ex][name], 'mae')}"
            for ex in EXAMPLES
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return _join(lines)


def model_error_sweep(sens: dict) -> str:
    """The model-error sweep's table: a column per example and swept controller."""
    me = sens["model_error"]
    columns = [(f"{ex}: {LABELS[c]}", me[ex][c]) for ex in EXAMPLES for c in SWEPT_CONTROLLERS]
    return _sweep("factor", me["factors"], columns)


def _lowest_mse(me: dict, ex: str) -> list[str]:
    """Which controller has the lowest MSE at each factor where all three converge."""
    best: dict[str, list[str]] = {}
    for i, f in enumerate(me["factors"]):
        rows = {c: me[ex][c][i] for c in SWEPT_CONTROLLERS}
        if all(not r["diverged"] for r in rows.values()):
            winner = min(rows, key=lambda c: rows[c]["mse"])
            best.setdefault(winner, []).append(f"{f:g}")
    if not best:
        return []
    return [
        "  Lowest MSE where all three converge: "
        + "; ".join(f"{LABELS[c]} at factors {', '.join(fs)}" for c, fs in best.items())
        + "."
    ]


def model_error_reading(sens: dict) -> str:
    """Per example, the factors each controller converges for, and which is best where."""
    me = sens["model_error"]
    lines = []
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
        lines.append(f"- {EXAMPLE_TITLES[ex]}: " + "; ".join(parts) + ".")
        lines += _lowest_mse(me, ex)
    return _join(lines)


# ----------------------------------------------------------------------------- figures, times


def figures(captions: dict) -> str:
    """A link per figure file, with its caption."""
    return _join(f"- [`{fname}`]({fname}): {caption}" for fname, caption in captions.items())


def run_times(meta: dict) -> str:
    """A row per batch: example, what it ran, how many runs, seconds."""
    return _join(
        f"| {b['example']} | {b['batch']} | {b['runs']} | {b['seconds']:.1f} |"
        for b in meta["batches"]
    )


def total_time(meta: dict) -> str | None:
    """The command's total wall time; None if not known."""
    total = meta.get("total_time_s")
    return None if total is None else f"Total wall time of the command: {total:.1f} s."
