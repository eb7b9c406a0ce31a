"""The paper's figures, recomputed: one PNG per figure, named after the paper's.

Figs. 5 and 6 draw the fuzzy systems (membership functions, control surfaces); Figs. 7–18 the
runs of the two examples with the five controllers overlaid (drawn by :mod:`jaxauv.plots`); the
``sensitivity_*`` and ``extra_*`` figures the sweeps of ``tables.json``. Every figure is built
on :func:`jaxauv.plots.figure` and saved atomically.
"""

from __future__ import annotations

import functools
import pathlib
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.lines import Line2D

from jaxauv import fuzzy, outputs, plots
from jaxauv.progress import Progress
from jaxauv.scenario import build_scenario
from reproduction.study import (
    CONTROLLERS,
    EXAMPLE_TITLES,
    EXAMPLES,
    FUZZY_VARIANTS,
    KD_SWEEPS,
    LABELS,
    SWEPT_CONTROLLERS,
    Study,
    example_config,
    log_line,
)

FIGURE_CAPTIONS = {
    "fig05_membership_7tmf.png": "Fig. 5: membership functions of e, ec and of the outputs, "
    "7-valued TMF",
    "fig05_membership_7gmf.png": "Fig. 5 variant: membership functions, 7-valued GMF "
    "(our choice of widths)",
    "fig05_membership_5tmf.png": "Fig. 5 variant: membership functions, 5-valued TMF "
    "(our choice of rules)",
    "fig06_surface_7tmf.png": "Fig. 6: fuzzy control surfaces Δkp, Δki, Δkd, 7-valued TMF",
    "fig06_surface_7gmf.png": "Fig. 6: fuzzy control surfaces, 7-valued GMF (our choice of widths)",
    "fig06_surface_5tmf.png": "Fig. 6: fuzzy control surfaces, 5-valued TMF (our choice of rules)",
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
# The paper's figure numbers of the runs' figures, per example and kind.
RUN_FIGURES = {
    "tanh": {"path3d": 7, "pathxy": 8, "errors": 9, "control_inputs": 10, "speeds": 11},
    "ellipse": {"path3d": 15, "errors": 16, "speeds": 17, "control_inputs": 18},
}
GAIN_FIGURES = {"u": (12, "surge"), "theta": (13, "pitch"), "psi": (14, "yaw")}


def save(fig, out: outputs.RunOutputs | pathlib.Path, name: str) -> pathlib.Path:
    """Figure ``name`` as PNG, atomically: staged in the run ``out``, or into the folder
    ``out``."""
    return plots.save_into(out, fig, name, FIGURE_DPI)


def _retitle(fig, title: str) -> None:
    """Replace a plots.* figure's title (suptitle, or the single axis' title)."""
    if fig.get_suptitle():
        fig.suptitle(title)
    else:
        fig.axes[0].set_title(title)


# ----------------------------------------------------------------------------- Figs. 5, 6

VARIABLE_NAMES = ("e", "ec", "Δkp", "Δki", "Δkd")
# One compiled call per fuzzy system for each figure, not one eager dispatch per operation.
_membership = jax.jit(fuzzy.membership, static_argnums=0)
_infer = jax.jit(fuzzy.infer)


def fig05_name(variant: str) -> str:
    """The file of Fig. 5 for a fuzzy system of :data:`FUZZY_VARIANTS`."""
    return f"fig05_membership_{variant.replace('-', '').lower()}.png"


def fig06_name(variant: str) -> str:
    """The file of Fig. 6 for a fuzzy system of :data:`FUZZY_VARIANTS`."""
    return f"fig06_surface_{variant.replace('-', '').lower()}.png"


def _membership_grades(system, family: str):
    """The universes (5, 2), sample points (5, 601) and grades (5, 601, n) of the two inputs
    and three outputs of ``system``."""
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
    )
    return universes, xs, grades


def membership_figure(name: str):
    """Fig. 5: the sets of e, ec (inputs) and Δkp, Δki, Δkd (outputs) of one fuzzy system."""
    family, n_sets = FUZZY_VARIANTS[name]
    labels = fuzzy.LABELS_7 if n_sets == 7 else fuzzy.LABELS_5
    universes, xs, grades = _membership_grades(fuzzy.paper_system(family, n_sets), family)
    fig = plots.figure(11.0, 6.0)
    axes = fig.subplots(2, 3).ravel()
    for v, ax in enumerate(axes[:5]):
        lo, hi = universes[v]
        for j, label in enumerate(labels):
            ax.plot(xs[v], grades[v][:, j], lw=1.3, label=label)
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
        f"{FIGURE_CAPTIONS[fig05_name(name)].split(':')[0]}: membership functions, "
        f"{name.replace('-', '-valued ')}{note}"
    )
    return fig


def surface_figure(name: str, points: int = 31):
    """Fig. 6: Δkp, Δki, Δkd over (e, ec), computed with ``fuzzy.infer``."""
    family, n_sets = FUZZY_VARIANTS[name]
    system = fuzzy.paper_system(family, n_sets)
    (e_lo, e_hi), (ec_lo, ec_hi) = np.asarray(system.input_universe)
    E, EC = np.meshgrid(np.linspace(e_lo, e_hi, points), np.linspace(ec_lo, ec_hi, points))
    out = np.asarray(_infer(system, jnp.asarray(E), jnp.asarray(EC)))
    fig = plots.figure(16.0, 5.2)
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


# ----------------------------------------------------------------------------- Figs. 7-18


@functools.partial(jax.jit, static_argnums=1)
def _reference_points(path, points: int, s_range):
    return jax.vmap(path)(jnp.linspace(s_range[0], s_range[1], points))


def _reference(study: Study, example: str, path) -> np.ndarray:
    """The reference path (1000 points) over the s range the runs reached, computed once."""
    s_all = np.concatenate(
        [np.asarray(study.trajectories[("paper", example, c)].s) for c in CONTROLLERS]
    )
    return np.asarray(_reference_points(path, 1000, jnp.asarray([s_all.min(), s_all.max()])))


def _example_reference(study: Study, example: str):
    return build_scenario(example_config(example, "fuzzy", study.quick))


def _titled(fig, fname: str, study: Study, example: str):
    """``fig`` titled with its caption, the run's horizon and whether it was quick."""
    suffix = f" ({study.durations[example]:g} s{', quick' if study.quick else ''})"
    _retitle(fig, FIGURE_CAPTIONS[fname] + suffix)
    return fig


def _path_xy(runs, path, example: str):
    fig = plots.path_xy(runs, path)
    if example == "tanh":
        # 900 m along x against 50 m across: an equal aspect would flatten the path to a line.
        ax = fig.axes[0]
        ax.set_aspect("auto")
        ax.relim()
        ax.autoscale()
    return fig


def gain_figure(study: Study, example: str, channel: str, fig_name: str):
    """Figs. 12–14: the fuzzy PID's self-tuned gains in one channel, with the initial gains."""
    scenario = _example_reference(study, example)
    fz = [(LABELS["fuzzy"], study.trajectories[("paper", example, "fuzzy")])]
    fig = plots.gain_channel(fz, channel, plots.disturbance_windows(scenario))
    k0 = np.asarray(scenario.controller.gains.matrix())[plots.CHANNELS.index(channel)]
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


def _example_makers(study: Study, example: str) -> dict[str, Callable[[], Any]]:
    """The makers of one example's figures of runs, by file name."""
    scenario = _example_reference(study, example)
    windows = plots.disturbance_windows(scenario)
    runs = [(LABELS[c], study.trajectories[("paper", example, c)]) for c in CONTROLLERS]
    ref = _reference(study, example, scenario.path)
    kinds = {
        "path3d": lambda: plots.path_3d(runs, ref),
        "pathxy": lambda: _path_xy(runs, ref, example),
        "errors": lambda: plots.errors(runs, windows),
        "control_inputs": lambda: plots.control_inputs(runs, windows),
        "speeds": lambda: plots.speeds(runs, windows),
    }
    makers = {}
    for kind, number in RUN_FIGURES[example].items():
        fname = f"fig{number:02d}_{example}_{kind}.png"
        makers[fname] = lambda make=kinds[kind], fname=fname: _titled(make(), fname, study, example)
    if example == "tanh":
        for channel, (number, direction) in GAIN_FIGURES.items():
            fname = f"fig{number}_tanh_gains_{direction}.png"
            makers[fname] = lambda ch=channel, fname=fname: gain_figure(study, "tanh", ch, fname)
    else:
        fz = [(LABELS["fuzzy"], study.trajectories[("paper", "ellipse", "fuzzy")])]
        makers["extra_ellipse_pathxy.png"] = lambda: _titled(
            kinds["pathxy"](), "extra_ellipse_pathxy.png", study, "ellipse"
        )
        makers["extra_ellipse_gains.png"] = lambda: _titled(
            plots.gains(fz, windows), "extra_ellipse_gains.png", study, "ellipse"
        )
    return makers


# ----------------------------------------------------------------------------- sweeps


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


def _model_error_panel(ax, sweep: dict, example: str, metric: str) -> None:
    colors = {"pid2": "C1", "bs2": "C3", "fuzzy": "C4"}  # the colours the overlays give them
    for c in SWEPT_CONTROLLERS:
        rows = sweep[example][c]
        y = [np.nan if r[metric] is None else r[metric] for r in rows]
        label = LABELS[c].replace(" 2", "") + " (scaled model)"
        ax.plot(sweep["factors"], y, "o-", color=colors[c], ms=4, label=label)
        diverged = [r["diverged"] for r in rows]
        _mark_diverged(ax, sweep["factors"], diverged, colors[c], SWEPT_CONTROLLERS.index(c))
    ax.axvline(1.0, color="0.5", ls="--", lw=0.8)
    if example == "tanh":
        ax.axvline(0.55, color="0.5", ls=":", lw=0.8)
    ax.margins(y=0.25)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_ylabel("MSE [m²]" if metric == "mse" else "MAE [m]")


def model_error_figure(tables: dict):
    """MSE and MAE of PID 2, Backstepping 2 and the fuzzy PID against the model's factor."""
    sweep = tables["sensitivity"]["model_error"]
    fig = plots.figure(11.0, 7.0)
    axes = fig.subplots(2, 2, sharex=True)
    for col, example in enumerate(EXAMPLES):
        for row, metric in enumerate(("mse", "mae")):
            _model_error_panel(axes[row, col], sweep, example, metric)
        duration = tables["meta"]["durations_s"][example]
        axes[0, col].set_title(f"{EXAMPLE_TITLES[example]}, {duration:g} s")
        axes[1, col].set_xlabel("controller model = factor × nominal (every parameter)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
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
    """Closed-loop MSE and MAE of the fuzzy PID with each of the three fuzzy systems."""
    variants = tables["sensitivity"]["fuzzy_variants"]
    fig = plots.figure(10.0, 4.2)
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
    """MSE of PID 2 (previous defaults) against kd0, beside the fuzzy PID's."""
    extras = tables["pid2"]
    fig = plots.figure(11.0, 4.2)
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


# ----------------------------------------------------------------------------- all of them


def figure_makers(study: Study, tables: dict) -> dict[str, Callable[[], Any]]:
    """Per file of :data:`FIGURE_FILES`, the function that draws it."""
    makers: dict[str, Callable[[], Any]] = {}
    for name in FUZZY_VARIANTS:
        makers[fig05_name(name)] = lambda name=name: membership_figure(name)
        makers[fig06_name(name)] = lambda name=name: surface_figure(name)
    for example in EXAMPLES:
        makers.update(_example_makers(study, example))
    makers["sensitivity_fuzzy_variants.png"] = lambda: variants_figure(tables)
    makers["sensitivity_model_error.png"] = lambda: model_error_figure(tables)
    makers["extra_pid2_kd_sweep.png"] = lambda: kd_sweep_figure(tables)
    return makers


def write_figures(
    study: Study, tables: dict, out: outputs.RunOutputs | pathlib.Path, log=log_line, stream=None
) -> list[pathlib.Path]:
    """Every file of :data:`FIGURE_FILES` into ``out`` (a run's staged set, or a folder), with a
    progress line on ``stream`` (default stderr)."""
    makers = figure_makers(study, tables)
    missing = set(FIGURE_FILES) ^ set(makers)
    assert not missing, f"figure makers and FIGURE_FILES differ: {sorted(missing)}"
    start = time.perf_counter()
    bar = Progress(len(FIGURE_FILES), "reproduce: figures", "written", stream=stream)
    bar.update(0)
    paths = []
    for i, fname in enumerate(FIGURE_FILES, start=1):
        paths.append(save(makers[fname](), out, fname))
        bar.update(i, fname)
    log(f"reproduce: {len(FIGURE_FILES)} figures in {time.perf_counter() - start:.1f} s")
    return paths
