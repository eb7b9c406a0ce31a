"""Figures: of recorded runs, laid out like the paper's (Figs. 3–14), and of Monte Carlo
results; and :func:`figure`, the one figure helper they (and ``optimize.plots``) start from.

Every run figure takes ``runs``, a list of ``(label, trajectory)`` pairs, so several
controllers overlay in one figure as in the paper, and returns a ``matplotlib.figure.Figure``;
callers save it with :func:`save` or :func:`save_into` (atomically). A trajectory is a
``jaxauv.Trajectory`` or anything with its fields (``t``, ``state``, ``s``, ``error``,
``tau``, ``gains``, ``status.diverged``, ``status.first_bad``) as arrays.

This module only draws arrays: it runs no simulation. Figures are built on the Agg canvas
directly, without ``pyplot``, so importing it neither needs a display nor changes the
backend of an interactive session.

Conventions:

- a diverged run is drawn up to its last valid sample only (samples from ``first_bad`` on
  hold a frozen state, not a trajectory), ends in an ``x`` marker and says
  "(diverged at t = … s)" in its legend label;
- time-series figures shade the disturbance windows ``windows`` = ``[(t_on, t_off), …]`` (seconds)
  in light grey, labelled "disturbance" (see :func:`disturbance_windows`);
- the 3D path has z pointing down (NED), so its z axis is inverted.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable, Mapping, Sequence
from os import PathLike
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jaxauv.disturbance import PaperDisturbance, SumDisturbance
from jaxauv.monte_carlo import PERCENTILES

if TYPE_CHECKING:
    from jaxauv.monte_carlo import MonteCarloResult

Runs = Sequence[tuple[str, Any]]
Windows = Sequence[tuple[float, float]]

CHANNELS = ("u", "theta", "psi")
CHANNEL_NAMES = {"u": "surge (u)", "theta": "pitch (θ)", "psi": "yaw (ψ)"}
GAIN_NAMES = ("k_p", "k_i", "k_d")
ERROR_NAMES = ("x_e", "y_e", "z_e")
DISTURBANCE_COLOR = "0.85"
DPI = 120


# ----------------------------------------------------------------------------- helpers


def disturbance_windows(scenario_or_disturbance) -> list[tuple[float, float]]:
    """The (t_on, t_off) windows [s] of a scenario's disturbance, for shading.

    Accepts a ``Scenario`` or a disturbance. ``PaperDisturbance`` gives its window, a
    ``SumDisturbance`` the windows of its parts, ``NoDisturbance`` (or any kind without a
    window) none.
    """
    d = getattr(scenario_or_disturbance, "disturbance", scenario_or_disturbance)
    if isinstance(d, PaperDisturbance):
        window = np.asarray(d.window, dtype=float)
        return [(float(window[0]), float(window[1]))]
    if isinstance(d, SumDisturbance):
        return [w for part in d.parts for w in disturbance_windows(part)]
    return []


class _Run:
    """One run's arrays as NumPy, cut at its first bad sample, with its legend label."""

    def __init__(self, label: str, trajectory):
        t = np.asarray(trajectory.t, dtype=float)
        diverged = bool(np.asarray(trajectory.status.diverged))
        first_bad = int(np.asarray(trajectory.status.first_bad))
        n = t.shape[0]
        self.t_full = t
        self.diverged = diverged
        self.n_valid = min(max(first_bad, 1), n) if diverged else n
        if diverged:
            # Sample first_bad is the first state that would have been invalid; it may lie
            # one period past the last recorded sample.
            period = t[1] - t[0] if n > 1 else 0.0
            t_bad = t[0] + first_bad * period
            label = f"{label} (diverged at t = {t_bad:.2f} s)"
        self.label = label
        keep = slice(0, self.n_valid)
        self.t = t[keep]
        self.state = np.asarray(trajectory.state, dtype=float)[keep]
        self.s = np.asarray(trajectory.s, dtype=float)[keep]
        self.error = np.asarray(trajectory.error, dtype=float)[keep]
        self.tau = np.asarray(trajectory.tau, dtype=float)[keep]
        self.gains = np.asarray(trajectory.gains, dtype=float)[keep]


def _prepare(runs: Runs) -> list[_Run]:
    return [_Run(label, trajectory) for label, trajectory in runs]


def figure(width: float, height: float) -> Figure:
    """An empty figure of ``width`` × ``height`` inches, constrained layout, on the Agg
    canvas (no ``pyplot``, no display): the one figure helper of every drawing module."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _colors(n: int) -> list:
    """The first ``n`` colours of the property cycle: a run keeps its colour across figures."""
    base = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    return [base[i % len(base)] for i in range(n)]


def _line(ax: Axes, run: _Run, x, y, color, label: bool, **kwargs) -> None:
    """Plot one run's curve; a diverged run ends in an ``x`` at its last valid sample."""
    ax.plot(x, y, color=color, label=run.label if label else None, lw=1.2, **kwargs)
    if run.diverged and len(x):
        ax.plot([x[-1]], [y[-1]], "x", color=color, ms=8, mew=2)


def _shade(ax: Axes, windows: Windows, t_span: tuple[float, float], label: bool) -> None:
    """Light grey spans over the disturbance windows, clipped to the plotted time span."""
    first = True
    for t_on, t_off in windows:
        lo, hi = max(t_on, t_span[0]), min(t_off, t_span[1])
        if hi <= lo:
            continue
        ax.axvspan(
            lo, hi, color=DISTURBANCE_COLOR, alpha=0.6, lw=0, zorder=0,
            label="disturbance" if (label and first) else None,
        )
        first = False


def _figure_legend(fig: Figure, ax: Axes) -> None:
    """One legend for the figure, below the axes, so it hides no curve (the top holds the title)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4),
                   fontsize="small", frameon=False)


def _time_span(runs: list[_Run]) -> tuple[float, float]:
    t0 = min((r.t_full[0] for r in runs if len(r.t_full)), default=0.0)
    t1 = max((r.t_full[-1] for r in runs if len(r.t_full)), default=1.0)
    return float(t0), float(t1)


def _time_series(
    runs: Runs,
    series: Sequence[tuple[str, Callable[[_Run], np.ndarray]]],
    windows: Windows,
    title: str,
    layout: tuple[int, int] | None = None,
    include: Callable[[_Run], bool] = lambda run: True,
) -> Figure:
    """Figure with one axis per ``(ylabel, run -> values)`` in ``series``, sharing t."""
    prepared = _prepare(runs)
    rows, cols = layout or (len(series), 1)
    fig = figure(7.5 if cols == 1 else 11.0, 1.9 * rows + 1.0)
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    flat = axes.T.ravel() if cols > 1 else axes.ravel()  # fill column by column
    colors = _colors(len(prepared))
    span = _time_span(prepared)
    for i, (ylabel, values) in enumerate(series):
        ax = flat[i]
        _shade(ax, windows, span, label=(i == 0))
        for run, color in zip(prepared, colors, strict=True):
            if include(run):
                _line(ax, run, run.t, values(run), color, label=(i == 0))
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.set_xlim(*span)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _figure_legend(fig, flat[0])
    fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------- paths


def _reference(path, s_range: tuple[float, float] | None, runs: list[_Run]) -> np.ndarray:
    """Reference points (m, 3): ``path`` sampled over ``s_range``, or given as an array."""
    if not callable(path):
        return np.asarray(path, dtype=float).reshape(-1, 3)
    if s_range is None:
        s_all = np.concatenate([r.s for r in runs]) if runs else np.zeros(1)
        s_range = (float(s_all.min()), float(s_all.max()))
    # Evaluating the reference geometry is not simulation; vmap keeps any JAX path working.
    import jax
    import jax.numpy as jnp

    s = jnp.linspace(float(s_range[0]), float(s_range[1]), 1000)
    return np.asarray(jax.vmap(path)(s), dtype=float)


def path_3d(runs: Runs, path, s_range: tuple[float, float] | None = None) -> Figure:
    """Reference path and actual paths in 3D (NED: z axis inverted), start as a red diamond.

    Args:
        runs: ``(label, trajectory)`` pairs.
        path: the reference path (a callable ``s -> (3,)``) or its points, shape (m, 3) [m].
        s_range: (s_min, s_max) of the reference drawn; default the range the runs reached.
    """
    prepared = _prepare(runs)
    ref = _reference(path, s_range, prepared)
    fig = figure(8.0, 6.5)
    ax = fig.add_subplot(projection="3d")
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference path")
    for run, color in zip(prepared, _colors(len(prepared)), strict=True):
        p = run.state[:, :3]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=color, lw=1.2, label=run.label)
        if run.diverged and len(p):
            ax.plot([p[-1, 0]], [p[-1, 1]], [p[-1, 2]], "x", color=color, ms=8, mew=2)
    starts = np.array([r.state[0, :3] for r in prepared if len(r.state)])
    if len(starts):
        ax.plot(starts[:, 0], starts[:, 1], starts[:, 2], "D", color="red", ms=7, ls="none",
                label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m] (down)")
    ax.invert_zaxis()
    ax.legend(fontsize="small", loc="upper left")
    ax.set_title("3D path following")
    return fig


def path_xy(runs: Runs, path, s_range: tuple[float, float] | None = None) -> Figure:
    """Reference and actual paths projected on the x-y (horizontal) plane.

    Arguments as :func:`path_3d`.
    """
    prepared = _prepare(runs)
    ref = _reference(path, s_range, prepared)
    fig = figure(7.0, 6.5)
    ax = fig.add_subplot()
    ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference path")
    for run, color in zip(prepared, _colors(len(prepared)), strict=True):
        _line(ax, run, run.state[:, 0], run.state[:, 1], color, label=True)
    starts = np.array([r.state[0, :2] for r in prepared if len(r.state)])
    if len(starts):
        ax.plot(starts[:, 0], starts[:, 1], "D", color="red", ms=7, ls="none", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize="small", loc="best")
    ax.set_title("Path following, x-y projection")
    return fig


# ----------------------------------------------------------------------------- time series


def errors(runs: Runs, windows: Windows = ()) -> Figure:
    """Path-frame errors xe, ye, ze [m] against t (eq. 7), three stacked axes."""
    return _time_series(
        runs,
        [(f"${name}$ [m]", lambda r, i=i: r.error[:, i]) for i, name in enumerate(ERROR_NAMES)],
        windows,
        "Path-following errors",
    )


def control_inputs(runs: Runs, windows: Windows = ()) -> Figure:
    """Control inputs τu [N], τq [N m], τr [N m] against t."""
    names = (r"$\tau_u$ [N]", r"$\tau_q$ [N m]", r"$\tau_r$ [N m]")
    return _time_series(
        runs,
        [(name, lambda r, i=i: r.tau[:, i]) for i, name in enumerate(names)],
        windows,
        "Control inputs",
    )


def speeds(runs: Runs, windows: Windows = ()) -> Figure:
    """Velocities u, v, w [m/s], q, r [rad/s] and U = √(u² + v² + w²) [m/s] against t."""
    series = [
        ("u [m/s]", lambda r: r.state[:, 5]),
        ("v [m/s]", lambda r: r.state[:, 6]),
        ("w [m/s]", lambda r: r.state[:, 7]),
        ("q [rad/s]", lambda r: r.state[:, 8]),
        ("r [rad/s]", lambda r: r.state[:, 9]),
        ("U [m/s]", lambda r: np.linalg.norm(r.state[:, 5:8], axis=-1)),
    ]
    return _time_series(runs, series, windows, "Velocities", layout=(3, 2))


def _has_gains(run: _Run) -> bool:
    # Backstepping records zero gains: drawing them would suggest a PID with zero gains.
    return bool(np.any(run.gains != 0.0))


def _channel_index(channel: int | str) -> int:
    if isinstance(channel, str):
        if channel not in CHANNELS:
            raise ValueError(f"channel is {channel!r}; expected one of {CHANNELS} or 0, 1, 2")
        return CHANNELS.index(channel)
    if channel not in (0, 1, 2):
        raise ValueError(f"channel is {channel!r}; expected one of {CHANNELS} or 0, 1, 2")
    return int(channel)


def _note_if_no_gains(fig: Figure, runs: Runs) -> None:
    if not any(_has_gains(r) for r in _prepare(runs)):
        fig.text(0.5, 0.5, "no PID gains in these runs (backstepping records none)",
                 ha="center", va="center", fontsize="large", color="0.3",
                 bbox={"facecolor": "white", "edgecolor": "0.6", "boxstyle": "round"})


def gains(runs: Runs, windows: Windows = ()) -> Figure:
    """Applied gains against t, 3x3 grid: rows channel (u, θ, ψ), columns (kp, ki, kd).

    For the fuzzy PID these are the self-tuned gains k0 + h ⊙ Δk (paper Figs. 12–14); a
    fixed-gain PID draws flat lines. Runs without gains (backstepping) are left out.
    """
    prepared = _prepare(runs)
    fig = figure(12.0, 7.5)
    axes = fig.subplots(3, 3, sharex=True, squeeze=False)
    colors = _colors(len(prepared))
    span = _time_span(prepared)
    for c, channel in enumerate(CHANNELS):
        for g, gain in enumerate(GAIN_NAMES):
            ax = axes[c, g]
            _shade(ax, windows, span, label=(c == 0 and g == 0))
            for run, color in zip(prepared, colors, strict=True):
                if _has_gains(run):
                    _line(ax, run, run.t, run.gains[:, c, g], color, label=(c == 0 and g == 0))
            ax.set_title(f"${gain}$, {CHANNEL_NAMES[channel]}", fontsize="medium")
            ax.grid(True, lw=0.4, alpha=0.5)
            ax.set_xlim(*span)
        axes[c, 0].set_ylabel("gain")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _figure_legend(fig, axes[0, 0])
    _note_if_no_gains(fig, runs)
    fig.suptitle("Applied PID gains")
    return fig


def gain_channel(runs: Runs, channel: int | str, windows: Windows = ()) -> Figure:
    """One channel's applied kp, ki, kd against t (paper Figs. 12–14: u, θ, ψ).

    Args:
        runs: ``(label, trajectory)`` pairs; runs without gains (backstepping) are left out.
        channel: "u", "theta", "psi" or 0, 1, 2.
        windows: disturbance windows to shade.
    """
    c = _channel_index(channel)
    name = CHANNEL_NAMES[CHANNELS[c]]
    fig = _time_series(
        runs,
        [(f"${gain}$", lambda r, g=g: r.gains[:, c, g]) for g, gain in enumerate(GAIN_NAMES)],
        windows,
        f"Applied gains, {name} channel",
        include=_has_gains,
    )
    _note_if_no_gains(fig, runs)
    return fig

# ----------------------------------------------------------------------------- Monte Carlo
# The figures of ``jaxauv.montecarlo``'s results: ``results`` maps a label to a
# ``MonteCarloResult`` (one per controller run on the same realisations).


def _failure_note(result: MonteCarloResult) -> str:
    return f"{result.failures}/{result.n} diverged"


def envelope_figure(results: Mapping[str, MonteCarloResult]):
    """Median and 5–95 % band of ‖ε‖ [m] against t over the successful realisations, one
    colour per entry of ``results`` (label → result with ``error_norm``)."""
    fig = figure(8.0, 4.5)
    ax = fig.add_subplot()
    for label, r in results.items():
        if r.error_norm is None:
            raise ValueError(f"result {label!r} has no error_norm; run with trajectories=True")
        ok = r.error_norm[r.ok]
        if ok.shape[0] == 0:
            ax.plot([], [], label=f"{label}: no successful realisation")
            continue
        lo, med, hi = np.percentile(ok, PERCENTILES, axis=0)
        (line,) = ax.plot(r.t, med, lw=1.3, label=f"{label}: median ({_failure_note(r)})")
        ax.fill_between(
            r.t, lo, hi, color=line.get_color(), alpha=0.25, lw=0, label=f"{label}: 5–95 %"
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖ε‖ [m]")
    ax.set_yscale("log")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize="small")
    ax.set_title("Path-following error envelope (successful realisations)")
    return fig


def mse_histogram_figure(results: Mapping[str, MonteCarloResult], bins: int = 40):
    """Histograms of MSE [m²] of the successful realisations, one per entry, shared bins."""
    fig = figure(8.0, 4.5)
    ax = fig.add_subplot()
    values = {label: r.mse[r.ok] for label, r in results.items()}
    finite = np.concatenate([v for v in values.values()] + [np.zeros(0)])
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
        for label, v in values.items():
            r = results[label]
            ax.hist(v, bins=edges, alpha=0.5, label=f"{label} ({_failure_note(r)})")
    else:
        axes_note(ax, "no successful realisation")
    ax.set_xlabel("MSE [m²]")
    ax.set_ylabel("realisations")
    ax.grid(True, lw=0.4, alpha=0.5)
    if finite.size:
        ax.legend(fontsize="small")
    ax.set_title("MSE over the successful realisations")
    return fig


def axes_note(ax, text: str) -> None:
    """Write ``text`` in grey at the centre of ``ax``: what an empty panel stands for."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.3")


def failure_count_figure(results: Mapping[str, MonteCarloResult]):
    """Bar chart of the diverged realisations per entry of ``results``, "k/n" on each bar."""
    fig = figure(6.0, 3.2)
    ax = fig.add_subplot()
    labels = list(results)
    counts = [results[k].failures for k in labels]
    bars = ax.bar(labels, counts, color=[f"C{i}" for i in range(len(labels))])
    ax.bar_label(bars, [f"{results[k].failures}/{results[k].n}" for k in labels])
    ax.set_ylabel("diverged realisations")
    ax.set_ylim(0, 1.15 * max(r.n for r in results.values()))
    ax.set_title("Failures over the same realisations")
    return fig


def disturbance_peak(result: MonteCarloResult) -> np.ndarray | None:
    """Peak factor of the paper disturbance per realisation, scale·(1 + |a|) (the envelope's
    maximum relative to the nominal coefficients), or ``None`` if it was not randomised."""
    d = result.draws
    if "amplitude" not in d:
        return None
    return d["scale"] * (1.0 + np.abs(d["amplitude"]))


def failure_rate_figure(results: Mapping[str, MonteCarloResult], bins: int = 10):
    """Failure (divergence) rate against the disturbance peak factor scale·(1 + |a|), binned
    equally; the realisation count of each bin is printed above it."""
    fig = figure(8.0, 4.5)
    ax = fig.add_subplot()
    drawn = False
    for label, r in results.items():
        x = disturbance_peak(r)
        if x is None:
            continue
        lo, hi = float(x.min()), float(x.max())
        edges = np.linspace(lo, hi if hi > lo else lo + 1e-9, bins + 1)
        which = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
        count = np.bincount(which, minlength=bins)
        failed = np.bincount(which, weights=r.status.diverged.astype(float), minlength=bins)
        centres = 0.5 * (edges[:-1] + edges[1:])
        has = count > 0
        (line,) = ax.plot(
            centres[has], failed[has] / count[has], "o-", label=f"{label} ({_failure_note(r)})"
        )
        for xc, c, f in zip(centres[has], count[has], failed[has], strict=True):
            ax.annotate(
                f"{int(f)}/{int(c)}",
                (xc, f / c),
                textcoords="offset points",
                xytext=(0, 6),
                ha="center",
                fontsize="x-small",
                color=line.get_color(),
            )
        drawn = True
    if not drawn:
        axes_note(ax, "the paper disturbance's amplitude was not randomised")
    ax.set_xlabel("disturbance peak factor scale·(1 + |a|) [-]")
    ax.set_ylabel("failure rate [-]")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, lw=0.4, alpha=0.5)
    if drawn:
        ax.legend(fontsize="small")
    ax.set_title("Divergence rate against disturbance amplitude")
    return fig


# ----------------------------------------------------------------------------- output


def save(fig: Figure, path: str | PathLike) -> None:
    """Write ``fig`` as PNG at 120 dpi, then release it."""
    fig.savefig(path, dpi=DPI, format="png")
    fig.clear()


def save_into(out, fig: Figure, name: str, dpi: int = DPI):
    """Write ``fig`` as PNG file ``name`` of ``out`` (a ``jaxauv.outputs.RunOutputs``, staged,
    or a directory) atomically, then release it; returns the path written."""
    from jaxauv import outputs

    if isinstance(out, outputs.RunOutputs):
        return out.save_figure(fig, name, dpi)
    return outputs.save_figure(fig, pathlib.Path(out) / name, dpi)
