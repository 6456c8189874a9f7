"""Figures: implement error along the path with the segments shaded, error distributions, and the
trajectories of the rear axle and the implement over the path (plan view)."""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Mapping, Protocol, Sequence

import matplotlib

matplotlib.use("Agg")  # files only; no screen is needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .geometry.path import Path  # noqa: E402


class RunResult(Protocol):
    """What the figures draw: a run of the simulator (:class:`offset_tracking.simulation.RunResult`),
    an evaluated log (:class:`offset_tracking.field.evaluate.Evaluation`), anything with a
    ``path``, a ``log`` of the run log's columns and ``metrics`` (per segment)."""

    path: Path
    log: Mapping[str, np.ndarray]
    metrics: Mapping[str, Mapping[str, float]]

__all__ = ["shade_segments", "plot_run", "plot_validation", "plot_trajectories", "plot_peaks", "plot_scorecard",
           "plot_implement"]

_SEGMENT_COLOURS = ("#dbe9f6", "#fde7cf", "#dff2df", "#f3dff2", "#eeeeee", "#fff6c8")


def shade_segments(ax: plt.Axes, path: Path, label: bool = True) -> None:
    """Shade each named segment of ``path`` along the x axis (arc length) and name it at the top.

    Names that would print over each other (the short clothoids of a headland turn) go to a second
    row, and a name that still has no room is left out (its segment stays shaded).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose x axis is the arc length (m).
    path : Path
        The path whose segments are shaded.
    label : bool, default True
        Write the segments' names above the axes.
    """
    for i, seg in enumerate(path.segments):
        ax.axvspan(seg.start, seg.end, color=_SEGMENT_COLOURS[i % len(_SEGMENT_COLOURS)], alpha=0.8, lw=0, zorder=0)
    if not label or not path.segments:
        return
    fontsize = 9 if len(path.segments) <= 8 else 7.5
    lo, hi = 0.0, max(path.length, 1e-9)
    width_pts = ax.get_position().width * ax.figure.get_figwidth() * 72.0
    rows: list[float] = [-1.0, -1.0]  # right edge (axes fraction) of the last name on each row
    for seg in path.segments:
        centre = (0.5 * (seg.start + seg.end) - lo) / (hi - lo)
        half = 0.5 * 0.62 * fontsize * len(seg.name) / width_pts + 0.004
        for row, right in enumerate(rows):
            if centre - half > right:
                ax.text(0.5 * (seg.start + seg.end), 1.0 + 0.075 * row, seg.name, transform=ax.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=fontsize)
                rows[row] = centre + half
                break


#: A fixed look per method, the same in every figure: twelve distinct colours, and line styles that
#: tell the families apart (solid: the implement laws; dashed: the robot-centre laws; dotted: the
#: named variants; dash-dot: the reference).
METHOD_STYLES: dict[str, tuple[str, str]] = {
    "optimal_predictive": ("#1f77b4", "-"),
    "optimal_preview": ("#2ca02c", "-"),
    "nmpc": ("#9467bd", "-"),
    "backstepping": ("#ff7f0e", "-"),
    "lateral_servoing": ("#8c564b", "-"),
    "pure_pursuit_offset": ("#e377c2", "--"),
    "rear_axle": ("#7f7f7f", "--"),
    "pure_pursuit": ("#bcbd22", "--"),
    "stanley": ("#17becf", "--"),
    "optimal_predictive_slip": ("#aec7e8", ":"),
    "backstepping_slip": ("#ffbb78", ":"),
    "offline_optimum": ("#000000", "-."),
}
_SPARE_COLOURS = ("#d62728", "#98df8a", "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5", "#393b79")


def method_styles(methods: Sequence[str]) -> dict[str, tuple[str, str]]:
    """(colour, line style) per method: the fixed :data:`METHOD_STYLES`, others from spare colours,
    no two methods of ``methods`` alike.

    Parameters
    ----------
    methods : sequence of str
        Method names, in the order they are drawn.

    Returns
    -------
    dict
        Method → (colour, matplotlib line style).
    """
    out: dict[str, tuple[str, str]] = {}
    spare = iter((c, ls) for ls in ("-", "--", ":", "-.") for c in _SPARE_COLOURS)
    for m in methods:
        style = METHOD_STYLES.get(m)
        while style is None or style in out.values():
            style = next(spare)
        out[m] = style
    return out


def _stays_on_path(run: RunResult) -> bool:
    return getattr(run, "verdict", getattr(run, "termination", "end")) == "end"


def _plan_view(ax: plt.Axes, path: Path, runs: Sequence[tuple[str, RunResult]]) -> None:
    s = np.linspace(0.0, path.length, max(200, int(path.length / 0.05)))
    ref = path.sample(s)
    ax.plot(ref["x"], ref["y"], color="k", lw=1.2, label="path Γ")
    for seg in path.segments:
        x0, y0 = path.position(seg.start)
        ax.plot([x0], [y0], "|", color="k", ms=10)
        ax.annotate(seg.name, (x0, y0), textcoords="offset points", xytext=(4, 6), fontsize=8)
    for label, run in runs:
        line, = ax.plot(run.log["implement_x"], run.log["implement_y"], lw=1.4, label=f"implement I ({label})")
        ax.plot(run.log["x"], run.log["y"], lw=0.9, ls="--", color=line.get_color(), alpha=0.7,
                label=f"rear axle O ({label})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)


def plot_run(result: RunResult, file: str | FilePath, title: str | None = None, label: str | None = None) -> FilePath:
    """One run: e_I against the implement's arc length with segments shaded (top), and the plan view
    of the path with the rear axle's and the implement's tracks (bottom). ``label`` names the tracks
    (default: the scenario's law). Anything with ``path``, ``log`` (the run log's columns) and
    ``metrics`` can be drawn, e.g. the evaluation of a logged run, given ``title`` and ``label``.

    Parameters
    ----------
    result : RunResult
        The run: a simulation's :class:`~offset_tracking.simulation.RunResult`, or anything with
        ``path``, ``log`` and ``metrics`` (then also give ``title`` and ``label``).
    file : str or pathlib.Path
        The image file written.
    title : str, optional
        The figure's title; default the scenario's name with max and median |e_I| (m).
    label : str, optional
        Names the tracks; default the scenario's law.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    fig, (ax_e, ax_p) = plt.subplots(2, 1, figsize=(9, 9), gridspec_kw={"height_ratios": [1, 1.4]})
    shade_segments(ax_e, result.path)
    ax_e.axhline(0, color="k", lw=0.6)
    ax_e.plot(result.log["implement_s"], result.log["implement_error"], lw=1.4, color="C0")
    ax_e.set_xlabel("arc length of the implement's foot point s_I (m)")
    ax_e.set_ylabel("implement lateral error e_I (m)")
    ax_e.set_xlim(0, result.path.length)
    ax_e.grid(alpha=0.3)
    m = result.metrics["all"]
    ax_e.set_title(title or f"{result.scenario.name}: max |e_I| = {m['max_abs']:.3f} m, "
                   f"median |e_I| = {m['median_abs']:.3f} m", fontsize=10, pad=16)
    _plan_view(ax_p, result.path, [(label or result.scenario.controller.law, result)])
    fig.tight_layout()
    return _save(fig, file)


def plot_validation(panels: Mapping[str, Mapping[str, RunResult]], file: str | FilePath) -> FilePath:
    """The paper's validation figure: one row per implement position (e.g. front, rear); left, e_I
    along s with segments shaded for each method; right, box plots of e_I per method.

    Readable with a dozen methods: each has its own colour and line style (:func:`method_styles`),
    the legend sits outside the axes, and the scale is set by the methods that stay on the path
    (those whose verdict is ``end``), the others named with their peak in an off-scale note.

    Parameters
    ----------
    panels : mapping
        Panel title → (method → run).
    file : str or pathlib.Path
        The PNG to write.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    methods = list(dict.fromkeys(m for runs in panels.values() for m in runs))
    styles = method_styles(methods)
    fig, axes = plt.subplots(len(panels), 2, figsize=(16, 3.9 * len(panels)), squeeze=False,
                             gridspec_kw={"width_ratios": [4, 1]})
    for row, (panel, runs) in enumerate(panels.items()):
        ax_e, ax_b = axes[row]
        first = next(iter(runs.values()))
        ax_e.set_xlim(0, first.path.length)
        shade_segments(ax_e, first.path)
        ax_e.axhline(0, color="k", lw=0.6)
        for method, run in runs.items():
            colour, ls = styles[method]
            ax_e.plot(run.log["implement_s"], run.log["implement_error"], lw=1.3, color=colour, ls=ls, label=method)
        _scale_by_methods_on_the_path(ax_e, runs)
        ax_e.set_ylabel(f"e_I (m), {panel}")
        ax_e.grid(alpha=0.3)
        ax_e.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0, frameon=False,
                    ncol=2 if len(runs) > 7 else 1, columnspacing=1.0, handlelength=2.2)
        box = ax_b.boxplot([run.log["implement_error"] for run in runs.values()], showfliers=False, patch_artist=True)
        for patch, method in zip(box["boxes"], runs):
            patch.set_facecolor(styles[method][0])
            patch.set_alpha(0.5)
        ax_b.set_xticks(range(1, len(runs) + 1), [m.replace("_", " ") for m in runs], rotation=45, ha="right",
                        fontsize=7.5)
        ax_b.axhline(0, color="k", lw=0.6)
        ax_b.set_ylim(ax_e.get_ylim())
        ax_b.grid(alpha=0.3)
        ax_b.set_title("distribution of e_I", fontsize=9)
    axes[-1][0].set_xlabel("arc length of the implement's foot point s_I (m)")
    fig.tight_layout()
    return _save(fig, file)


def _scale_by_methods_on_the_path(ax: plt.Axes, runs: Mapping[str, RunResult]) -> None:
    """Set the e_I scale by the methods that stay on the path (verdict ``end``): ±1.15 × their
    largest |e_I|; the methods beyond it are named, with their peak and verdict, in an off-scale
    note. With no such method (or one method) the axis is left to matplotlib."""
    peaks = {m: float(np.nanmax(np.abs(r.log["implement_error"]))) for m, r in runs.items()}
    kept = [peaks[m] for m, r in runs.items() if _stays_on_path(r) and np.isfinite(peaks[m])]
    if len(runs) < 2 or not kept or max(kept) <= 0:
        return
    ceiling = 1.15 * max(kept)
    off = [m for m, p in peaks.items() if not p <= ceiling]
    ax.set_ylim(-ceiling, ceiling)
    if off:
        lines = [f"{m}: peak {peaks[m]:.2f} m" + (f", {runs[m].verdict}" if hasattr(runs[m], "verdict") else "")
                 for m in off]
        ax.text(1.005, 0.0, "off scale:\n" + "\n".join(lines), transform=ax.transAxes, ha="left", va="bottom",
                fontsize=7, color="0.25")


def plot_trajectories(path: Path, runs: Mapping[str, RunResult], file: str | FilePath) -> FilePath:
    """Plan view of the path with the rear axle's and the implement's tracks of several runs."""
    fig, ax = plt.subplots(figsize=(9, 7))
    _plan_view(ax, path, list(runs.items()))
    fig.tight_layout()
    return _save(fig, file)


def plot_peaks(result, file: str | FilePath) -> FilePath:
    """Box plots, per law, of the peak and of the median |e_I| across the runs of a Monte Carlo."""
    summary = result.summary()
    laws = list(summary)
    fig, (ax_p, ax_m) = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, title in ((ax_p, "max_abs", "peak |e_I| per run"), (ax_m, "median_abs", "median |e_I| per run")):
        ax.boxplot([[r[key] for r in result.of(law)] for law in laws])
        ax.set_xticks(range(1, len(laws) + 1), [m.replace("_", " ") for m in laws], rotation=25, ha="right",
                      fontsize=8)
        ax.set_ylabel("m")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{result.scenario.name}: {summary[laws[0]]['runs']} seeds per law", fontsize=10)
    fig.tight_layout()
    return _save(fig, file)


def plot_horizon(rows: Sequence[Mapping], fixed_rows: Sequence[Mapping], implement_offset: float,
                 file: str | FilePath) -> FilePath:
    """Experiment 2's figure: one panel per plant, the median |e_I| with its 25–75 % band against
    the horizon s_h (``rows``, solid, with the best marked) and the same with fixed gains
    (``fixed_rows``, dashed); a vertical line at the implement's longitudinal offset |I_s|."""
    plants = list(dict.fromkeys(r["plant"] for r in rows))
    fig, axes = plt.subplots(1, len(plants), figsize=(5.5 * len(plants), 4), squeeze=False)
    for ax, plant in zip(axes[0], plants):
        for data, style, label in ((rows, "-o", "Table 2 gains"), (fixed_rows, "--", "s_h = 2.0 m gains, fixed")):
            rs = sorted((r for r in data if r["plant"] == plant), key=lambda r: r["horizon"])
            if not rs:
                continue
            h = np.array([r["horizon"] for r in rs])
            med = np.array([r["median_abs"] for r in rs])
            line, = ax.plot(h, med, style, lw=1.5, ms=4, label=f"median |e_I|, {label}")
            ax.fill_between(h, [r["q25_abs"] for r in rs], [r["q75_abs"] for r in rs], color=line.get_color(),
                            alpha=0.2 if style == "-o" else 0.08, lw=0)
            if style == "-o":
                k = int(np.argmin(med))
                ax.plot([h[k]], [med[k]], "*", ms=14, color=line.get_color(),
                        label=f"best s_h = {h[k]:.1f} m ({med[k]:.3f} m)")
        ax.axvline(implement_offset, color="0.4", lw=0.8, ls=":", label=f"|I_s| = {implement_offset:g} m")
        ax.set_xlabel("prediction horizon s_h (m)")
        ax.set_ylabel("|e_I| (m): median and 25–75 % band")
        ax.set_title(f"{plant} plant" + (" (median over seeds)" if plant != "ideal" else ""), fontsize=10)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, file)


def plot_sweep(summary: Sequence[Mapping], x: str, file: str | FilePath, title: str = "") -> FilePath:
    """A sweep's summary against one swept field ``x``: the median |e_I| with its 25–75 % band
    (left) and the peak |e_I| with its quartiles across seeds (right); one line per value of the
    other swept fields."""
    others = [k for k in summary[0] if "." in k and k != x]
    groups: dict[tuple, list[Mapping]] = {}
    for r in summary:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    fig, (ax_m, ax_p) = plt.subplots(1, 2, figsize=(11, 4))
    for key, rs in groups.items():
        rs = sorted(rs, key=lambda r: r[x])
        xs = np.array([float(r[x]) for r in rs])
        label = ", ".join(f"{k.split('.')[-1]} {v:g}" if isinstance(v, float) else f"{k.split('.')[-1]} {v}"
                          for k, v in zip(others, key)) or None
        line, = ax_m.plot(xs, [r["median_abs"] for r in rs], "-o", ms=3, label=label)
        ax_m.fill_between(xs, [r["q25_abs"] for r in rs], [r["q75_abs"] for r in rs], color=line.get_color(),
                          alpha=0.2, lw=0)
        ax_p.plot(xs, [r["max_abs"] for r in rs], "-o", ms=3, color=line.get_color(), label=label)
        ax_p.fill_between(xs, [r["max_abs_q25"] for r in rs], [r["max_abs_q75"] for r in rs],
                          color=line.get_color(), alpha=0.2, lw=0)
    for ax, what in ((ax_m, "median |e_I| (25–75 % band)"), (ax_p, "peak |e_I| (quartiles across seeds)")):
        ax.set_xlabel(x)
        ax.set_ylabel(f"{what} (m)")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        if len(groups) > 1:
            ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, file)


def plot_scorecard(grids: Mapping[str, Mapping[tuple[str, str], tuple[float, str]]], laws: Sequence[str],
                   scenarios: Sequence[str], file: str | FilePath, title: str = "") -> FilePath:
    """The scorecard's figure: one heat map per plant of the peak |e_I| (m, log colour scale) with
    the laws as rows and the scenarios as columns, each cell annotated with its peak; a cell with a
    lost run is grey, cross-hatched and marked "lost", a cell with a degraded run hatched ``/``.

    ``grids[plant][(law, scenario)] = (peak, state)`` with state ``"end"``, ``"degraded"`` or
    ``"lost"``; a missing cell is left blank."""
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Patch, Rectangle

    plants = list(grids)
    peaks = [v[0] for g in grids.values() for v in g.values() if v[1] != "lost" and np.isfinite(v[0]) and v[0] > 0]
    norm = LogNorm(vmin=max(min(peaks, default=1e-3), 1e-3), vmax=max(max(peaks, default=1.0), 1e-2))
    width = max(8.0, 0.5 * len(scenarios) + 3.5)
    fig, axes = plt.subplots(len(plants), 1, figsize=(width, (0.3 * len(laws) + 0.8) * len(plants) + 2.2),
                             squeeze=False, sharex=True, layout="constrained")
    image = None
    for ax, plant in zip(axes[:, 0], plants):
        grid = np.full((len(laws), len(scenarios)), np.nan)
        for (law, scenario), (peak, state) in grids[plant].items():
            if law in laws and scenario in scenarios and state != "lost":
                grid[laws.index(law), scenarios.index(scenario)] = peak
        ax.set_facecolor("white")
        image = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis", norm=norm, aspect="auto",
                          interpolation="nearest")
        for (law, scenario), (peak, state) in grids[plant].items():
            if law not in laws or scenario not in scenarios:
                continue
            i, j = laws.index(law), scenarios.index(scenario)
            if state == "lost":
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="0.55", edgecolor="white", hatch="xx",
                                       lw=0))
                ax.text(j, i, "lost", ha="center", va="center", fontsize=6.5, color="white", fontweight="bold",
                        bbox=dict(boxstyle="round,pad=0.15", fc="0.3", ec="none"))
                continue
            light = np.isfinite(peak) and peak > 0 and norm(peak) > 0.6
            if state == "degraded":
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                       edgecolor="0.1" if light else "0.9", lw=0))
            ax.text(j, i, f"{peak:.2g}" if np.isfinite(peak) else "", ha="center", va="center", fontsize=6.5,
                    color="black" if light else "white",
                    bbox=dict(boxstyle="round,pad=0.1", fc="white" if light else "black", ec="none", alpha=0.35)
                    if state == "degraded" else None)
        ax.set_yticks(range(len(laws)), [law.replace("_", " ") for law in laws], fontsize=8)
        ax.set_title(f"plant: {plant}", fontsize=10, loc="left")
        ax.tick_params(length=0)
    axes[-1, 0].set_xticks(range(len(scenarios)), scenarios, rotation=50, ha="right", fontsize=7.5)
    if image is not None:
        bar = fig.colorbar(image, ax=axes[:, 0].tolist(), shrink=0.6, pad=0.01)
        bar.set_label("peak |e_I| (m)")
    fig.legend(handles=[Patch(facecolor="0.55", hatch="xx", edgecolor="white", label="lost (at least one run)"),
                        Patch(facecolor="white", hatch="///", edgecolor="0.1", label="degraded (at least one run)")],
               loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, file)


def plot_implement(runs: Mapping[str, RunResult], file: str | FilePath, title: str | None = None) -> FilePath:
    """Runs of an implement that moves, law by law: the plan view with the tractor's rear axle (dashed)
    and the implement's working point (solid); e_I against the working point's arc length; and the
    hitch angle (towed) or the shift's position over its stroke (side-shift, the stroke's ends drawn),
    against the same arc length.

    Parameters
    ----------
    runs : mapping of str to RunResult
        Label → run (the simulator's, whose log has the columns of
        :data:`~offset_tracking.io.tables.IMPLEMENT_LOG_COLUMNS`), on one path.
    file : str or pathlib.Path
        The image file written.
    title : str, optional
        The figure's title; default the first run's scenario name.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        When ``runs`` is empty.
    """
    if not runs:
        raise ValueError("no run to draw")
    first = next(iter(runs.values()))
    path, log0 = first.path, first.log
    shift = "shift_position" in log0 and np.isfinite(log0["shift_position"]).any()
    hitch = "hitch_angle" in log0 and np.isfinite(log0["hitch_angle"]).any()
    extra = [name for name, present in (("hitch", hitch), ("shift", shift)) if present]
    fig, axes = plt.subplots(2 + len(extra), 1, figsize=(9, 9 + 2.5 * len(extra)),
                             gridspec_kw={"height_ratios": [1.6, 1] + [1] * len(extra)})
    _plan_view(axes[0], path, list(runs.items()))
    ax_e = axes[1]
    shade_segments(ax_e, path)
    ax_e.axhline(0, color="k", lw=0.6)
    for i, (label, run) in enumerate(runs.items()):
        peak = np.max(np.abs(run.log["implement_error"]))
        ax_e.plot(run.log["implement_s"], run.log["implement_error"], lw=1.3, color=f"C{i}",
                  label=f"{label} (max |e_I| {peak:.3f} m)")
    ax_e.set_ylabel("working point's error e_I (m)")
    ax_e.legend(fontsize=8, loc="best")
    for ax, kind in zip(axes[2:], extra):
        shade_segments(ax, path, label=False)
        for i, (label, run) in enumerate(runs.items()):
            column = "hitch_angle" if kind == "hitch" else "shift_position"
            if column in run.log:
                ax.plot(run.log["implement_s"], run.log[column], lw=1.2, color=f"C{i}", label=label)
        if kind == "shift":
            stroke = first.scenario.implement.side_shift.stroke
            for end in (-stroke, stroke):
                ax.axhline(end, color="k", lw=1.0, ls=":")
            ax.set_ylim(-1.15 * stroke, 1.15 * stroke)
            ax.set_ylabel(f"shift σ (m), stroke ±{stroke:g}")
        else:
            ax.set_ylabel("hitch angle ψ (rad)")
        ax.axhline(0, color="k", lw=0.6)
    for ax in axes[1:]:
        ax.set_xlim(0, path.length)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("arc length of the working point's foot point s_I (m)")
    fig.suptitle(title or first.scenario.name, fontsize=10)
    fig.tight_layout()
    return _save(fig, file)


def _save(fig: plt.Figure, file: str | FilePath) -> FilePath:
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(file, dpi=130)
    plt.close(fig)
    return file
