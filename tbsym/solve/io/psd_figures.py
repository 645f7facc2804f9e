"""The PSD figures of a result (the paper's Figs. 9–10): the map S(ω, t) of every output over the
kept PSD times, and the PSD at three times on a log scale.

The frequency axis of each panel ends where the content does: at the frequency below which
:data:`~tbsym.solve.io.figure_style.POWER_FRACTION` of the output's power (over every kept time,
all sources together) lies, rounded up. Datasets are those of
:func:`tbsym.solve.io.results.to_dataset`; matplotlib is imported inside the functions.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.io import figure_style as style
from tbsym.solve.io.figure_style import COMBINED, label_of, ordered_sources, peak_time, require_names, unit_of

if TYPE_CHECKING:
    import xarray

# The log-scale PSD panels show this many decades below their peak.
DECADES_SHOWN = 5
# ... and leave this many decades above it for the legend.
LEGEND_DECADES = 2.5
# Colours of the three times of plot_psd: the main time, then the earlier and the later one.
_TIME_COLOURS = ("C0", "C2", "C3")


def _require_psd(dataset) -> None:
    if "psd" not in dataset:
        raise InputError(f"{label_of(dataset)} result has no PSD (a Monte Carlo run keeps none)")


def omega_limit(dataset, output: str) -> float:
    """The upper end (rad/s) of ``output``'s frequency axis: the frequency holding
    :data:`~tbsym.solve.io.figure_style.POWER_FRACTION` of its combined power over all kept
    times, rounded up to a multiple of 5 rad/s (of 1 rad/s below 10), at most the grid's end."""
    omega = dataset["omega"].values
    spectra = dataset["psd"].sel(source=COMBINED, output=output).values  # (omega, psd_time)
    limit = style.content_limit(omega, spectra.T)
    step = 1.0 if limit < 10.0 else 5.0
    return float(min(max(math.ceil(limit / step - 1e-9) * step, step), omega[-1]))


def psd_times(dataset, output: str, time: float | None = None) -> list[float]:
    """Three kept PSD times (s) for ``output``: the one nearest ``time`` (default the time of its
    largest combined SD) first, then the kept times nearest a quarter and three quarters of the
    kept span, each distinct (fewer when fewer are kept)."""
    kept = dataset["psd_time"].values
    main = peak_time(dataset, output) if time is None else time
    chosen = [int(np.argmin(np.abs(kept - main)))]
    for fraction in (0.25, 0.75):
        target = kept[0] + fraction * (kept[-1] - kept[0])
        for index in np.argsort(np.abs(kept - target), kind="stable"):
            if int(index) not in chosen:
                chosen.append(int(index))
                break
    return [float(kept[index]) for index in chosen]


def plot_psd(
    dataset: "xarray.Dataset",
    outputs: Sequence[str],
    time: float | None,
    path,
    sources: Sequence[str] | None = None,
    title: str | None = None,
) -> float:
    """Two-sided PSD S(ω, t) (unit² per rad/s) over ω (rad/s) on a log scale, one panel per
    output, into ``path`` (format from the suffix): all sources together at three kept times
    (:func:`psd_times`: the one nearest ``time`` s, default each output's time of largest SD,
    and an earlier and a later one), and every source (default) dashed at the first. Returns
    the first time used (s) of the first output."""
    _require_psd(dataset)
    if time is not None and not math.isfinite(time):
        raise InputError(f"PSD time = {time!r}: expected a finite time in s")
    sources = [s for s in (ordered_sources(dataset) if sources is None else tuple(sources)) if s != COMBINED]
    require_names(dataset, "output", outputs, label_of(dataset))
    require_names(dataset, "source", sources, label_of(dataset))
    from matplotlib.ticker import LogLocator, NullLocator

    omega = dataset["omega"].values
    kept = dataset["psd_time"].values
    first_used = None
    with style.figure_style():
        figure, axes = style.panels(len(outputs), title_lines=2)
        for axis, output in zip(axes, outputs):
            times = psd_times(dataset, output, time)
            first_used = times[0] if first_used is None else first_used
            limit = omega_limit(dataset, output)
            shown = omega <= limit * (1 + 1e-12)
            peak = 0.0
            for number, at in enumerate(times):
                index = int(np.argmin(np.abs(kept - at)))
                spectrum = dataset["psd"].sel(source=COMBINED, output=output).values[:, index]
                axis.plot(omega[shown], spectrum[shown], color=_TIME_COLOURS[number], linewidth=1.5,
                          label=style.time_text(at))
                peak = max(peak, float(spectrum[shown].max(initial=0.0)))
                if number == 0:
                    for k, source in enumerate(sources):
                        part = dataset["psd"].sel(source=source, output=output).values[:, index]
                        axis.plot(omega[shown], part[shown], color=_TIME_COLOURS[0], linewidth=1.0,
                                  linestyle=style.SOURCE_LINESTYLES[k % len(style.SOURCE_LINESTYLES)],
                                  label=style.source_text(source))
            axis.set_yscale("log")
            # a tick per decade and no minor ticks: the layout measures every tick label, and the
            # minor ones of a log axis more than double the drawing time
            axis.yaxis.set_major_locator(LogLocator(numticks=DECADES_SHOWN + 4))
            axis.yaxis.set_minor_locator(NullLocator())
            if peak > 0.0:
                axis.set_ylim(peak * 10.0 ** -DECADES_SHOWN, peak * 10.0 ** LEGEND_DECADES)
            axis.set_xlim(0.0, limit)
            axis.set_title(style.output_title(output))
            axis.set_xlabel("circular frequency ω (rad/s)")
            axis.set_ylabel(f"S ({style.psd_unit_text(unit_of(dataset, output))})")
            handles, names = axis.get_legend_handles_labels()
            order = [0, *range(len(sources) + 1, len(names)), *range(1, len(sources) + 1)]  # the times first
            axis.legend([handles[k] for k in order], [names[k] for k in order], loc="upper right", ncols=3,
                        columnspacing=1.0, handlelength=1.8)
        first = "the largest SD" if time is None else "the requested time"
        sources_note = "; dashed, dotted: each source at the first" if sources else ""
        style.figure_title(figure, f"{title or f'two-sided PSD: {label_of(dataset)}'}\n"
                                   f"solid: all sources at three times, the first at {first}{sources_note}")
        style.save(figure, path)
    return float(first_used)


def plot_psd_map(
    dataset: "xarray.Dataset",
    outputs: Sequence[str],
    path,
    source: str = COMBINED,
    title: str | None = None,
) -> Path:
    """The map of the two-sided PSD S(ω, t) of ``source`` (default all sources together; unit²
    per rad/s, colour) over the kept PSD times t (s) and ω (rad/s, up to :func:`omega_limit`),
    one panel per output, the time of the largest SD marked; into ``path``. Returns ``path``."""
    _require_psd(dataset)
    require_names(dataset, "output", outputs, label_of(dataset))
    require_names(dataset, "source", (source,), label_of(dataset))
    omega = dataset["omega"].values
    kept = dataset["psd_time"].values
    with style.figure_style():
        figure, axes = style.panels(len(outputs), colour_bars=True)
        for axis, output in zip(axes, outputs):
            limit = omega_limit(dataset, output)
            shown = omega <= limit * (1 + 1e-12)
            spectra = dataset["psd"].sel(source=source, output=output).values[shown]
            mesh = axis.pcolormesh(kept, omega[shown], spectra, shading="nearest", cmap="viridis",
                                   rasterized=True)
            colourbar = figure.colorbar(mesh, cax=axis.colour_bar_axis)
            colourbar.set_label(f"S ({style.psd_unit_text(unit_of(dataset, output))})")
            at = peak_time(dataset, output, source)
            axis.axvline(at, color="white", linestyle="--", linewidth=0.9)
            axis.text(at, limit, f" largest SD, {style.time_text(at)}", color="white", fontsize=8,
                      va="top", ha="left" if at < 0.6 * kept[-1] else "right")
            axis.set_ylim(omega[shown][0], limit)
            axis.set_title(style.output_title(output))
            axis.set_xlabel("time t (s)")
            axis.set_ylabel("ω (rad/s)")
            axis.grid(False)
        style.figure_title(figure, title or f"time-dependent PSD S(ω, t), {style.source_text(source)}: {label_of(dataset)}")
        return style.save(figure, path)
