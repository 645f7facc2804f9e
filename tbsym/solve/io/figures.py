"""Figures of result datasets in the manner of the paper: SD over time (Figs. 5–6), one figure per
output group (vehicles, bridge deck, wheel–rail forces), and the set a run writes
(:func:`draw_result_figures`); the PSD figures are in :mod:`tbsym.solve.io.psd_figures`.

Datasets are those of :func:`tbsym.solve.io.results.to_dataset`. The format of every figure is
taken from its file name (.png, .pdf, .svg; :func:`tbsym.solve.io.figure_style.save`), and the
bytes depend on the data alone. matplotlib is imported inside the functions.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from tbsym.solve.io import figure_style as style
from tbsym.solve.io.figure_style import COMBINED, label_of, ordered_sources, require_names, unit_of
from tbsym.solve.io.psd_figures import plot_psd, plot_psd_map

if TYPE_CHECKING:
    import xarray

__all__ = ["plot_sd", "plot_wheel_force_sd", "plot_psd", "plot_psd_map", "draw_result_figures",
           "result_figure_jobs", "result_figure_names"]

# Hatches of the confidence bands, one per source: overlapping bands stay apart.
_BAND_HATCHES = ("////", "\\\\\\\\", "....", "xxxx", "||||")


def plot_sd(
    datasets: "xarray.Dataset | Sequence[xarray.Dataset]",
    outputs: Sequence[str],
    path,
    labels: Sequence[str] | None = None,
    sources: Sequence[str] | None = None,
    title: str | None = None,
) -> Path:
    """SD over time (s), one panel per output (in its unit), into ``path`` (format from the suffix).

    With one dataset every source is drawn (default: "combined" solid, the sources dashed), each
    its own colour; with several (an overlay, e.g. two runs) each dataset has its colour and only
    "combined" is drawn unless ``sources`` says otherwise. ``labels`` name the datasets in the
    legend (default their method). A Monte Carlo confidence band (``sd_lower``/``sd_upper``) is
    drawn per source as its two edge lines over a hatched area in the source's colour, with one
    legend entry each. ``title`` heads the figure. Returns ``path``.
    """
    datasets = _as_list(datasets)
    labels = _labels(datasets, labels)
    if sources is None:
        sources = ordered_sources(datasets[0]) if len(datasets) == 1 else (COMBINED,)
    for dataset, label in zip(datasets, labels):
        require_names(dataset, "output", outputs, label)
        require_names(dataset, "source", sources, label)

    has_bands = any("sd_lower" in dataset for dataset in datasets)
    entries = len(datasets) * len(sources) * (2 if has_bands else 1)
    columns = len(sources) * len(datasets)
    with style.figure_style():
        figure, axes = style.panels(len(outputs), legend_rows=-(-entries // columns), title_lines=1 + has_bands)
        for axis, output in zip(axes, outputs):
            for dataset_index, (dataset, label) in enumerate(zip(datasets, labels)):
                for source_index, source in enumerate(sources):
                    color, linestyle = _style(len(datasets), dataset_index, source_index, source)
                    name = _legend_name(label, source, len(datasets), len(sources))
                    time = dataset["time"].values
                    axis.plot(time, dataset["sd"].sel(source=source, output=output).values, color=color,
                              linestyle=linestyle, linewidth=1.6 if source == COMBINED else 1.1, label=name)
                    if "sd_lower" in dataset:
                        _band(axis, dataset, source, output, color, (dataset_index * len(sources) + source_index),
                              f"{name}: {band_label(dataset, short=True)}")
            _sd_axes(axis, datasets[0], output)
        _shared_legend(figure, axes, columns)
        heading = title or (f"standard deviation over time: {labels[0]}" if len(datasets) == 1
                            else "standard deviation over time")
        bands = [dataset for dataset in datasets if "sd_lower" in dataset]
        style.figure_title(figure, f"{heading}\nhatched: {band_label(bands[0])} of the SD" if bands else heading)
        return style.save(figure, path)


def plot_wheel_force_sd(dataset: "xarray.Dataset", outputs: Sequence[str], path,
                        source: str = COMBINED, title: str | None = None) -> Path:
    """SD over time (s) of wheel–rail forces (N): a panel per kind (lateral Q, vertical P,
    derailment margin), a curve per wheel, all of ``source`` (default all sources together);
    into ``path``. Outputs not of the form ``POINT.WHEEL.KIND`` get a panel of their own."""
    require_names(dataset, "output", outputs, label_of(dataset))
    require_names(dataset, "source", (source,), label_of(dataset))
    kinds: dict[str, list[str]] = {}
    for output in outputs:
        kind = output.split(".")[2] if style.is_wheel_force(output) else output
        kinds.setdefault(kind, []).append(output)
    time = dataset["time"].values
    with style.figure_style():
        figure, axes = style.panels(len(kinds), columns=1 if len(kinds) == 1 else min(len(kinds), 3),
                                    width=4.4, legend_rows=-(-max(map(len, kinds.values())) // 4))
        for axis, (kind, members) in zip(axes, kinds.items()):
            for index, output in enumerate(members):
                wheel = style.point_text(output) if style.is_wheel_force(output) else output
                axis.plot(time, dataset["sd"].sel(source=source, output=output).values,
                          color=f"C{index % 10}", linestyle="-" if index < 10 else "--", linewidth=1.0,
                          label=wheel)
                if "sd_lower" in dataset and len(members) == 1:
                    _band(axis, dataset, source, output, "C0", 0, band_label(dataset))
            quantity = style.WHEEL_FORCE_KINDS.get(kind, style.quantity_text(kind))
            axis.set_title(quantity)
            axis.set_xlabel("time t (s)")
            axis.set_ylabel(f"SD of {quantity.split(' ')[0]} force ({style.unit_text(unit_of(dataset, members[0]))})"
                            if kind != "derailment_margin" else
                            f"SD of margin ({style.unit_text(unit_of(dataset, members[0]))})")
            axis.set_ylim(bottom=0.0)
        _shared_legend(figure, axes, columns=4)
        style.figure_title(figure, title or f"wheel–rail forces, standard deviation over time "
                                            f"({style.source_text(source)}): {label_of(dataset)}")
        return style.save(figure, path)


# --------------------------------------------------------------------------------------------
# The figures of a run
# --------------------------------------------------------------------------------------------


def result_figure_names(groups: Sequence[str], has_psd: bool, psd_groups: Sequence[str] = (),
                        suffix: str = ".png") -> list[str]:
    """The file names :func:`draw_result_figures` writes for these groups: ``sd_GROUP``, and for a
    result with PSDs ``psd_map_GROUP`` and ``psd_GROUP`` of each of ``psd_groups``."""
    names = [f"sd_{group}{suffix}" for group in groups]
    if has_psd:
        names += [f"psd_map_{group}{suffix}" for group in psd_groups]
        names += [f"psd_{group}{suffix}" for group in psd_groups]
    return names


def draw_result_figures(
    dataset: "xarray.Dataset",
    folder,
    outputs: Sequence[str] | None = None,
    psd_outputs: Sequence[str] | None = None,
    groups: dict[str, str] | None = None,
    psd_at: float | None = None,
    suffix: str = ".png",
    notify=None,
    alongside=None,
) -> list[Path]:
    """The figures of a result into the existing ``folder``, one per group of outputs
    (:data:`~tbsym.solve.io.figure_style.GROUPS`; ``groups`` maps an output to its group, default
    guessed from the name): ``sd_GROUP`` (SD over time; the wheel–rail forces a panel per kind),
    and, for a result with PSDs, for the outputs of ``psd_outputs`` (default ``outputs`` without
    the wheel–rail forces) ``psd_map_GROUP`` (S(ω, t) maps) and ``psd_GROUP`` (the PSD at three
    times, log scale; ``psd_at`` (s) replaces the time of each output's maximum SD). ``outputs``
    default: every output. ``notify(text)``, if given, is told when the drawing starts and how
    long it took. ``alongside``: a callable without arguments (writing the other result files,
    say) run in this process while a forked child draws the figures, this process drawing the
    ones left once it is done (:func:`~tbsym.solve.io.forked.run_alongside`; where no child is
    forked, it runs first); without it the figures are drawn here, in order. Returns the paths
    written, in order."""
    import time

    from tbsym.solve.io.forked import can_fork, run_alongside

    started = time.perf_counter()
    jobs = result_figure_jobs(dataset, folder, outputs, psd_outputs, groups, psd_at, suffix)
    if notify is not None:
        notify("drawing figures…")
    if alongside is None:
        for _, draw in jobs:
            draw()
    else:
        if can_fork():
            import importlib

            importlib.import_module("matplotlib.backends.backend_agg")  # imported once, before the fork
        run_alongside([draw for _, draw in jobs], alongside)
    if notify is not None:
        beside = "" if alongside is None else ", the other files written beside them"
        notify(f"drew {len(jobs)} figures in {time.perf_counter() - started:.1f} s{beside}")
    return [path for path, _ in jobs]


def result_figure_jobs(dataset: "xarray.Dataset", folder, outputs: Sequence[str] | None = None,
                       psd_outputs: Sequence[str] | None = None, groups: dict[str, str] | None = None,
                       psd_at: float | None = None, suffix: str = ".png") -> list[tuple[Path, object]]:
    """The figures of :func:`draw_result_figures` as ``(path, draw)`` pairs, ``draw()`` drawing
    and saving one; the names are checked here, before anything is drawn."""
    from functools import partial

    folder = Path(folder)
    label = label_of(dataset)
    outputs = [str(name) for name in (dataset["output"].values if outputs is None else outputs)]
    require_names(dataset, "output", outputs, label)
    by_group = style.grouped(outputs, groups)
    if psd_outputs is None:
        psd_outputs = [name for name in outputs if (groups or {}).get(name, style.guess_group(name)) != "wheel_forces"]
    require_names(dataset, "output", psd_outputs, label)
    jobs = []
    for group, members in by_group.items():
        path = folder / f"sd_{group}{suffix}"
        title = f"{style.GROUPS[group]}, standard deviation over time: {label}"
        if group == "wheel_forces":
            jobs.append((path, partial(_call_plot, "plot_wheel_force_sd", dataset, members, path, title=None)))
        else:
            jobs.append((path, partial(_call_plot, "plot_sd", dataset, members, path, title=title)))
    if "psd" in dataset:
        psd_groups = style.grouped(psd_outputs, groups)
        for group, members in psd_groups.items():
            path = folder / f"psd_map_{group}{suffix}"
            jobs.append((path, partial(_call_plot, "plot_psd_map", dataset, members, path,
                                       title=f"{style.GROUPS[group]}: time-dependent PSD S(ω, t), all sources")))
        for group, members in psd_groups.items():
            path = folder / f"psd_{group}{suffix}"
            jobs.append((path, partial(_call_plot, "plot_psd", dataset, members, psd_at, path,
                                       title=f"{style.GROUPS[group]}, PSD: {label}")))
    return jobs


def _call_plot(name: str, *args, **kwargs):
    """The plot function ``name`` of this module, looked up when the figure is drawn (so that a
    replaced one, in a test, is the one called)."""
    return globals()[name](*args, **kwargs)


# --------------------------------------------------------------------------------------------
# Shared pieces
# --------------------------------------------------------------------------------------------


def _as_list(datasets) -> list:
    if isinstance(datasets, (list, tuple)):
        if not datasets:
            raise ValueError("plot_sd: no datasets")
        return list(datasets)
    return [datasets]


def _labels(datasets, labels) -> list[str]:
    if labels is None:
        return [label_of(dataset) for dataset in datasets]
    labels = [str(label) for label in labels]
    if len(labels) != len(datasets):
        raise ValueError(f"plot_sd: {len(labels)} labels for {len(datasets)} datasets")
    return labels


def band_label(dataset, short: bool = False) -> str:
    """``95 % band (chi-square)`` from the band's attributes (``short``: ``95 % band``)."""
    attrs = dataset["sd_lower"].attrs
    level, method = attrs.get("confidence_level", dataset.attrs.get("confidence_level")), \
        attrs.get("confidence_method", dataset.attrs.get("confidence_method"))
    text = "band" if level is None else f"{100.0 * float(level):.4g} % band"
    return text if method is None or short else f"{text} ({method})"


def _band(axis, dataset, source: str, output: str, color, index: int, label: str) -> None:
    """A confidence band: a light hatched area and its two edges, thin lines of the curve's colour."""
    time = dataset["time"].values
    lower = dataset["sd_lower"].sel(source=source, output=output).values
    upper = dataset["sd_upper"].sel(source=source, output=output).values
    axis.fill_between(time, lower, upper, facecolor="none", edgecolor=color, linewidth=0.0,
                      hatch=_BAND_HATCHES[index % len(_BAND_HATCHES)], alpha=0.35, label=label)
    for edge in (lower, upper):
        axis.plot(time, edge, color=color, linewidth=0.6, alpha=0.9)


def _sd_axes(axis, dataset, output: str) -> None:
    axis.set_title(style.output_title(output))
    axis.set_xlabel("time t (s)")
    axis.set_ylabel(f"SD ({style.unit_text(unit_of(dataset, output))})")
    axis.set_ylim(bottom=0.0)


def _shared_legend(figure, axes, columns: int | None = None) -> None:
    """One legend for the figure under its panels (every panel draws the same entries)."""
    handles, names = axes[0].get_legend_handles_labels()
    if not handles:
        return
    style.figure_legend(figure, handles, names, columns or min(len(names), 3))


def _style(n_datasets: int, dataset_index: int, source_index: int, source: str):
    if n_datasets == 1:
        color = f"C{source_index % 10}"
        linestyle = "-" if source == COMBINED else style.SOURCE_LINESTYLES[(source_index - 1) % len(style.SOURCE_LINESTYLES)]
    else:
        color = f"C{dataset_index % 10}"
        linestyle = "-" if source == COMBINED else style.SOURCE_LINESTYLES[source_index % len(style.SOURCE_LINESTYLES)]
    return color, linestyle


def _legend_name(label: str, source: str, n_datasets: int, n_sources: int) -> str:
    if n_datasets == 1:
        return style.source_text(source)
    return label if n_sources == 1 else f"{label}: {style.source_text(source)}"
